"""Brute-force twins of the exact solvers: minimum structural entropy over all a(n) trees.

:func:`brute_force_minimum` evaluates every tree from :func:`enumerate_trees` (vectorised over
trees, for the tests). :func:`exhaustive_minimum` is the paper's method made fast: a numba
enumerator that builds all a(n) trees by inserting one agent at a time and evaluates each one.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np
from numba import njit

from collabmarl.entropy import kernels as K
from collabmarl.entropy.counting import ENUMERATE_MAX_AGENTS, enumerate_trees
from collabmarl.entropy.tree import EncodingTree, canonical_tree
from collabmarl.entropy.validation import (
    Tree,
    check_agent_count,
    check_height,
    check_weights,
    tree_height,
    tree_leaves,
)
from collabmarl.errors import CollabError

__all__ = ["brute_force_minimum", "exhaustive_minimum", "EXHAUSTIVE_MAX_AGENTS"]

#: Largest n for :func:`exhaustive_minimum` (a(12) = 1.9e11 trees would take hours).
EXHAUSTIVE_MAX_AGENTS = 11


def brute_force_minimum(
    weights: Any, height: int | None = None, *, allow_self_loops: bool = False
) -> EncodingTree:
    r"""Minimum of :math:`H^T(G)` over every encoding tree of height <= ``height``, by enumeration.

    .. math:: H^k(G) = \min_{T \in \mathcal{T}_n,\ \mathrm{height}(T) \le k} H^T(G)

    Independent of the dynamic programmes: vol and cut come straight from W, and all trees of
    :func:`enumerate_trees` are scored at once. For n <= ENUMERATE_MAX_AGENTS (8). The first
    minimum in enumeration order wins.

    References
    ----------
    Li & Pan (2016), IEEE Trans. Inf. Theory 62(6). doi:10.1109/TIT.2016.2555904

    >>> import numpy as np
    >>> from collabmarl.entropy import optimal_tree
    >>> W = np.array([[0, 2, 0], [2, 0, 1], [0, 1, 0]])
    >>> brute_force_minimum(W).entropy == optimal_tree(W).entropy
    True
    """
    height = check_height(height)
    w = check_weights(weights, allow_self_loops=allow_self_loops)
    w = w.toarray() if hasattr(w, "toarray") else w
    n = w.shape[0]
    if n > ENUMERATE_MAX_AGENTS:
        raise CollabError(
            f"brute_force_minimum is for n <= {ENUMERATE_MAX_AGENTS} agents, got n={n}; use "
            "optimal_tree (exact, fast) instead"
        )
    trees, node, parent, start, heights = _tree_table(n)
    bits = ((np.arange(1 << n)[:, None] >> np.arange(n)) & 1).astype(np.float64)
    vol = bits @ w.sum(axis=1)
    cut = ((bits @ w) * (1.0 - bits)).sum(axis=1)
    vol_g = vol[-1]
    if vol_g <= 0:
        scores = np.zeros(len(trees))
    else:
        live = cut[node] > 0
        terms = np.zeros(node.size)
        terms[live] = -cut[node[live]] / vol_g * np.log2(vol[node[live]] / vol[parent[live]])
        scores = np.add.reduceat(terms, start) if terms.size else np.zeros(len(trees))
    if height is not None:
        scores = np.where(heights <= height, scores, np.inf)
    best = int(np.argmin(scores))
    return EncodingTree(trees[best], float(scores[best]), n, "brute-force", height)


@lru_cache(maxsize=ENUMERATE_MAX_AGENTS)
def _tree_table(n: int) -> tuple[list[Tree], np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """All trees on n agents as flat (node mask, parent mask) pairs, grouped per tree."""
    trees = list(enumerate_trees(n))
    nodes: list[int] = []
    parents: list[int] = []
    start: list[int] = []
    for tree in trees:
        start.append(len(nodes))
        _pairs(tree, _mask(tree), nodes, parents)
    if n == 1:  # the single tree (0,) has one non-root node with g = 0
        nodes, parents, start = [1], [1], [0]
    heights = np.array([tree_height(t) for t in trees])
    return trees, np.array(nodes), np.array(parents), np.array(start), heights


def _mask(tree: Tree) -> int:
    return sum(1 << i for i in tree_leaves(tree))


def _pairs(tree: Tree, mask: int, nodes: list[int], parents: list[int]) -> None:
    if isinstance(tree, int):
        return
    for child in tree:
        cm = _mask(child)
        nodes.append(cm)
        parents.append(mask)
        _pairs(child, cm, nodes, parents)


def exhaustive_minimum(weights: Any, *, allow_self_loops: bool = False) -> tuple[EncodingTree, int]:
    """H^inf by scoring every one of the a(n) encoding trees: the paper's method, in numba.

    Returns the best tree and the number of trees scored (equal to a(n)). Exponential: use it to
    validate and to benchmark, and :func:`optimal_tree` otherwise.

    >>> import numpy as np
    >>> from collabmarl.entropy import optimal_tree
    >>> W = np.ones((4, 4)) - np.eye(4)
    >>> best, count = exhaustive_minimum(W)
    >>> count, round(best.entropy, 6) == round(optimal_tree(W).entropy, 6)
    (26, True)
    """
    w = check_weights(weights, allow_self_loops=allow_self_loops)
    w = np.ascontiguousarray(w.toarray() if hasattr(w, "toarray") else w)
    n = w.shape[0]
    check_agent_count(n)
    if n > EXHAUSTIVE_MAX_AGENTS:
        raise CollabError(
            f"exhaustive_minimum would score a({n}) trees; it is capped at "
            f"n <= {EXHAUSTIVE_MAX_AGENTS}. Use optimal_tree (exact, O(3^n)) instead"
        )
    vol_g = float(w.sum())
    if n == 1:
        return EncodingTree((0,), 0.0, 1, "exhaustive", None), 1
    big_g, big_l, c, _, _ = K.subset_stats(w, vol_g if vol_g > 0 else 1.0)
    best, count, parent = _enumerate_kernel(n, big_g, big_l, c)
    tree = canonical_tree(_from_parents(parent, n))
    entropy = float(best) if vol_g > 0 else 0.0
    return EncodingTree(tree, entropy, n, "exhaustive", None), int(count)


def _from_parents(parent: np.ndarray, n: int) -> Tree:
    kids: dict[int, list[int]] = {}
    root = -1
    for v, p in enumerate(parent.tolist()):
        if v >= n and p == -2:
            continue  # unused slot
        if p == -1:
            root = v
        else:
            kids.setdefault(p, []).append(v)

    def build(v: int) -> Tree:
        return v if v < n else tuple(build(k) for k in kids[v])

    return build(root)


@njit(cache=True)
def _enumerate_kernel(
    n: int, big_g: np.ndarray, big_l: np.ndarray, c: np.ndarray
) -> tuple[float, int, np.ndarray]:  # pragma: no cover
    """Insert agents 1..n-1 in turn, as a new child of an internal node or by subdividing the
    edge above any node (the root included). Every tree arises exactly once."""
    size = 2 * n - 1
    parent = np.full(size, -2, dtype=np.int64)
    mask = np.zeros(size, dtype=np.int64)
    for i in range(n):
        mask[i] = 1 << i
    parent[0] = -1
    root = 0
    ni = 0
    opt = np.zeros(n + 1, dtype=np.int64)
    nopt = np.zeros(n + 1, dtype=np.int64)
    kind = np.zeros(n + 1, dtype=np.int64)
    saved = np.zeros(n + 1, dtype=np.int64)
    best = np.inf
    best_parent = parent.copy()
    count = 0
    level = 1
    nopt[1] = 1
    while True:
        if opt[level] < nopt[level]:
            o = opt[level]
            bit = 1 << level
            if o < ni:
                u = n + o
                parent[level] = u
                kind[level] = 0
                a = u
                while a >= 0:
                    mask[a] |= bit
                    a = parent[a]
            else:
                j = o - ni
                x = j if j < level else n + (j - level)
                z = n + ni
                ni += 1
                p = parent[x]
                parent[z] = p
                parent[x] = z
                parent[level] = z
                mask[z] = mask[x] | bit
                kind[level] = 1
                saved[level] = x
                if p == -1:
                    root = z
                else:
                    a = p
                    while a >= 0:
                        mask[a] |= bit
                        a = parent[a]
            if level + 1 == n:
                total = 0.0
                for v in range(n):
                    m = mask[v]
                    total += big_g[m] * big_l[mask[parent[v]]] + c[m]
                for v in range(n, n + ni):
                    if v != root:
                        m = mask[v]
                        total += big_g[m] * big_l[mask[parent[v]]] + c[m]
                count += 1
                if total < best - 1e-12 * (1.0 + abs(total)):
                    best = total
                    best_parent[:] = parent
                ni, root = _undo(level, n, parent, mask, kind, saved, ni, root)
                opt[level] += 1
            else:
                level += 1
                opt[level] = 0
                nopt[level] = level + 2 * ni
        else:
            if level == 1:
                break
            level -= 1
            ni, root = _undo(level, n, parent, mask, kind, saved, ni, root)
            opt[level] += 1
    return best, count, best_parent


@njit(cache=True)
def _undo(
    level: int,
    n: int,
    parent: np.ndarray,
    mask: np.ndarray,
    kind: np.ndarray,
    saved: np.ndarray,
    ni: int,
    root: int,
) -> tuple[int, int]:  # pragma: no cover
    """Take agent ``level`` out again; returns the internal-node count and the root after."""
    bit = 1 << level
    if kind[level] == 0:
        a = parent[level]
        while a >= 0:
            mask[a] &= ~bit
            a = parent[a]
    else:
        z = parent[level]
        x = saved[level]
        p = parent[z]
        parent[x] = p
        parent[z] = -2
        a = p
        while a >= 0:
            mask[a] &= ~bit
            a = parent[a]
        ni -= 1
        if p == -1:
            root = x
    parent[level] = -2
    return ni, root
