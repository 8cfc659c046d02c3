"""Greedy low-entropy encoding trees for swarms of hundreds to tens of thousands of agents.

Communities are merged on a heap, adjacent pairs only: merging two communities with no edge
between them never lowers H^2 (``docs/paper-notes.md`` §6), so on a sparse graph each step
costs O(deg log m).
Each candidate's entropy change is O(1) from (vol, g) of the two communities and the cut between
them. ``height=None`` instead merges root children under a new binary node, whose change is
:math:`(2 w_{XY} / \\mathrm{vol}\\,G) \\log_2 (\\mathrm{vol}(X \\cup Y) / \\mathrm{vol}\\,G) \\le 0`
(``docs/paper-notes.md`` §3), giving a full hierarchy.

References
----------
Li & Pan (2016), IEEE Trans. Inf. Theory 62(6). doi:10.1109/TIT.2016.2555904
"""

from __future__ import annotations

import heapq
import math
from typing import Any

import numpy as np
import scipy.sparse as sp

from collabmarl.entropy.tree import EncodingTree, degree_entropy
from collabmarl.entropy.validation import Tree, check_height, check_weights
from collabmarl.errors import CollabError

__all__ = ["greedy_tree"]

_STOP = 1e-12


def greedy_tree(
    weights: Any, height: int | None = 2, *, allow_self_loops: bool = False
) -> EncodingTree:
    r"""A low-entropy encoding tree by greedy merging of adjacent communities (not exact).

    ``height=2`` starts from singletons and repeatedly merges the adjacent pair of communities
    whose merge lowers

    .. math::

        H^2 = \sum_X \left[ \frac{g_X}{\mathrm{vol}\,G}
              \log_2\frac{\mathrm{vol}\,G}{\mathrm{vol}\,X}
              + \sum_{i \in X} \frac{d_i}{\mathrm{vol}\,G}\log_2\frac{\mathrm{vol}\,X}{d_i}\right]

    the most, until no merge lowers it. ``height=None`` builds a binary hierarchy by merging the
    pair of root children with the most negative change; ``height=1`` is the flat tree.

    Parameters
    ----------
    weights : scipy.sparse matrix or array_like, shape [n, n]
        Symmetric, non-negative, finite, zero diagonal. Use
        :func:`collabmarl.entropy.proximity_graph` to build one without a dense n x n matrix.
    height : {2, None, 1}, default 2

    Returns
    -------
    EncodingTree
        With ``method="greedy"``: an upper bound on H^2 (or H^inf).

    References
    ----------
    Li & Pan (2016), IEEE Trans. Inf. Theory 62(6). doi:10.1109/TIT.2016.2555904

    Examples
    --------
    >>> import numpy as np
    >>> W = np.zeros((4, 4))
    >>> W[0, 1] = W[1, 0] = W[2, 3] = W[3, 2] = 1.0
    >>> W[1, 2] = W[2, 1] = 0.1
    >>> greedy_tree(W).as_tuple()
    ((0, 1), (2, 3))
    """
    height = check_height(height)
    if height not in (None, 1, 2):
        raise CollabError(
            f"greedy_tree(height={height}) is not available; use height=2 (communities), None "
            "(binary hierarchy) or 1, or optimal_tree for an exact height-k tree"
        )
    w = sp.csr_array(check_weights(weights, allow_self_loops=allow_self_loops))
    n = w.shape[0]
    deg = np.asarray(w.sum(axis=1)).ravel()
    vol_g = float(deg.sum())
    if height == 1 or vol_g <= 0:
        entropy = degree_entropy(deg) if vol_g > 0 else 0.0
        return EncodingTree(tuple(range(n)), entropy, n, "greedy", height)
    if height == 2:
        root, entropy = _merge_two(w, deg, vol_g)
    else:
        root, entropy = _merge_binary(w, deg, vol_g)
    return EncodingTree(root, entropy, n, "greedy", height)


def _adjacency(w: sp.csr_array) -> list[dict[int, float]]:
    ip, ix, data = w.indptr, w.indices.tolist(), w.data.tolist()
    return [
        dict(zip(ix[ip[i] : ip[i + 1]], data[ip[i] : ip[i + 1]], strict=True))
        for i in range(w.shape[0])
    ]


