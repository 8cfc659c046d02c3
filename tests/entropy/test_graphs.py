"""Interaction graphs (eq. 3.5/3.6) against a plain double loop, and their input checks."""

from __future__ import annotations

import numpy as np
import pytest

from collabmarl.entropy import GraphConfig, interaction_graph, proximity_graph
from collabmarl.errors import CollabError


def _loop(x, v, a, cfg: GraphConfig) -> np.ndarray:  # type: ignore[no-untyped-def]
    t_len, n, _ = x.shape
    out = np.zeros((t_len, n, n))
    for t in range(t_len):
        for i in range(n):
            for j in range(n):
                if i == j:
                    continue
                dx, dv, da = (np.linalg.norm(q[t, i] - q[t, j]) for q in (x, v, a))
                if cfg.kernel == "gaussian":
                    w = np.exp(-cfg.alpha * (dx**2 + cfg.beta * dv**2 + cfg.gamma * da**2))
                else:
                    w = 1.0 / (dx + cfg.beta * dv + cfg.gamma * da + cfg.eps)
                out[t, i, j] = w if w > cfg.tau else 0.0
    return out


@pytest.mark.parametrize("kernel", ["gaussian", "inverse"])
@pytest.mark.parametrize("d", [2, 3])
def test_kernels_match_the_formula(kernel: str, d: int) -> None:
    rng = np.random.default_rng(d)
    x, v, a = (rng.normal(size=(4, 5, d)) for _ in range(3))
    cfg = GraphConfig(kernel=kernel, alpha=0.7, beta=0.3, gamma=0.2, eps=0.01, tau=0.1)  # type: ignore[arg-type]
    got = interaction_graph(
        x, v, a, kernel=kernel, alpha=0.7, beta=0.3, gamma=0.2, eps=0.01, tau=0.1
    )
    np.testing.assert_allclose(got, _loop(x, v, a, cfg), rtol=1e-12)
    assert (np.diagonal(got, axis1=1, axis2=2) == 0).all()
    np.testing.assert_array_equal(got, got.transpose(0, 2, 1))


def test_missing_derivatives_are_finite_differences() -> None:
    rng = np.random.default_rng(0)
    x = np.cumsum(rng.normal(size=(8, 4, 2)), axis=0)
    v = np.gradient(x, 0.1, axis=0)
    a = np.gradient(v, 0.1, axis=0)
    np.testing.assert_allclose(interaction_graph(x, dt=0.1), interaction_graph(x, v, a))
    np.testing.assert_allclose(interaction_graph(x, v, dt=0.1), interaction_graph(x, v, a))


def test_threshold_is_strict() -> None:
    x = np.array([[[0.0, 0.0], [1.0, 0.0]]])
    w_at = np.exp(-1.0)
    assert interaction_graph(x, beta=0, gamma=0, tau=w_at)[0, 0, 1] == 0.0
    assert interaction_graph(x, beta=0, gamma=0, tau=w_at * 0.999)[0, 0, 1] == w_at


@pytest.mark.parametrize("reduce", ["mean", "sum"])
def test_window(reduce: str) -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(size=(6, 3, 2))
    base = interaction_graph(x, beta=0, gamma=0)
    got = interaction_graph(x, beta=0, gamma=0, window=3, reduce=reduce)
    for t in range(6):
        part = base[max(0, t - 2) : t + 1]
        want = part.mean(0) if reduce == "mean" else part.sum(0)
        np.testing.assert_allclose(got[t], want)


def test_proximity_graph_matches_dense_when_radius_covers_all() -> None:
    rng = np.random.default_rng(3)
    x, v = rng.random((30, 2)), rng.normal(size=(30, 2))
    sparse = proximity_graph(x, v, radius=10.0, gamma=0, tau=0.2).toarray()
    dense = interaction_graph(x[None], v[None], gamma=0, tau=0.2)[0]
    np.testing.assert_allclose(sparse, dense)
    knn = proximity_graph(x, k=3, beta=0, gamma=0)
    assert (knn.toarray() == knn.toarray().T).all() and knn.nnz >= 30 * 3


