"""Numba kernels of the greedy partitions' local search (:mod:`collabmarl.entropy.partition`).

A graph of units is ``graph = (indptr, indices, data, vol, cut, s)``; the modules' statistics
are ``stats = (vol, cut, s, size, cost)``, indexed by module id in 0..m-1; and
``scale = (log2 vol_P, 1 / vol(G), tolerance)``. The cost of a module X is

    phi(X) = [ g_X · log2(vol_P / vol_X) + s_X · log2(vol_X) ] / vol(G)

and a move is taken only when it lowers the total by more than the tolerance.

References: Li & Pan (2016), IEEE Trans. Inf. Theory 62(6). doi:10.1109/TIT.2016.2555904
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Units moved at random to start each perturbation of the best partition.
KICK = 3
#: Chance that a perturbed unit joins a neighbour's module rather than a new one.
JOIN = 0.8

Graph = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
Stats = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
Scale = tuple[float, float, float]


@njit(cache=True)
def _phi(vol: float, cut: float, s: float, scale: Scale) -> float:  # pragma: no cover
    if vol <= 0.0:
        return 0.0
    lv = np.log2(vol)
    return (cut * (scale[0] - lv) + s * lv) * scale[1]


@njit(cache=True)
def _module_stats(graph: Graph, label: np.ndarray, scale: Scale) -> Stats:  # pragma: no cover
    """vol, g, s, size and cost of every module, from scratch."""
    ip, ix, wx, uvol, ucut, us = graph
    m = uvol.shape[0]
    vol = np.zeros(m)
    cut = np.zeros(m)
    s = np.zeros(m)
    size = np.zeros(m, dtype=np.int64)
    for u in range(m):
        a = label[u]
        vol[a] += uvol[u]
        s[a] += us[u]
        size[a] += 1
        inner = 0.0
        for p in range(ip[u], ip[u + 1]):
            if label[ix[p]] == a:
                inner += wx[p]
        cut[a] += ucut[u] - inner
    cost = np.zeros(m)
    for a in range(m):
        if cut[a] <= 1e-12 * vol[a]:
            cut[a] = 0.0  # rounding of a module with no edge leaving it
        if size[a]:
            cost[a] = _phi(vol[a], cut[a], s[a], scale)
    return vol, cut, s, size, cost


@njit(cache=True)
def partition_cost(graph: Graph, label: np.ndarray, scale: Scale) -> float:  # pragma: no cover
    return _module_stats(graph, label, scale)[4].sum()


@njit(cache=True)
def _links(graph: Graph, label: np.ndarray, u: int, acc: np.ndarray, seen: np.ndarray,
           touched: np.ndarray) -> int:  # fmt: skip  # pragma: no cover
    """acc[b] = w(u, module b) for the modules b adjacent to u, listed in touched[:count]."""
    ip, ix, wx = graph[0], graph[1], graph[2]
    nt = 0
    for p in range(ip[u], ip[u + 1]):
        b = label[ix[p]]
        if not seen[b]:
            seen[b] = True
            touched[nt] = b
            nt += 1
        acc[b] += wx[p]
    return nt


@njit(cache=True)
def _move(graph: Graph, label: np.ndarray, stats: Stats, scale: Scale, u: int, to: int,
          k_from: float, k_to: float) -> None:  # fmt: skip  # pragma: no cover
    """Move unit u to module ``to``, given its weights k_from, k_to to its old and new module."""
    uvol, ucut, us = graph[3], graph[4], graph[5]
    vol, cut, s, size, cost = stats
    a = label[u]
    vol[a] -= uvol[u]
    cut[a] = max(cut[a] - ucut[u] + 2.0 * k_from, 0.0)
    s[a] -= us[u]
    size[a] -= 1
    cost[a] = _phi(vol[a], cut[a], s[a], scale) if size[a] else 0.0
    vol[to] += uvol[u]
    cut[to] = max(cut[to] + ucut[u] - 2.0 * k_to, 0.0)
    s[to] += us[u]
    size[to] += 1
    cost[to] = _phi(vol[to], cut[to], s[to], scale)
    label[u] = to


@njit(cache=True)
def _leave(graph: Graph, stats: Stats, scale: Scale, u: int, a: int,
           k_in: float) -> float:  # fmt: skip  # pragma: no cover
    """Change of cost when unit u leaves its module a (its weight to the rest of a is k_in)."""
    vol, cut, s, size, cost = stats
    if size[a] == 1:
        return -cost[a]
    d, gu, su = graph[3][u], graph[4][u], graph[5][u]
    return _phi(vol[a] - d, cut[a] - gu + 2.0 * k_in, s[a] - su, scale) - cost[a]


@njit(cache=True)
def _join(graph: Graph, stats: Stats, scale: Scale, u: int, b: int,
          k_b: float) -> float:  # fmt: skip  # pragma: no cover
    """Change of cost when unit u joins module b (its weight to b is k_b)."""
    vol, cut, s, _, cost = stats
    d, gu, su = graph[3][u], graph[4][u], graph[5][u]
    return _phi(vol[b] + d, cut[b] + gu - 2.0 * k_b, s[b] + su, scale) - cost[b]


@njit(cache=True)
def _unit_moves(graph: Graph, label: np.ndarray, stats: Stats,
                scale: Scale) -> int:  # fmt: skip  # pragma: no cover
    """Sweep the units in order, each to its best module, until a sweep moves none."""
    uvol, ucut, us = graph[3], graph[4], graph[5]
    size = stats[3]
    m = uvol.shape[0]
    acc = np.zeros(m)
    seen = np.zeros(m, dtype=np.bool_)
    touched = np.empty(m, dtype=np.int64)
    empty = np.empty(m, dtype=np.int64)
    n_empty = 0
    for a in range(m - 1, -1, -1):
        if size[a] == 0:
            empty[n_empty] = a
            n_empty += 1
    total = 0
    moved = 1
    while moved:
        moved = 0
        for u in range(m):
            if uvol[u] <= 0.0:
                continue
            a = label[u]
            nt = _links(graph, label, u, acc, seen, touched)
            rem = _leave(graph, stats, scale, u, a, acc[a])
            best, to = 0.0, a
            if size[a] > 1:
                alone = rem + _phi(uvol[u], ucut[u], us[u], scale)
                if alone < best:
                    best, to = alone, -1
            for t in range(nt):
                b = touched[t]
                if b != a:
                    delta = rem + _join(graph, stats, scale, u, b, acc[b])
                    if delta < best:
                        best, to = delta, b
            if to != a and best < -scale[2]:
                if to == -1:
                    n_empty -= 1
                    to = empty[n_empty]
                _move(graph, label, stats, scale, u, to, acc[a], acc[to])
                if size[a] == 0:
                    empty[n_empty] = a
                    n_empty += 1
                moved += 1
            for t in range(nt):
                acc[touched[t]] = 0.0
                seen[touched[t]] = False
        total += moved
    return total


@njit(cache=True)
def _dissolve(graph: Graph, label: np.ndarray, stats: Stats,
              scale: Scale) -> bool:  # fmt: skip  # pragma: no cover
    """Try to empty each module into its adjacent modules; keep each attempt that lowers the
    cost. Units that joined a module during the sweep stay in it."""
    uvol = graph[3]
    vol, cut, s, size, cost = stats
    m = uvol.shape[0]
    order = np.argsort(label, kind="mergesort")
    start = np.zeros(m + 1, dtype=np.int64)
    for u in range(m):
        start[label[u] + 1] += 1
    for a in range(m):
        start[a + 1] += start[a]
    acc = np.zeros(m)
    seen = np.zeros(m, dtype=np.bool_)
    touched = np.empty(m, dtype=np.int64)
    saved = np.zeros(m, dtype=np.bool_)
    saved_ids = np.empty(m, dtype=np.int64)
    saved_stats = np.empty((m, 5))
    moved = np.empty(m, dtype=np.int64)
    changed = False
    for c in range(m):
        if size[c] < 2:
            continue
        n_saved = 0
        n_moved = 0
        total = 0.0
        for q in range(start[c], start[c + 1]):
            u = order[q]
            if label[u] != c or uvol[u] <= 0.0:
                continue
            nt = _links(graph, label, u, acc, seen, touched)
            rem = _leave(graph, stats, scale, u, c, acc[c])
            best, to = np.inf, -1
            for t in range(nt):
                b = touched[t]
                if b != c:
                    delta = rem + _join(graph, stats, scale, u, b, acc[b])
                    if delta < best:
                        best, to = delta, b
            if to >= 0:
                for x in (c, to):
                    if not saved[x]:
                        saved[x] = True
                        saved_ids[n_saved] = x
                        saved_stats[n_saved, 0] = vol[x]
                        saved_stats[n_saved, 1] = cut[x]
                        saved_stats[n_saved, 2] = s[x]
                        saved_stats[n_saved, 3] = size[x]
                        saved_stats[n_saved, 4] = cost[x]
                        n_saved += 1
                _move(graph, label, stats, scale, u, to, acc[c], acc[to])
                moved[n_moved] = u
                n_moved += 1
                total += best
            for t in range(nt):
                acc[touched[t]] = 0.0
                seen[touched[t]] = False
        if n_moved and total < -scale[2]:
            changed = True
        else:
            for q in range(n_moved):
                label[moved[q]] = c
            for q in range(n_saved):
                x = saved_ids[q]
                vol[x] = saved_stats[q, 0]
                cut[x] = saved_stats[q, 1]
                s[x] = saved_stats[q, 2]
                size[x] = int(saved_stats[q, 3])
                cost[x] = saved_stats[q, 4]
        for q in range(n_saved):
            saved[saved_ids[q]] = False
    return changed


@njit(cache=True)
def aggregate(graph: Graph, label: np.ndarray) -> tuple[Graph, np.ndarray]:  # pragma: no cover
    """The modules of ``label`` as units (their graph, vol, cut, s), and the unit of each."""
    ip, ix, wx, uvol, ucut, us = graph
    m = uvol.shape[0]
    renum = np.full(m, -1, dtype=np.int64)
    k = 0
    for u in range(m):
        if renum[label[u]] < 0:
            renum[label[u]] = k
            k += 1
    unit = np.empty(m, dtype=np.int64)
    for u in range(m):
        unit[u] = renum[label[u]]
    order = np.argsort(unit, kind="mergesort")
    cvol = np.zeros(k)
    ccut = np.zeros(k)
    cs = np.zeros(k)
    cip = np.zeros(k + 1, dtype=np.int64)
    cix = np.empty(ix.shape[0], dtype=np.int64)
    cwx = np.empty(ix.shape[0])
    acc = np.zeros(k)
    seen = np.zeros(k, dtype=np.bool_)
    touched = np.empty(k, dtype=np.int64)
    nnz = 0
    q = 0
    for a in range(k):
        nt = 0
        while q < m and unit[order[q]] == a:
            u = order[q]
            q += 1
            cvol[a] += uvol[u]
            cs[a] += us[u]
            ccut[a] += ucut[u]
            for p in range(ip[u], ip[u + 1]):
                b = unit[ix[p]]
                if b == a:
                    ccut[a] -= wx[p]
                else:
                    if not seen[b]:
                        seen[b] = True
                        touched[nt] = b
                        nt += 1
                    acc[b] += wx[p]
        for t in range(nt):
            b = touched[t]
            cix[nnz] = b
            cwx[nnz] = acc[b]
            nnz += 1
            acc[b] = 0.0
            seen[b] = False
        cip[a + 1] = nnz
        if ccut[a] <= 1e-12 * cvol[a]:
            ccut[a] = 0.0
    return (cip, cix[:nnz], cwx[:nnz], cvol, ccut, cs), unit


@njit(cache=True)
def improve(graph: Graph, label: np.ndarray, scale: Scale) -> None:  # pragma: no cover
    """Unit moves and dissolves, then moves at coarser levels, until no level changes."""
    while True:
        stats = _module_stats(graph, label, scale)
        _unit_moves(graph, label, stats, scale)
        while _dissolve(graph, label, stats, scale):
            _unit_moves(graph, label, stats, scale)
        changed = False
        while True:
            coarse, unit = aggregate(graph, label)
            clabel = np.arange(coarse[3].shape[0])
            if _unit_moves(coarse, clabel, _module_stats(coarse, clabel, scale), scale) == 0:
                break
            for u in range(label.shape[0]):
                label[u] = clabel[unit[u]]
            changed = True
        if not changed:
            return


@njit(cache=True)
def _region(
    graph: Graph, label: np.ndarray, u: int
) -> tuple[Graph, np.ndarray]:  # pragma: no cover
    """The units of u's module and of the modules adjacent to it, as a graph of their own, and
    their indices in ``graph``."""
    ip, ix = graph[0], graph[1]
    m = label.shape[0]
    mark = np.zeros(m, dtype=np.bool_)
    mark[label[u]] = True
    for v in range(m):
        if label[v] == label[u]:
            for p in range(ip[v], ip[v + 1]):
                mark[label[ix[p]]] = True
    index = np.flatnonzero(mark[label])
    return restrict(graph, index), index


@njit(cache=True)
def restrict(graph: Graph, index: np.ndarray) -> Graph:  # pragma: no cover
    """The units ``index`` as a graph of their own; their edges to other units stay in the cut."""
    ip, ix, wx, uvol, ucut, us = graph
    pos = np.full(uvol.shape[0], -1, dtype=np.int64)
    pos[index] = np.arange(index.shape[0])
    k = index.shape[0]
    sip = np.zeros(k + 1, dtype=np.int64)
    for q in range(k):
        v = index[q]
        sip[q + 1] = sip[q]
        for p in range(ip[v], ip[v + 1]):
            if pos[ix[p]] >= 0:
                sip[q + 1] += 1
    six = np.empty(sip[k], dtype=np.int64)
    swx = np.empty(sip[k])
    for q in range(k):
        v = index[q]
        t = sip[q]
        for p in range(ip[v], ip[v + 1]):
            if pos[ix[p]] >= 0:
                six[t] = pos[ix[p]]
                swx[t] = wx[p]
                t += 1
    return sip, six, swx, uvol[index], ucut[index], us[index]


@njit(cache=True)
def renumber(label: np.ndarray) -> np.ndarray:  # pragma: no cover
    """Module ids 0, 1, ... in order of first appearance."""
    new = np.full(label.max() + 1, -1, dtype=np.int64)
    out = np.empty_like(label)
    k = 0
    for u in range(label.shape[0]):
        if new[label[u]] < 0:
            new[label[u]] = k
            k += 1
        out[u] = new[label[u]]
    return out


@njit(cache=True)
def perturb_and_search(graph: Graph, best: np.ndarray, scale: Scale,
                        draws: np.ndarray) -> None:  # fmt: skip  # pragma: no cover
    """Iterated local search, one row of ``draws`` (uniforms in [0, 1)) per perturbation: pick a
    unit, take its module and the adjacent ones, move a few of their units, search that region
    again and keep the result where its cost is lower. Only the region's modules change, so the
    region's cost decides."""
    active = np.flatnonzero(graph[3] > 0.0)
    if active.shape[0] < 2:
        return
    for r in range(draws.shape[0]):
        row = draws[r]
        sub, index = _region(graph, best, active[int(row[0] * active.shape[0])])
        before = renumber(best[index])
        trial = before.copy()
        sip, six = sub[0], sub[1]
        k = index.shape[0]
        fresh = before.max() + 1
        for j in range(KICK):
            u = int(row[1 + 3 * j] * k)
            degree = sip[u + 1] - sip[u]
            if degree and (row[2 + 3 * j] < JOIN or fresh >= k):
                trial[u] = trial[six[sip[u] + int(row[3 + 3 * j] * degree)]]
            elif fresh < k:
                trial[u] = fresh
                fresh += 1
        improve(sub, trial, scale)
        if partition_cost(sub, trial, scale) < partition_cost(sub, before, scale) - scale[2]:
            shift = best.max() + 1
            for q in range(k):
                best[index[q]] = shift + trial[q]
            best[:] = renumber(best)