def _merge_two(w: sp.csr_array, deg: np.ndarray, vol_g: float) -> tuple[Tree, float]:
    n = w.shape[0]
    adj = _adjacency(w)
    vol = deg.tolist()
    g = deg.tolist()
    inv = 1.0 / vol_g
    log2, log_v = math.log2, math.log2(vol_g)

    def phi(v: float, cut: float) -> float:
        return (cut * (log_v - log2(v)) + v * log2(v)) * inv

    cost = [phi(vol[i], g[i]) if vol[i] > 0 else 0.0 for i in range(n)]
    stamp = [0] * n
    members = [[i] for i in range(n)]
    alive = [True] * n
    heap: list[tuple[float, int, int, int, int]] = []
    for a in range(n):
        for b, wab in adj[a].items():
            if a < b:
                delta = phi(vol[a] + vol[b], g[a] + g[b] - 2.0 * wab) - cost[a] - cost[b]
                heap.append((delta, a, b, 0, 0))
    heapq.heapify(heap)
    tol = _STOP * (1.0 + log_v)
    while heap:
        delta, a, b, sa, sb = heapq.heappop(heap)
        if not (alive[a] and alive[b]) or stamp[a] != sa or stamp[b] != sb:
            continue
        if delta >= -tol:
            break
        if len(adj[a]) < len(adj[b]):
            a, b = b, a  # keep a, absorb b: the smaller adjacency moves
        wab = _absorb(adj, a, b)
        vol[a] += vol[b]
        g[a] = max(g[a] + g[b] - 2.0 * wab, 0.0)
        cost[a] = phi(vol[a], g[a])
        members[a].extend(members[b])
        members[b] = []
        alive[b] = False
        stamp[a] += 1
        for x, wx in adj[a].items():
            d = phi(vol[a] + vol[x], g[a] + g[x] - 2.0 * wx) - cost[a] - cost[x]
            lo, hi = (a, x) if a < x else (x, a)
            heapq.heappush(heap, (d, lo, hi, stamp[lo], stamp[hi]))
    live = deg > 0
    shannon = float(np.sum(deg[live] * np.log2(deg[live]))) * inv
    entropy = sum(cost[i] for i in range(n) if alive[i]) - shannon
    modules = sorted(sorted(m) for m, keep in zip(members, alive, strict=True) if keep)
    root = tuple(tuple(m) if len(m) > 1 else m[0] for m in modules)
    return root, max(float(entropy), 0.0)


def _merge_binary(w: sp.csr_array, deg: np.ndarray, vol_g: float) -> tuple[Tree, float]:
    n = w.shape[0]
    adj = _adjacency(w)
    vol = deg.tolist()
    stamp = [0] * n
    node: list[Tree | None] = list(range(n))
    first = list(range(n))  # smallest agent under each root child, to order children
    alive = [True] * n
    scale = 2.0 / vol_g
    log2, log_v = math.log2, math.log2(vol_g)
    heap = [
        (scale * wab * (log2(vol[a] + vol[b]) - log_v), a, b, 0, 0)
        for a in range(n)
        for b, wab in adj[a].items()
        if a < b
    ]
    heapq.heapify(heap)
    entropy = degree_entropy(deg)
    while heap:
        delta, a, b, sa, sb = heapq.heappop(heap)
        if not (alive[a] and alive[b]) or stamp[a] != sa or stamp[b] != sb:
            continue
        if delta >= -_STOP:
            break
        entropy += delta
        left, right = (a, b) if first[a] < first[b] else (b, a)
        merged = (node[left], node[right])
        if len(adj[a]) < len(adj[b]):
            a, b = b, a
        _absorb(adj, a, b)
        vol[a] += vol[b]
        node[a], node[b] = merged, None
        first[a] = min(first[a], first[b])
        alive[b] = False
        stamp[a] += 1
        for x, wx in adj[a].items():
            d = scale * wx * (log2(vol[a] + vol[x]) - log_v)
            lo, hi = (a, x) if a < x else (x, a)
            heapq.heappush(heap, (d, lo, hi, stamp[lo], stamp[hi]))
    kids = sorted((first[i], i) for i in range(n) if alive[i])
    children = [node[i] for _, i in kids]
    if len(children) == 1 and isinstance(children[0], tuple):
        return children[0], max(float(entropy), 0.0)
    return tuple(children), max(float(entropy), 0.0)


def _absorb(adj: list[dict[int, float]], a: int, b: int) -> float:
    """Merge community ``b`` into ``a`` in the adjacency lists; returns the weight w(a, b)."""
    wab = adj[a].pop(b)
    del adj[b][a]
    for x, wx in adj[b].items():
        adj[a][x] = adj[a].get(x, 0.0) + wx
        ax = adj[x]
        del ax[b]
        ax[a] = ax.get(a, 0.0) + wx
    adj[b] = {}
    return wab
