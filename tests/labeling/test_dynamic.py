"""The relabeling rule of the dynamic layouts, on hand-made trajectories and graphs, against the
reference entropy (tree_entropy) and brute-force assignments."""

import itertools

import numpy as np
import pytest

from collabmarl.entropy import GraphConfig, Trajectory, communities
from collabmarl.errors import CollabError
from collabmarl.labeling import coalition_update, window_graph
from collabmarl.labeling.dynamic import (
    match_labels,
    merge_communities,
    partition_entropy,
    shuffle_labels,
)

GRAPH = GraphConfig(window=5)


def swarm(centres, n_per_group, *, frames=12, spread=0.05, seed=0):
    """One episode of agents around ``centres`` (one group each), each group drifting with a
    shared velocity plus a little noise."""
    rng = np.random.default_rng(seed)
    groups = [np.asarray(c, dtype=float) for c in centres for _ in range(n_per_group)]
    start = np.array(groups) + rng.normal(scale=spread, size=(len(groups), 2))
    drift = np.repeat(rng.normal(size=(len(centres), 2)), n_per_group, axis=0)
    vel = drift[None] + rng.normal(scale=0.01, size=(frames, len(groups), 2))
    pos = start[None] + np.cumsum(vel * 0.1, axis=0)
    return Trajectory(pos, vel, dt=0.1)


def same_partition(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return all((a[i] == a[j]) == (b[i] == b[j]) for i in range(a.size) for j in range(a.size))


def test_two_separated_groups_get_two_coalitions():
    episodes = [swarm([(0, 0), (8, 0)], 3, seed=s) for s in range(3)]
    w = window_graph(episodes, GRAPH)
    update = coalition_update(w, np.zeros(6, dtype=int), 4)
    assert same_partition(update.labels, [0, 0, 0, 1, 1, 1])
    assert update.n_coalitions == 2
    assert update.changed == 3  # one group keeps label 0, the other moves
    assert update.nmi == 0.0  # nothing in common with one coalition
    assert update.h2 == pytest.approx(partition_entropy(w, [0, 0, 0, 1, 1, 1]))


def test_one_clique_gets_one_coalition_though_h2_splits_it():
    w = window_graph([swarm([(0, 0)], 5)], GRAPH)
    assert np.unique(communities(w)).size > 1  # H^2 alone splits a clique
    update = coalition_update(w, [1, 1, 1, 0, 2], 4)
    assert update.labels.tolist() == [1] * 5  # one coalition, keeping the majority's label
    assert update.n_coalitions == 1 and update.changed == 2


def test_the_window_graph_averages_each_episodes_last_frames():
    a, b = swarm([(0, 0), (3, 0)], 2, seed=1), swarm([(0, 0), (3, 0)], 2, seed=2)
    w = window_graph([a, b], GRAPH)
    from collabmarl.entropy import interaction_graph

    frames = [interaction_graph(t.positions, t.velocities, dt=0.1, window=1) for t in (a, b)]
    brute = np.mean([f[-5:].mean(axis=0) for f in frames], axis=0)
    np.testing.assert_allclose(w, brute, atol=1e-12)
    with pytest.raises(CollabError, match=r"window=20 frames is longer than the shortest"):
        window_graph([a], GraphConfig(window=20))


def brute_merge(w, labels, k):
    """The rule of merge_communities, step by step, with every candidate partition's entropy
    from the reference tree_entropy and cohesion from the matrix itself."""
    lab = np.unique(labels, return_inverse=True)[1].ravel()
    deg = w.sum(1)
    while np.unique(lab).size > 1:
        mods = list(np.unique(lab))
        vol = {a: deg[lab == a].sum() for a in mods}
        g = {a: w[np.ix_(lab == a, lab != a)].sum() for a in mods}
        loose = {a for a in mods if vol[a] > 0 and 2 * g[a] >= vol[a]}
        if not loose and len(mods) <= k:
            break
        pairs = [
            (a, b)
            for a, b in itertools.combinations(mods, 2)
            if not loose or a in loose or b in loose
        ]
        h = {(a, b): partition_entropy(w, np.where(lab == b, a, lab)) for a, b in pairs}
        low = min(h.values())
        a, b = max(
            (p for p in pairs if h[p] <= low + 1e-9),
            key=lambda p: w[np.ix_(lab == p[0], lab == p[1])].sum(),
        )
        lab = np.where(lab == b, a, lab)
    return lab


@pytest.mark.parametrize("seed", range(8))
def test_merging_follows_the_stated_rule_step_by_step(seed):
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(5, 10))
    w = rng.uniform(0, 1, size=(n, n)) * (rng.random((n, n)) < 0.6)
    w = np.triu(w, 1)
    w = w + w.T
    found = rng.integers(0, n, size=n)  # any partition, cohesive or not
    k = int(rng.integers(1, 4))
    assert same_partition(merge_communities(w, found, k), brute_merge(w, found, k))


