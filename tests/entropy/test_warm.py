"""Warm starts (issue 14, part 3): greedy trees from given communities, the kernels behind them,
sparse timelines and the rebuild rule, against the exact solvers and from-scratch greedy."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from collabmarl.entropy import (
    GraphConfig,
    Trajectory,
    entropy_timeline,
    greedy_tree,
    interaction_graph,
    optimal_tree,
    proximity_graph,
    tree_entropy,
)
from collabmarl.entropy import partition_kernels as PK
from collabmarl.entropy.graphs import proximity_graphs
from collabmarl.entropy.greedy import greedy_levels, greedy_tree_unchecked, warm_levels
from collabmarl.entropy.partition import Units, entropy_change
from collabmarl.entropy.timeline import graph_change, row_change
from collabmarl.errors import CollabError

KINDS = ["dense", "sparse", "disconnected", "kernel", "integer", "inverse"]
TOLERANCE = 0.005
"""A warm-started frame's H^2 may exceed the from-scratch greedy's by this share."""


def _units(w: np.ndarray) -> Units:
    csr = sp.csr_array(w)
    deg = np.asarray(csr.sum(axis=1)).ravel()
    return Units.agents(csr, deg, float(deg.sum()))


def _walk(seed: int, n: int, frames: int, step: float = 0.01) -> Trajectory:
    """The benchmark's swarm, small: persistent random walk, mean degree about 10 at radius 1."""
    rng = np.random.default_rng(seed)
    side = np.sqrt(n * np.pi / 10)
    x, v = rng.random((n, 2)) * side, rng.normal(size=(n, 2)) * step
    pos = np.empty((frames, n, 2))
    for t in range(frames):
        v = 0.9 * v + np.sqrt(0.19) * step * rng.normal(size=(n, 2))
        x = np.abs(x + v)
        x = np.where(x > side, 2 * side - x, x)
        pos[t] = x
    return Trajectory(pos, dt=0.1)


@pytest.mark.parametrize("seed", range(3))
def test_dense_and_heap_merges_are_the_same_merges(seed: int, make_graph) -> None:  # type: ignore[no-untyped-def]
    """Graphs of up to PK.DENSE units merge on dense matrices, larger ones on a heap: both give
    the same merges in the same order (integer weights: the same sums, bit for bit)."""
    rng = np.random.default_rng(seed)
    for k, kind in enumerate(KINDS):
        w = make_graph(rng, PK.DENSE + 5 + 7 * k, kind)
        if not w.any():
            continue
        u = _units(w)
        for binary in (False, True):
            heap = PK.merges(u.arrays(), u.scale, binary)
            dense = PK._merges_dense(u.arrays(), u.scale, binary)
            np.testing.assert_array_equal(heap[0], dense[0])
            np.testing.assert_array_equal(heap[1], dense[1])
            np.testing.assert_allclose(heap[3], dense[3], rtol=0, atol=1e-15)


