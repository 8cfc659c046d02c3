"""Graph families shared by the entropy tests."""

from __future__ import annotations

import numpy as np
import pytest

from collabmarl.entropy import interaction_graph


def random_graph(rng: np.random.Generator, n: int, kind: str) -> np.ndarray:
    """A symmetric, non-negative, zero-diagonal [n, n] matrix of the named family."""
    if kind == "empty":
        return np.zeros((n, n))
    if kind == "kernel":
        x = rng.normal(size=(6, n, 2))
        v = rng.normal(size=(6, n, 2)) * 0.3
        return interaction_graph(x, v, alpha=1.0, beta=0.5, gamma=0.01, dt=0.1, tau=0.05)[-1]
    if kind == "inverse":
        x = rng.normal(size=(1, n, 2))
        return interaction_graph(x, kernel="inverse", beta=0, gamma=0, tau=0.5)[0]
    if kind == "integer":
        w = rng.integers(0, 4, size=(n, n)).astype(float)
    elif kind == "sparse":  # isolated vertices likely
        w = rng.random((n, n)) * (rng.random((n, n)) < 0.3)
    elif kind == "disconnected":
        w = rng.random((n, n))
        cut = n // 2
        w[:cut, cut:] = 0.0
        w[cut:, :cut] = 0.0
    else:  # dense
        w = rng.random((n, n))
    w = np.triu(w, 1)
    return w + w.T


@pytest.fixture
def make_graph():  # type: ignore[no-untyped-def]
    """``make_graph(rng, n, kind)``; kinds: dense, sparse, disconnected, empty, integer, kernel,
    inverse (test modules cannot import conftest under --import-mode=importlib)."""
    return random_graph