@pytest.mark.parametrize("d", [2, 3])
def test_grid_radius_pairs_match_the_kd_tree(d: int) -> None:
    """The cell list finds exactly query_pairs' pairs, points at distance == radius included
    (lattices of spacing radius), and the graph's weights stay those of the KD-tree pairs."""
    from scipy.spatial import cKDTree

    from collabmarl.entropy import graphs

    rng = np.random.default_rng(d)
    for trial in range(60):
        n = int(rng.integers(2, 300))
        r = float(rng.choice([0.05, 0.3, 1.0, 2.5, 7.0]))
        if trial % 3 == 0:
            x = rng.random((n, d)) * rng.choice([1.0, 5.0, 20.0])
        elif trial % 3 == 1:
            x = rng.integers(0, 6, size=(n, d)).astype(float) * r
        else:
            x = np.round(rng.random((n, d)) * 8, 1) - 3.0
            r = float(rng.choice([0.1, 0.3, 0.5, 1.0]))
        want = cKDTree(x).query_pairs(r, output_type="ndarray").astype(np.int64)
        got = graphs._radius_pairs(x, r)
        assert (got[:, 0] < got[:, 1]).all()
        key = np.array([n, 1])
        np.testing.assert_array_equal(np.sort(got @ key), np.sort(want @ key))
        g = proximity_graph(x, radius=r, beta=0, gamma=0, tau=0.0)
        i, j = want[:, 0], want[:, 1]
        w = np.exp(-np.sum((x[i] - x[j]) ** 2, axis=1))
        ref = np.zeros((n, n))
        ref[i, j] = ref[j, i] = w
        np.testing.assert_array_equal(g.toarray(), ref)
    far = np.array([[0.0] * d, [0.5] + [0.0] * (d - 1), [1e6] * d])  # sparse grid: the tree
    np.testing.assert_array_equal(graphs._radius_pairs(far, 1.0), [[0, 1]])


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"alpha": -1.0}, r"alpha=-1.0 must be finite and >= 0"),
        ({"beta": -0.5}, r"beta=-0.5 must be finite and >= 0"),
        ({"tau": float("nan")}, r"tau=nan must be finite"),
        ({"kernel": "inverse", "eps": 0.0}, r"eps=0.0 must be > 0 for the inverse kernel"),
        ({"kernel": "cosine"}, r"kernel='cosine' is unknown"),
        ({"window": 0}, r"window=0 must be an int >= 1"),
    ],
)
def test_bad_hyper_parameters(kwargs: dict, match: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(CollabError, match=match):
        interaction_graph(np.zeros((2, 3, 2)), dt=0.1, **kwargs)


def test_bad_arrays() -> None:
    x = np.zeros((3, 4, 2))
    x[1, 2, 0] = np.nan
    with pytest.raises(CollabError, match=r"positions\[1, 2, 0\] = nan is not finite"):
        interaction_graph(x, dt=0.1)
    with pytest.raises(CollabError, match=r"positions must have shape \[T, n, d\].*got \(4, 2\)"):
        interaction_graph(np.zeros((4, 2)), dt=0.1)
    with pytest.raises(CollabError, match=r"velocities has shape \(3, 5, 2\) but positions has"):
        interaction_graph(np.zeros((3, 4, 2)), np.zeros((3, 5, 2)), dt=0.1)
    with pytest.raises(CollabError, match=r"dt=None: velocities were not given"):
        interaction_graph(np.zeros((3, 4, 2)))
    with pytest.raises(CollabError, match=r"one frame has no finite differences"):
        interaction_graph(np.zeros((1, 4, 2)), dt=0.1)
    with pytest.raises(CollabError, match=r"needs radius=... or k=..."):
        proximity_graph(np.zeros((4, 2)), beta=0, gamma=0)
    with pytest.raises(CollabError, match=r"velocities are needed for beta=1.0"):
        proximity_graph(np.zeros((4, 2)), radius=1.0)