@pytest.mark.parametrize("seed", range(24))
def test_warm_start_is_valid_bounded_and_never_above_its_start(seed: int, make_graph) -> None:  # type: ignore[no-untyped-def]
    """From any start: the entropy tree_entropy gives the tree, never below the exact optimum,
    the height limit kept; H^2 never above the start partition's (splitting into connected parts
    and local moves never raise it); the binary hierarchy over the communities never above
    their H^2."""
    rng = np.random.default_rng(300 + seed)
    n = int(rng.integers(2, 12))
    w = make_graph(rng, n, KINDS[seed % len(KINDS)])
    start = rng.integers(0, max(n // 2, 1), size=n)
    for height in (2, 3, None):
        g = greedy_tree(w, height, start=start)
        assert tree_entropy(w, g.as_tuple()) == pytest.approx(g.entropy, abs=1e-9)
        assert g.entropy >= optimal_tree(w, height).entropy - 1e-9
        assert height is None or g.height <= height
    if not w.any():
        return
    two = greedy_tree(w, start=start)
    u = _units(w)
    h1 = tree_entropy(w, tuple(range(n)))
    assert two.entropy <= h1 + entropy_change(u, start) + 1e-12
    over = greedy_tree(w, None, start=two.communities(), refine=False)
    assert over.entropy <= two.entropy + 1e-12
    assert tree_entropy(w, over.as_tuple()) == pytest.approx(over.entropy, abs=1e-9)
    labels, h2, h_inf = greedy_levels(sp.csr_array(w), start)
    assert labels.tolist() == two.communities().tolist() and h2 == two.entropy
    assert h_inf == pytest.approx(over.entropy, abs=1e-12)


def test_a_warm_start_splits_what_was_merged_and_drops_vanished_edges() -> None:
    """Two triangles joined by one edge: starting from one community, the split move finds the
    two triangles. When edges vanish, agents left without an edge end alone, as the exact
    solver puts them, and the rest reaches the optimum."""
    w = np.zeros((6, 6))
    for i, j in [(0, 1), (0, 2), (1, 2), (3, 4), (3, 5), (4, 5), (2, 3)]:
        w[i, j] = w[j, i] = 1.0
    assert greedy_tree(w, start=np.zeros(6, dtype=int)).as_tuple() == ((0, 1, 2), (3, 4, 5))
    w[3:, :] = w[:, 3:] = 0.0  # a triangle and three agents without edges
    warm = greedy_tree(w, start=np.zeros(6, dtype=int))
    assert warm.communities().tolist()[3:] == [2, 3, 4]
    assert warm.entropy == pytest.approx(optimal_tree(w, 2).entropy, abs=1e-12)


@pytest.mark.parametrize(
    ("start", "match"),
    [
        ([0, 1], r"start has shape \(2,\) .*one integer community label per agent \(3\)"),
        ([0.0, 1.0, 1.0], r"dtype float64; give one integer community label"),
    ],
)
def test_bad_start_is_refused(start: list, match: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(CollabError, match=match):
        greedy_tree(np.ones((3, 3)) - np.eye(3), start=start)


def test_proximity_graphs_are_the_dense_graphs_within_reach() -> None:
    """With a radius beyond the swarm, the sparse frames equal interaction_graph's, for every
    kernel, finite differences and window; within a radius, each frame is proximity_graph's."""
    rng = np.random.default_rng(4)
    x = rng.normal(size=(5, 12, 2))
    inverse = {"kernel": "inverse", "beta": 0, "gamma": 0}
    for cfg in [{"beta": 0.5, "gamma": 0.01}, {"window": 3, "tau": 0.05},
                {"window": 2, "reduce": "sum", **inverse}]:  # fmt: skip
        dense = interaction_graph(x, dt=0.1, **cfg)
        for t, g in enumerate(proximity_graphs(x, dt=0.1, radius=100.0, **cfg)):
            assert g.has_canonical_format
            np.testing.assert_allclose(g.toarray(), dense[t], rtol=1e-12, atol=0)
    near = list(proximity_graphs(x, radius=0.8, beta=0, gamma=0))
    assert (near[2] != proximity_graph(x[2], radius=0.8, beta=0, gamma=0)).nnz == 0


def test_sparse_timeline_equals_the_dense_one() -> None:
    """The same frames through radius=... (beyond the swarm) and the dense path: the same
    table, exact frames and greedy ones (warm starts included)."""
    for n, kind, cfg in ((6, "exact", GraphConfig(tau=0.05)),
                         (40, "greedy", GraphConfig(beta=0, gamma=0, tau=0.2))):  # fmt: skip
        x = np.cumsum(np.random.default_rng(n).normal(size=(8, n, 2)) * 0.2, axis=0)
        tr = Trajectory(x, dt=0.1, labels=np.arange(n) % 3)
        dense = entropy_timeline(tr, graph=cfg, progress=False)
        sparse = entropy_timeline(tr, graph=cfg, radius=1e6, progress=False)
        same = ["n_edges", "method", "communities"]
        assert dense[same].equals(sparse[same])
        for col in ("vol", "H1", "H2", "Hinf", "nmi"):  # degrees summed in another order
            np.testing.assert_allclose(dense[col], sparse[col], rtol=1e-12, atol=1e-12)
        assert (dense["method"] == kind).any()


def test_warm_timeline_stays_within_tolerance_of_from_scratch() -> None:
    """The issue's rule, on the benchmark's swarm (small): no warm-started frame reports an H^2
    more than 0.5% above today's from-scratch greedy on the same frame; both are upper bounds
    of the same H^2, and the warm one is often lower."""
    tr = _walk(seed=1, n=400, frames=40)
    table = entropy_timeline(tr, graph=GraphConfig(beta=0, gamma=0), radius=1.0, progress=False)
    assert set(table["method"]) == {"greedy", "warm"}
    graphs = proximity_graphs(tr.positions, radius=1.0, beta=0, gamma=0)
    for (_, row), w in zip(table.iterrows(), graphs, strict=True):
        scratch = greedy_tree_unchecked(w, 2)
        assert row["H2"] <= scratch.entropy * (1 + TOLERANCE)
        if row["method"] == "greedy":
            assert row["H2"] == scratch.entropy
            assert row["communities"] == " ".join(map(str, scratch.communities()))
        assert row["Hinf"] <= row["H2"] + 1e-12


def test_rebuild_rule_and_the_switch_off() -> None:
    """rebuild=0 solves every changed frame from single agents, a huge one only the first;
    warm_start=False is the timeline before warm starts (greedy_tree on every frame)."""
    tr = _walk(seed=2, n=120, frames=6)
    cfg = GraphConfig(beta=0, gamma=0)
    every = entropy_timeline(tr, graph=cfg, radius=1.0, rebuild=0.0, progress=False)
    assert (every["method"] == "greedy").all()
    once = entropy_timeline(tr, graph=cfg, radius=1.0, rebuild=1e9, progress=False)
    assert once["method"].tolist() == ["greedy"] + ["warm"] * 5
    off = entropy_timeline(tr, graph=cfg, radius=1.0, warm_start=False, progress=False)
    assert off[["H2", "communities"]].equals(every[["H2", "communities"]])
    for f, w in enumerate(proximity_graphs(tr.positions, radius=1.0, beta=0, gamma=0)):
        assert off["Hinf"].iloc[f] == greedy_tree(w, None).entropy
    a = proximity_graph(tr.positions[0], radius=1.0, beta=0, gamma=0)
    b = proximity_graph(tr.positions[5], radius=1.0, beta=0, gamma=0)
    assert graph_change(a, a) == 0.0
    expected = np.abs(b.toarray() - a.toarray()).sum() / a.sum()
    assert graph_change(b, a) == pytest.approx(expected) and expected > 0
    assert graph_change(a, sp.csr_array(a.shape)) == float("inf")


def test_dirty_zero_is_the_full_warm_search() -> None:
    """dirty=0: every warm frame is greedy_levels from the previous frame's communities, the
    timeline before dirty agents; the default searches less and stays within the tolerance
    (test above), with H^inf at most H^2."""
    tr = _walk(seed=3, n=150, frames=8)
    cfg = GraphConfig(beta=0, gamma=0)
    full = entropy_timeline(tr, graph=cfg, radius=1.0, dirty=0.0, progress=False)
    assert full["method"].tolist() == ["greedy"] + ["warm"] * 7
    previous = None
    for f, w in enumerate(proximity_graphs(tr.positions, radius=1.0, beta=0, gamma=0)):
        labels, h2, h_inf = greedy_levels(w, previous)
        assert full["H2"].iloc[f] == h2 and full["Hinf"].iloc[f] == h_inf
        assert full["communities"].iloc[f] == " ".join(map(str, labels))
        previous = labels
    lazy = entropy_timeline(tr, graph=cfg, radius=1.0, dirty=1e9, progress=False)
    assert lazy["H2"].iloc[0] == full["H2"].iloc[0]
    assert (lazy["Hinf"] <= lazy["H2"] + 1e-12).all()


@pytest.mark.parametrize("seed", range(12))
def test_warm_levels_regions_and_reused_subtrees(seed: int, make_graph) -> None:  # type: ignore[no-untyped-def]
    """No active agent: the start's connected parts, unchanged. Reusing the hierarchy of the
    same graph gives the same H^inf; on a changed graph the reused subtrees still give a tree,
    so H^inf stays between the exact H^inf and H^2. Any region keeps H^2 at most the start's."""
    rng = np.random.default_rng(700 + seed)
    n = int(rng.integers(4, 12))
    w = make_graph(rng, n, KINDS[seed % len(KINDS)])
    if not w.any():
        return
    csr = sp.csr_array(w)
    first = warm_levels(csr)
    idle = warm_levels(csr, first.labels, active=np.zeros(n, dtype=bool), previous=first)
    parts = PK.connected_parts(_units(w).arrays(), first.labels)
    assert idle.labels.tolist() == PK.renumber(parts).tolist()
    assert idle.h_inf == pytest.approx(first.h_inf, abs=1e-12)
    moved = w * rng.uniform(0.5, 1.5, size=w.shape)
    moved = np.triu(moved, 1) + np.triu(moved, 1).T
    active = rng.random(n) < 0.5
    again = warm_levels(sp.csr_array(moved), first.labels, active=active, previous=first)
    h1 = tree_entropy(moved, tuple(range(n)))
    assert again.h2 <= h1 + entropy_change(_units(moved), first.labels) + 1e-12
    assert again.h_inf <= again.h2 + 1e-12
    assert again.h_inf >= optimal_tree(moved, None).entropy - 1e-9


def test_row_change_is_the_dense_l1_per_row() -> None:
    rng = np.random.default_rng(5)
    x = rng.random((2, 60, 2)) * 4
    a, b = (proximity_graph(x[t], radius=1.0, beta=0, gamma=0) for t in range(2))
    np.testing.assert_allclose(
        row_change(b, a), np.abs(b.toarray() - a.toarray()).sum(axis=1), rtol=1e-12, atol=1e-15
    )
    assert graph_change(b.toarray(), a.toarray()) == pytest.approx(graph_change(b, a))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"dirty": -1.0}, r"dirty=-1.0 must be a finite number >= 0 .*default 0.05"),
        ({"dirty": float("inf")}, r"dirty=inf must be a finite number >= 0"),
        ({"radius": 0.0}, r"radius=0.0 must be a finite number > 0, or None \(dense\)"),
        ({"radius": "1"}, r"radius='1' must be a finite number"),
        ({"warm_start": 1}, r"warm_start=1 must be True or False"),
        ({"rebuild": -0.1}, r"rebuild=-0.1 must be a number >= 0 .*default 1.0"),
        ({"rebuild": float("nan")}, r"rebuild=nan must be a number >= 0"),
    ],
)
def test_bad_timeline_options_are_refused(kwargs: dict, match: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(CollabError, match=match):
        entropy_timeline(Trajectory(np.zeros((2, 3, 2))), **kwargs)


def test_too_many_cells_points_to_the_sparse_path() -> None:
    tr = Trajectory(np.zeros((2, 5001, 2)))
    with pytest.raises(CollabError, match=r"or sparse graphs \(radius=...\)"):
        entropy_timeline(tr)
