"""Greedy solver: consistent entropy, no better than exact, sparse at scale."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from collabmarl.entropy import (
    greedy_tree,
    optimal_tree,
    proximity_graph,
    tree_entropy,
)
from collabmarl.errors import CollabError


@pytest.mark.parametrize("seed", range(40))
def test_greedy_is_consistent_and_never_beats_exact(seed: int, make_graph) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 11))
    w = make_graph(rng, n, ["dense", "sparse", "disconnected", "kernel"][seed % 4])
    for height in (2, None):
        g = greedy_tree(w, height)
        assert tree_entropy(w, g.as_tuple()) == pytest.approx(g.entropy, abs=1e-9)
        assert g.entropy >= optimal_tree(w, height).entropy - 1e-9
    assert greedy_tree(w, 1).entropy == pytest.approx(optimal_tree(w, 1).entropy)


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
    """A 3000-agent swarm: valid communities, the entropy that tree_entropy recomputes, and
    better than the flat tree (speed is in benchmarks/entropy_speed.py, not here)."""
    rng = np.random.default_rng(2)
    n = 3000
    x = rng.random((n, 2)) * np.sqrt(n * np.pi / 10)  # average degree about 10 at radius 1
    w = proximity_graph(x, radius=1.0, beta=0, gamma=0)
    g = greedy_tree(w)
    labels = g.communities()
    assert labels.shape == (n,) and labels[0] == 0
    assert tree_entropy(w, g.as_tuple()) == pytest.approx(g.entropy, abs=1e-9)
    assert g.entropy < greedy_tree(w, 1).entropy


def test_greedy_rejects_other_heights() -> None:
    with pytest.raises(CollabError, match=r"greedy_tree\(height=3\) is not available"):
        greedy_tree(np.zeros((3, 3)), 3)


def test_sparse_input_is_validated() -> None:
    bad = sp.csr_array(np.array([[0.0, 1.0], [0.0, 0.0]]))
    with pytest.raises(CollabError, match="not symmetric"):
        greedy_tree(bad)
    neg = sp.csr_array(np.array([[0.0, -1.0], [-1.0, 0.0]]))
    with pytest.raises(CollabError, match="negative weight -1.0"):
        greedy_tree(neg)