def test_more_communities_than_k_merge_the_most_linked_pairs():
    # Four tight groups; A-B and C-D are linked, A-C faintly: K = 2 gives {A, B}, {C, D}.
    w = np.zeros((8, 8))
    for g in range(4):
        w[2 * g, 2 * g + 1] = 1.0
    for (i, j), v in {(1, 2): 0.3, (5, 6): 0.3, (3, 4): 0.01}.items():
        w[i, j] = v
    w = w + w.T
    found = np.array([0, 0, 1, 1, 2, 2, 3, 3])
    assert merge_communities(w, found, 2).tolist() == [0, 0, 0, 0, 1, 1, 1, 1]
    assert merge_communities(w, found, 4).tolist() == found.tolist()  # already within K
    assert merge_communities(w, found, 1).tolist() == [0] * 8


def test_isolated_agents_are_merged_by_the_tie_rule():
    # No edges: every merge costs 0 bits; ties go to the pair of smallest agents.
    assert merge_communities(np.zeros((4, 4)), [0, 1, 2, 3], 2).tolist() == [0, 0, 0, 1]
    assert merge_communities(np.zeros((4, 4)), [0, 1, 2, 3], 4).tolist() == [0, 1, 2, 3]


def test_matching_ignores_how_communities_are_numbered():
    previous = [2, 2, 0, 0, 1, 1, 1]
    found = np.array([0, 0, 1, 1, 2, 2, 2])
    first = match_labels(found, previous, 3)
    assert first.tolist() == previous
    for perm in itertools.permutations(range(3)):
        assert match_labels(np.array(perm)[found], previous, 3).tolist() == previous
    # a tie (every community overlaps label 0 alike) still gives one answer for every numbering
    tie = [match_labels(np.array(p)[found[:4]], [0, 0, 0, 0], 3).tolist() for p in [(0, 1), (1, 0)]]
    assert tie[0] == tie[1]


@pytest.mark.parametrize("seed", range(8))
def test_matching_maximises_the_overlap(seed):
    rng = np.random.default_rng(seed)
    k, n = 4, 9
    found, previous = rng.integers(0, rng.integers(1, k + 1), size=n), rng.integers(0, k, size=n)
    labels = match_labels(found, previous, k)
    assert same_partition(labels, found)
    comms = np.unique(found)
    best = max(
        sum(np.sum((found == c) & (previous == lab)) for c, lab in zip(comms, chosen, strict=True))
        for chosen in itertools.permutations(range(k), comms.size)
    )
    assert np.sum(labels == previous) == best


def test_matching_refuses_too_many_coalitions():
    with pytest.raises(CollabError, match=r"3 coalitions do not fit max_coalitions=2"):
        match_labels([0, 1, 2], [0, 0, 1], 2)
    with pytest.raises(CollabError, match=r"must lie in 0..1"):
        match_labels([0, 1, 1], [0, 0, 2], 2)


def test_shuffle_keeps_sizes_and_follows_its_seed():
    labels = np.array([0, 0, 0, 0, 1, 1, 2, 3, 3])
    draws = [shuffle_labels(labels, np.random.default_rng(s)) for s in range(20)]
    for drawn in draws:
        assert np.bincount(drawn).tolist() == np.bincount(labels).tolist()
    assert len({d.tobytes() for d in draws}) > 10  # the agents do move
    again = shuffle_labels(labels, np.random.default_rng(3))
    assert again.tolist() == draws[3].tolist()


def test_shuffle_update_has_the_se_sizes():
    episodes = [swarm([(0, 0), (8, 0), (0, 8)], 3, seed=s) for s in range(2)]
    w = window_graph(episodes, GRAPH)
    se = coalition_update(w, np.zeros(9, dtype=int), 4)
    sizes = sorted(np.bincount(se.labels).tolist())
    for s in range(5):
        shuffled = coalition_update(w, se.labels, 4, shuffle=np.random.default_rng(s))
        assert sorted(np.bincount(shuffled.labels, minlength=1).tolist()) == sizes
        assert shuffled.communities.tolist() == se.communities.tolist()
