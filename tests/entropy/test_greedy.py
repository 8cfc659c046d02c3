"""Greedy solver: consistent entropy, no better than exact, refinement never worse than the
merges alone, any height, sparse at scale."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.sparse as sp

from collabmarl.entropy import (
    greedy_tree,
    optimal_tree,
    proximity_graph,
    tree_entropy,
    tree_height,
)
from collabmarl.errors import CollabError


@pytest.mark.parametrize("seed", range(40))
def test_greedy_is_consistent_and_never_beats_exact(seed: int, make_graph) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 11))
    w = make_graph(rng, n, ["dense", "sparse", "disconnected", "kernel"][seed % 4])
    for height in (2, 3, 4, None):
        for refine in (True, False):
            g = greedy_tree(w, height, refine=refine)
            assert tree_entropy(w, g.as_tuple()) == pytest.approx(g.entropy, abs=1e-9)
            assert g.entropy >= optimal_tree(w, height).entropy - 1e-9
            assert height is None or g.height <= height
    assert greedy_tree(w, 1).entropy == pytest.approx(optimal_tree(w, 1).entropy)


def test_refinement_is_never_worse_than_the_merges_alone(make_graph) -> None:  # type: ignore[no-untyped-def]
    """The local search starts from the merges and takes only moves that lower H^2."""
    rng = np.random.default_rng(7)
    kinds = ["dense", "sparse", "disconnected", "kernel", "integer", "inverse"]
    for k in range(120):
        w = make_graph(rng, int(rng.integers(2, 25)), kinds[k % len(kinds)])
        merged = greedy_tree(w, refine=False).entropy
        assert greedy_tree(w, restarts=0).entropy <= merged + 1e-12
        assert greedy_tree(w).entropy <= merged + 1e-12


def test_refinement_finds_the_optimum_the_merges_miss() -> None:
    """Found by search (integer weights, numpy seed 0): the merges stop at three pairs, 0.096 bits
    above H^2; moving agents between them reaches the optimal partition."""
    w = np.zeros((6, 6))
    for i, j, x in [(0, 1, 2), (0, 3, 2), (0, 5, 2), (1, 3, 1), (2, 5, 2), (3, 4, 1), (4, 5, 2)]:
        w[i, j] = w[j, i] = x
    exact = optimal_tree(w, 2)
    merged = greedy_tree(w, refine=False)
    assert merged.as_tuple() == ((0, 1), (2, 5), (3, 4))
    assert merged.entropy > exact.entropy + 0.09
    for restarts in (0, 50):
        refined = greedy_tree(w, restarts=restarts)
        assert refined.as_tuple() == exact.as_tuple() == ((0, 1, 3), (2, 4, 5))
        assert refined.entropy == pytest.approx(exact.entropy, abs=1e-12)


@pytest.mark.parametrize("seed", range(12))
def test_any_height_is_valid_monotone_and_bounded_by_exact(seed: int, make_graph) -> None:  # type: ignore[no-untyped-def]
    """Height-k trees have height <= k and the entropy tree_entropy gives them; H^k never rises
    with k, never exceeds the height-2 result, and is never below the exact H^k."""
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(4, 11))
    w = make_graph(rng, n, ["dense", "sparse", "kernel", "integer"][seed % 4])
    last = greedy_tree(w, 2).entropy
    for height in range(3, 8):
        g = greedy_tree(w, height)
        assert tree_height(g.as_tuple()) <= height and g.height_limit == height
        assert tree_entropy(w, g.as_tuple()) == pytest.approx(g.entropy, abs=1e-9)
        assert g.entropy <= last + 1e-12
        if height <= 4:
            assert g.entropy >= optimal_tree(w, height).entropy - 1e-9
        last = g.entropy


def _contractions(tree):  # type: ignore[no-untyped-def]
    """Every tree made from ``tree`` by contracting any set of its internal non-root nodes."""
    options = []
    for child in tree:
        if isinstance(child, int):
            options.append([[child]])
        else:
            options.append([[sub] for sub in _contractions(child)])
            options[-1] += [list(sub) for sub in _contractions(child)]
    for pick in itertools.product(*options):
        yield tuple(x for part in pick for x in part)


@pytest.mark.parametrize("seed", range(8))
def test_height_k_is_the_best_contraction_of_the_whole_hierarchy(seed: int, make_graph) -> None:  # type: ignore[no-untyped-def]
    """The dynamic programme against brute force: a height too large to cut gives the whole
    hierarchy, and height k must be its best contraction that fits."""
    rng = np.random.default_rng(200 + seed)
    w = make_graph(rng, int(rng.integers(5, 9)), ["dense", "kernel"][seed % 2])
    whole = greedy_tree(w, 50).as_tuple()
    trees = list(_contractions(whole))
    for height in (3, 4):
        best = min(tree_entropy(w, t) for t in trees if tree_height(t) <= height)
        assert greedy_tree(w, height).entropy == pytest.approx(best, abs=1e-12)


def test_same_seed_same_tree() -> None:
    rng = np.random.default_rng(3)
    x = rng.random((200, 2)) * 6
    w = proximity_graph(x, radius=1.0, beta=0, gamma=0)
    for height in (2, 3):
        a, b = greedy_tree(w, height, seed=5), greedy_tree(w, height, seed=5)
        assert a.as_tuple() == b.as_tuple() and a.entropy == b.entropy


def test_greedy_finds_planted_communities() -> None:
    rng = np.random.default_rng(0)
    truth = np.repeat(np.arange(4), 25)
    p = np.where(truth[:, None] == truth[None, :], 0.5, 0.01)
    w = np.triu((rng.random((100, 100)) < p).astype(float), 1)
    w = w + w.T
    labels = greedy_tree(sp.csr_array(w)).communities()
    from sklearn.metrics import adjusted_rand_score

    assert adjusted_rand_score(truth, labels) > 0.95


def test_sparse_and_dense_agree() -> None:
    rng = np.random.default_rng(1)
    x = rng.random((60, 2)) * 4
    w = proximity_graph(x, radius=0.8, beta=0, gamma=0)
    a, b = greedy_tree(w), greedy_tree(w.toarray())
    assert a.as_tuple() == b.as_tuple() and a.entropy == b.entropy


def test_large_sparse_swarm_is_valid() -> None:
    """A 3000-agent swarm: valid communities, the entropy that tree_entropy recomputes, better
    than the flat tree and the merges alone (speed is in benchmarks/entropy_speed.py, not
    here)."""
    rng = np.random.default_rng(2)
    n = 3000
    x = rng.random((n, 2)) * np.sqrt(n * np.pi / 10)  # average degree about 10 at radius 1
    w = proximity_graph(x, radius=1.0, beta=0, gamma=0)
    g = greedy_tree(w)
    labels = g.communities()
    assert labels.shape == (n,) and labels[0] == 0
    assert tree_entropy(w, g.as_tuple()) == pytest.approx(g.entropy, abs=1e-9)
    assert g.entropy < greedy_tree(w, refine=False).entropy < greedy_tree(w, 1).entropy
    g3 = greedy_tree(w[:1000, :1000], 3)
    assert g3.height <= 3
    assert tree_entropy(w[:1000, :1000], g3.as_tuple()) == pytest.approx(g3.entropy, abs=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"height": 0}, r"height=0 is not a tree height; use an int >= 1"),
        ({"height": 2.5}, r"height=2.5 is not a tree height"),
        ({"height": True}, r"height=True is not a tree height"),
        ({"refine": "yes"}, r"refine='yes' must be True or False \(False: the merges alone\)"),
        ({"restarts": -1}, r"restarts=-1 is not allowed; use an int >= 0 \(0: no perturbations\)"),
        ({"restarts": 2.0}, r"restarts=2.0 is not allowed"),
        ({"seed": -3}, r"seed=-3 is not allowed; use an int >= 0"),
    ],
)
def test_bad_arguments_are_refused(kwargs: dict, match: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(CollabError, match=match):
        greedy_tree(np.ones((3, 3)) - np.eye(3), **kwargs)


def test_sparse_input_is_validated() -> None:
    bad = sp.csr_array(np.array([[0.0, 1.0], [0.0, 0.0]]))
    with pytest.raises(CollabError, match="not symmetric"):
        greedy_tree(bad)
    neg = sp.csr_array(np.array([[0.0, -1.0], [-1.0, 0.0]]))
    with pytest.raises(CollabError, match="negative weight -1.0"):
        greedy_tree(neg)
