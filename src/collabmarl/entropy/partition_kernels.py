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

#: A change must lower the cost by more than this, times 1 + |log2 vol_P|, to be taken.
STOP = 1e-12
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
def group_order(label: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
    """The units grouped by module, a stable counting sort of ``label`` (ids in 0..k-1):
    ``order`` [m] as ``np.argsort(label, kind="stable")`` gives it, and ``start`` [k + 1] with
    module a's units at ``order[start[a]:start[a + 1]]``; O(m + k) instead of O(m log m)."""
    m = label.shape[0]
    start = np.zeros(k + 1, dtype=np.int64)
    for u in range(m):
        start[label[u] + 1] += 1
    for a in range(k):
        start[a + 1] += start[a]
    fill = start[:-1].copy()
    order = np.empty(m, dtype=np.int64)
    for u in range(m):
        order[fill[label[u]]] = u
        fill[label[u]] += 1
    return order, start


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
def _empty_modules(size: np.ndarray) -> tuple[np.ndarray, int]:  # pragma: no cover
    """The ids of the empty modules as a stack, ``empty[:count]``, the lowest id on top."""
    m = size.shape[0]
    empty = np.empty(m, dtype=np.int64)
    count = 0
    for a in range(m - 1, -1, -1):
        if size[a] == 0:
            empty[count] = a
            count += 1
    return empty, count


@njit(cache=True)
def _unit_moves(graph: Graph, label: np.ndarray, stats: Stats,
                scale: Scale) -> int:  # fmt: skip  # pragma: no cover
    """Sweep the units in order, each to its best module, until a sweep moves none. The cost
    of each unit alone, phi({u}), is computed once, not at every visit."""
    uvol, ucut, us = graph[3], graph[4], graph[5]
    size = stats[3]
    m = uvol.shape[0]
    alone_cost = np.empty(m)
    for u in range(m):
        alone_cost[u] = _phi(uvol[u], ucut[u], us[u], scale)
    acc = np.zeros(m)
    seen = np.zeros(m, dtype=np.bool_)
    touched = np.empty(m, dtype=np.int64)
    empty, n_empty = _empty_modules(size)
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
                alone = rem + alone_cost[u]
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
def _unit_moves_local(graph: Graph, label: np.ndarray, stats: Stats, scale: Scale,
                      active: np.ndarray) -> int:  # fmt: skip  # pragma: no cover
    """:func:`_unit_moves` over the ``active`` units only: each visit clears its flag, and a
    unit that moves activates its neighbours; sweeps in order until none is active. Changes
    ``active`` in place. The unit move is written out in both kernels on purpose: as one shared
    ``@njit`` helper (even ``inline="always"``), ``greedy_tree`` on a 1,000-agent swarm took
    11 ms instead of 9."""
    ip, ix = graph[0], graph[1]
    uvol, ucut, us = graph[3], graph[4], graph[5]
    size = stats[3]
    m = uvol.shape[0]
    acc = np.zeros(m)
    seen = np.zeros(m, dtype=np.bool_)
    touched = np.empty(m, dtype=np.int64)
    empty, n_empty = _empty_modules(size)
    queue = np.flatnonzero(active)
    total = 0
    while queue.shape[0]:
        for q in queue:
            u = int(q)
            if not active[u]:
                continue
            active[u] = False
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
                total += 1
                for p in range(ip[u], ip[u + 1]):
                    active[ix[p]] = True
            for t in range(nt):
                acc[touched[t]] = 0.0
                seen[touched[t]] = False
        queue = np.flatnonzero(active)
    return total


@njit(cache=True)
def improve_local(graph: Graph, label: np.ndarray, scale: Scale,
                  active: np.ndarray) -> None:  # fmt: skip  # pragma: no cover
    """:func:`improve` without dissolving, its unit moves from the ``active`` units only
    (:func:`_unit_moves_local`), then moves at coarser levels over all modules; after a coarse
    move the units of the modules it merged, and their neighbours, are searched again (and,
    as in :func:`improve`, if they move none the search ends). ``active`` is used up."""
    ip, ix = graph[0], graph[1]
    m = label.shape[0]
    searched = False
    while True:
        stats = _module_stats(graph, label, scale)
        if _unit_moves_local(graph, label, stats, scale, active) == 0 and searched:
            return
        changed = False
        coarse, unit = aggregate(graph, label)
        while True:
            k = coarse[3].shape[0]
            clabel = np.arange(k)
            if _unit_moves(coarse, clabel, _module_stats(coarse, clabel, scale), scale) == 0:
                break
            count = np.zeros(k, dtype=np.int64)
            for c in range(k):
                count[clabel[c]] += 1
            for u in range(m):
                label[u] = clabel[unit[u]]
                if count[label[u]] > 1:
                    active[u] = True
                    for p in range(ip[u], ip[u + 1]):
                        active[ix[p]] = True
            changed = True
            coarse, unit = _coarsen(coarse, clabel, unit)
        if not changed:
            return
        searched = True


@njit(cache=True)
def _dissolve(graph: Graph, label: np.ndarray, stats: Stats,
              scale: Scale) -> bool:  # fmt: skip  # pragma: no cover
    """Try to empty each module into its adjacent modules; keep each attempt that lowers the
    cost. Units that joined a module during the sweep stay in it."""
    uvol = graph[3]
    vol, cut, s, size, cost = stats
    m = uvol.shape[0]
    order, start = group_order(label, m)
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
def _find(parent: np.ndarray, x: int) -> int:  # pragma: no cover
    """The module a merged-away module now belongs to (union-find, path halving)."""
    while parent[x] != x:
        parent[x] = parent[parent[x]]
        x = parent[x]
    return x


@njit(cache=True)
def _heap_push(key: np.ndarray, pair: np.ndarray, stamps: np.ndarray, count: int, k: float,
               p: int, st: int) -> None:  # fmt: skip  # pragma: no cover
    """Add (k, p, st) to the heap key[:count] (min first by key, then by pair)."""
    i = count
    while i > 0:
        up = (i - 1) >> 1
        if k < key[up] or (k == key[up] and p < pair[up]):
            key[i], pair[i], stamps[i] = key[up], pair[up], stamps[up]
            i = up
        else:
            break
    key[i], pair[i], stamps[i] = k, p, st


@njit(cache=True)
def _heap_fix(key: np.ndarray, pair: np.ndarray, stamps: np.ndarray, i: int,
              count: int) -> None:  # fmt: skip  # pragma: no cover
    """Move entry i down to its place in the heap key[:count]."""
    k, p, st = key[i], pair[i], stamps[i]
    while True:
        c = 2 * i + 1
        if c >= count:
            break
        if c + 1 < count and (
            key[c + 1] < key[c] or (key[c + 1] == key[c] and pair[c + 1] < pair[c])
        ):
            c += 1
        if key[c] < k or (key[c] == k and pair[c] < p):
            key[i], pair[i], stamps[i] = key[c], pair[c], stamps[c]
            i = c
        else:
            break
    key[i], pair[i], stamps[i] = k, p, st


@njit(cache=True)
def _merge_change(binary: bool, scale: Scale, vol: np.ndarray, cut: np.ndarray, s: np.ndarray,
                  cost: np.ndarray, a: int, x: int,
                  w: float) -> float:  # fmt: skip  # pragma: no cover
    """Change of H when modules a and x (weight w between them) merge: phi(a | x) - phi(a) -
    phi(x) for a partition, (2 w / vol G) log2(vol(a | x) / vol P) under a new binary node."""
    if binary:
        return 2.0 * scale[1] * w * (np.log2(vol[a] + vol[x]) - scale[0])
    merged = _phi(vol[a] + vol[x], cut[a] + cut[x] - 2.0 * w, s[a] + s[x], scale)
    return merged - cost[a] - cost[x]


#: Graphs of at most this many units merge on dense matrices (:func:`_merges_dense`).
DENSE = 48


@njit(cache=True)
def _row_min(change: np.ndarray, alive: np.ndarray, a: int) -> tuple[float, int]:
    """The smallest change[a, b] over live b > a, and the first b that has it."""
    best, arg = np.inf, -1
    for b in range(a + 1, change.shape[0]):
        if alive[b] and change[a, b] < best:
            best, arg = change[a, b], b
    return best, arg


@njit(cache=True)
def _merges_dense(graph: Graph, scale: Scale, binary: bool) -> tuple[
    np.ndarray, np.ndarray, np.ndarray, np.ndarray
]:  # fmt: skip  # pragma: no cover
    """:func:`merges` on dense matrices, for small graphs: the same merges in the same order
    (the pair with the least change, ties to the lower (lo, hi); the module with more
    neighbours keeps its id), with each row's least change kept up to date instead of a heap.
    """
    ip, ix, wx, uvol, ucut, us = graph
    m = uvol.shape[0]
    tol = -scale[2]
    vol = uvol.copy()
    cut = ucut.copy()
    s = us.copy()
    cost = np.zeros(m)
    if not binary:
        for a in range(m):
            cost[a] = _phi(vol[a], cut[a], s[a], scale)
    w = np.zeros((m, m))
    edge = np.zeros((m, m), dtype=np.bool_)
    for a in range(m):
        for p in range(ip[a], ip[a + 1]):
            w[a, ix[p]] = wx[p]
            edge[a, ix[p]] = True
    n_nb = np.diff(ip)
    change = np.full((m, m), np.inf)
    for a in range(m):
        for b in range(a + 1, m):
            if edge[a, b]:
                d = _merge_change(binary, scale, vol, cut, s, cost, a, b, w[a, b])
                if d < tol:
                    change[a, b] = d
    alive = np.ones(m, dtype=np.bool_)
    row = np.full(m, np.inf)
    arg = np.full(m, -1, dtype=np.int64)
    for a in range(m):
        row[a], arg[a] = _row_min(change, alive, a)
    parent = np.arange(m)
    k = max(m - 1, 0)
    pairs = np.empty((k, 2), dtype=np.int64)
    pair_w = np.empty(k)
    pair_d = np.empty(k)
    n_merges = 0
    while True:
        a, best = -1, np.inf
        for x in range(m):
            if alive[x] and row[x] < best:
                a, best = x, row[x]
        if a < 0:
            break
        b = arg[a]
        if n_nb[a] < n_nb[b]:
            a, b = b, a  # keep a, absorb b
        w_ab = w[a, b]
        alive[b] = False
        parent[b] = a
        count = 0
        for x in range(m):
            if not alive[x] or x == a:
                continue
            if edge[b, x]:
                if edge[a, x]:
                    n_nb[x] -= 1
                    w[a, x] = w[a, x] + w[b, x]
                else:
                    w[a, x] = 0.0 + w[b, x]
                    edge[a, x] = edge[x, a] = True
                w[x, a] = w[a, x]
            count += edge[a, x]
        n_nb[a] = count
        vol[a] += vol[b]
        cut[a] = max(cut[a] + cut[b] - 2.0 * w_ab, 0.0)
        s[a] += s[b]
        if not binary:
            cost[a] = _phi(vol[a], cut[a], s[a], scale)
        pairs[n_merges, 0] = a
        pairs[n_merges, 1] = b
        pair_w[n_merges] = w_ab
        pair_d[n_merges] = best
        n_merges += 1
        for x in range(m):
            if not alive[x] or x == a:
                continue
            d = np.inf
            if edge[a, x]:
                d = _merge_change(binary, scale, vol, cut, s, cost, a, x, w[a, x])
                if not d < tol:
                    d = np.inf
            lo, hi = (a, x) if a < x else (x, a)
            change[lo, hi] = d
        for x in range(m):
            if not alive[x]:
                continue
            if x == a or arg[x] == a or arg[x] == b:
                row[x], arg[x] = _row_min(change, alive, x)
            elif x < a and (change[x, a] < row[x] or (change[x, a] == row[x] and a < arg[x])):
                row[x], arg[x] = change[x, a], a
    label = np.empty(m, dtype=np.int64)
    for u in range(m):
        label[u] = _find(parent, u)
    return label, pairs[:n_merges], pair_w[:n_merges], pair_d[:n_merges]


@njit(cache=True)
def merges(graph: Graph, scale: Scale, binary: bool) -> tuple[
    np.ndarray, np.ndarray, np.ndarray, np.ndarray
]:  # fmt: skip  # pragma: no cover
    """Greedy merging of adjacent modules from single units: pop the pair with the most
    negative change from a heap (ties to the lower pair of ids), merge it, push the new
    module's pairs, until no change is below -tolerance (:func:`_merge_change`).

    Each module keeps a list of (unit, weight) entries for its edges, compacted when it merges;
    a unit in a list stands for the module it has merged into since (union-find). The module
    with more neighbouring modules absorbs the other and keeps its id. A pair whose change is
    not below -tolerance never merges, so it is not pushed.

    Returns the module of each unit [m] (the id of a unit in it), and per merge, in order, the
    two module ids [k, 2] (the keeper first), the weight between them [k] and the change [k].
    """
    ip, ix, wx, uvol, ucut, us = graph
    m = uvol.shape[0]
    if m <= DENSE:
        return _merges_dense(graph, scale, binary)
    tol = -scale[2]
    vol = uvol.copy()
    cut = ucut.copy()
    s = us.copy()
    cost = np.zeros(m)
    if not binary:
        for a in range(m):
            cost[a] = _phi(vol[a], cut[a], s[a], scale)
    parent = np.arange(m)
    stamp = np.zeros(m, dtype=np.int64)
    n_nb = np.diff(ip)
    # Edge lists, in one pool: module a's are pool[begin[a] : begin[a] + length[a]].
    pool_id = ix.copy()
    pool_w = wx.copy()
    begin = ip[:-1].copy()
    length = n_nb.copy()
    room = n_nb.copy()
    used = ix.shape[0]
    # The heap: change, pair lo * m + hi, and the two stamps (lo << 32 | hi) when pushed.
    key = np.empty(max(ix.shape[0], 16))
    pair = np.empty(key.shape[0], dtype=np.int64)
    stamps = np.zeros(key.shape[0], dtype=np.int64)
    count = 0
    for a in range(m):
        for p in range(ip[a], ip[a + 1]):
            b = ix[p]
            if a < b:
                d = _merge_change(binary, scale, vol, cut, s, cost, a, b, wx[p])
                if d < tol:
                    key[count] = d
                    pair[count] = a * m + b
                    count += 1
    for i in range(count // 2 - 1, -1, -1):
        _heap_fix(key, pair, stamps, i, count)
    k = max(m - 1, 0)
    pairs = np.empty((k, 2), dtype=np.int64)
    pair_w = np.empty(k)
    pair_d = np.empty(k)
    n_merges = 0
    acc_a = np.zeros(m)
    acc_b = np.zeros(m)
    side = np.zeros(m, dtype=np.int8)
    touched = np.empty(m, dtype=np.int64)
    while count:
        delta, a, b, st = key[0], pair[0] // m, pair[0] % m, stamps[0]
        count -= 1
        if count:
            key[0], pair[0], stamps[0] = key[count], pair[count], stamps[count]
            _heap_fix(key, pair, stamps, 0, count)
        if parent[a] != a or parent[b] != b or stamp[a] != st >> 32 or stamp[b] != st & 0xFFFFFFFF:
            continue
        if n_nb[a] < n_nb[b]:
            a, b = b, a  # keep a, absorb b
        # The merged module's neighbours and weights; w(a, b) from a's list.
        w_ab = 0.0
        nt = 0
        for p in range(begin[a], begin[a] + length[a]):
            x = _find(parent, pool_id[p])
            if x == b:
                w_ab += pool_w[p]
            elif x != a:
                if side[x] == 0:
                    touched[nt] = x
                    nt += 1
                side[x] = 1
                acc_a[x] += pool_w[p]
        for p in range(begin[b], begin[b] + length[b]):
            x = _find(parent, pool_id[p])
            if x != a and x != b:
                if side[x] == 0:
                    touched[nt] = x
                    nt += 1
                side[x] |= 2
                acc_b[x] += pool_w[p]
        parent[b] = a
        vol[a] += vol[b]
        cut[a] = max(cut[a] + cut[b] - 2.0 * w_ab, 0.0)
        s[a] += s[b]
        if not binary:
            cost[a] = _phi(vol[a], cut[a], s[a], scale)
        stamp[a] += 1
        pairs[n_merges, 0] = a
        pairs[n_merges, 1] = b
        pair_w[n_merges] = w_ab
        pair_d[n_merges] = delta
        n_merges += 1
        if nt > room[a]:
            if used + 2 * nt > pool_id.shape[0]:
                grown = max(2 * pool_id.shape[0], used + 2 * nt)
                new_id = np.empty(grown, dtype=np.int64)
                new_w = np.empty(grown)
                new_id[:used] = pool_id[:used]
                new_w[:used] = pool_w[:used]
                pool_id, pool_w = new_id, new_w
            begin[a] = used
            room[a] = 2 * nt
            used += 2 * nt
        length[a] = nt
        length[b] = 0
        n_nb[a] = nt
        n_nb[b] = 0
        if count + nt > key.shape[0]:
            grown = max(2 * key.shape[0], count + nt)
            new_key = np.empty(grown)
            new_pair = np.empty(grown, dtype=np.int64)
            new_stamps = np.empty(grown, dtype=np.int64)
            new_key[:count] = key[:count]
            new_pair[:count] = pair[:count]
            new_stamps[:count] = stamps[:count]
            key, pair, stamps = new_key, new_pair, new_stamps
        for t in range(nt):
            x = touched[t]
            if side[x] == 3:
                n_nb[x] -= 1  # x saw a and b, now one module
            w = acc_a[x] + acc_b[x]
            pool_id[begin[a] + t] = x
            pool_w[begin[a] + t] = w
            acc_a[x] = 0.0
            acc_b[x] = 0.0
            side[x] = 0
            d = _merge_change(binary, scale, vol, cut, s, cost, a, x, w)
            if d < tol:
                lo, hi = (a, x) if a < x else (x, a)
                _heap_push(key, pair, stamps, count, d, lo * m + hi, stamp[lo] << 32 | stamp[hi])
                count += 1
    label = np.empty(m, dtype=np.int64)
    for u in range(m):
        label[u] = _find(parent, u)
    return label, pairs[:n_merges], pair_w[:n_merges], pair_d[:n_merges]


@njit(cache=True)
def connected_parts(graph: Graph, label: np.ndarray) -> np.ndarray:  # pragma: no cover
    """Each module of ``label`` split into its connected parts (edges inside the module), and
    units of volume 0 on their own; parts numbered 0, 1, ... by their first unit. Merging
    parts with no edge between them never lowers the cost (``docs/paper-notes.md`` §6), so
    the split never raises it."""
    ip, ix, uvol = graph[0], graph[1], graph[3]
    m = label.shape[0]
    out = np.full(m, -1, dtype=np.int64)
    stack = np.empty(m, dtype=np.int64)
    k = 0
    for u in range(m):
        if out[u] >= 0:
            continue
        out[u] = k
        if uvol[u] > 0.0:
            stack[0] = u
            top = 1
            while top:
                top -= 1
                v = stack[top]
                for p in range(ip[v], ip[v + 1]):
                    x = ix[p]
                    if out[x] < 0 and label[x] == label[u] and uvol[x] > 0.0:
                        out[x] = k
                        stack[top] = x
                        top += 1
        k += 1
    return out


@njit(cache=True)
def _induced(graph: Graph, index: np.ndarray, pos: np.ndarray) -> Graph:  # pragma: no cover
    """:func:`restrict` in O(size + edges) with a scratch ``pos`` [m] of -1 (left as found)."""
    ip, ix, wx, uvol, ucut, us = graph
    size = index.shape[0]
    for q in range(size):
        pos[index[q]] = q
    sip = np.zeros(size + 1, dtype=np.int64)
    for q in range(size):
        v = index[q]
        sip[q + 1] = sip[q]
        for p in range(ip[v], ip[v + 1]):
            if pos[ix[p]] >= 0:
                sip[q + 1] += 1
    six = np.empty(sip[size], dtype=np.int64)
    swx = np.empty(sip[size])
    for q in range(size):
        v = index[q]
        t = sip[q]
        for p in range(ip[v], ip[v + 1]):
            if pos[ix[p]] >= 0:
                six[t] = pos[ix[p]]
                swx[t] = wx[p]
                t += 1
    for q in range(size):
        pos[index[q]] = -1
    return sip, six, swx, uvol[index], ucut[index], us[index]


@njit(cache=True)
def split_modules(graph: Graph, label: np.ndarray, scale: Scale,
                  active: np.ndarray) -> int:  # fmt: skip  # pragma: no cover
    """Search each module with an ``active`` unit again from its single units (:func:`improve`
    without dissolving, inside the module only; its edges to other modules stay in the cut),
    and split the module into the result where that lowers the cost: the move that undoes a
    merge, which unit moves cannot. Changes ``label`` in place (new modules take unused ids);
    returns how many modules split."""
    m = label.shape[0]
    order, first = group_order(label, m)
    size = np.diff(first)
    hot = np.zeros(m, dtype=np.bool_)
    for u in range(m):
        if active[u]:
            hot[label[u]] = True
    free, n_free = _empty_modules(size)
    pos = np.full(m, -1, dtype=np.int64)
    split = 0
    q = 0
    while q < m:
        a = label[order[q]]
        index = order[q : q + size[a]]
        q += size[a]
        if index.shape[0] < 2 or not hot[a]:
            continue
        sub = _induced(graph, index, pos)
        parts = np.arange(index.shape[0])
        improve(sub, parts, scale, False)
        parts = renumber(parts)
        whole = np.zeros(index.shape[0], dtype=np.int64)
        if partition_cost(sub, parts, scale) < partition_cost(sub, whole, scale) - scale[2]:
            split += 1
            ids = np.empty(parts.max() + 1, dtype=np.int64)
            ids[0] = a  # the part of the module's first unit keeps its id
            for j in range(1, ids.shape[0]):
                n_free -= 1
                ids[j] = free[n_free]
            for t in range(index.shape[0]):
                label[index[t]] = ids[parts[t]]
    return split


@njit(cache=True)
def binarize(graph: Graph, label: np.ndarray, scale: Scale) -> tuple[
    np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray
]:  # fmt: skip  # pragma: no cover
    """Binary merges (``merges(..., binary=True)``) inside each module of ``label``, its units
    as children of the module, and then of the modules, as children of the node the units
    hang under (``scale``). Merges inside different modules are independent, so their changes
    add up.

    Returns, inside the modules: the merges as unit ids [k1, 2] (keeper first), their changes
    [k1] and the unit each unit ends under [m]; over the modules: the merges as module ids
    [k2, 2] (modules numbered as :func:`aggregate` numbers them), their changes [k2] and the
    module of each unit [m]."""
    ip, ix, wx, uvol, ucut, us = graph
    m = uvol.shape[0]
    coarse, module = aggregate(graph, label)
    k = coarse[3].shape[0]
    order, start = group_order(module, k)
    pos = np.full(m, -1, dtype=np.int64)
    inner = np.empty((max(m - 1, 0), 2), dtype=np.int64)
    inner_d = np.empty(max(m - 1, 0))
    top = np.arange(m)
    n_inner = 0
    for j in range(k):
        index = order[start[j] : start[j + 1]]
        size = index.shape[0]
        if size < 3:
            continue  # one or two children: no merge lowers H
        sub = _induced(graph, index, pos)
        log_p = np.log2(coarse[3][j])
        lab, pairs, _, deltas = merges(sub, (log_p, scale[1], STOP * (1.0 + abs(log_p))), True)
        for t in range(pairs.shape[0]):
            inner[n_inner, 0] = index[pairs[t, 0]]
            inner[n_inner, 1] = index[pairs[t, 1]]
            inner_d[n_inner] = deltas[t]
            n_inner += 1
        for q in range(size):
            top[index[q]] = index[lab[q]]
    _, outer, _, outer_d = merges(coarse, scale, True)
    return inner[:n_inner], inner_d[:n_inner], top, outer, outer_d, module


@njit(cache=True)
def binarize_warm(graph: Graph, label: np.ndarray, scale: Scale, prev_module: np.ndarray,
                  prev_start: np.ndarray, prev_pairs: np.ndarray) -> tuple[
    np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, float
]:  # fmt: skip  # pragma: no cover
    """:func:`binarize`'s changes, reusing a previous hierarchy where a module is unchanged.

    ``prev_module`` [m] is each unit's module in the previous hierarchy (-1: none), and
    ``prev_pairs[prev_start[p]:prev_start[p + 1]]`` the merges inside its module p, in order,
    as unit ids. A module of ``label`` with exactly the units of one previous module keeps that
    module's merges, with their changes recomputed on this graph (w between the two merged
    sets, by union-find, the smaller set's edges scanned: O(edges log size)); the others are
    merged afresh as in :func:`binarize`. The modules are then merged under the root afresh.
    Any sequence of binary merges inside a module is a valid tree, so the sum of the changes
    is the exact entropy change of that tree (each change <= 0), only not the greedy's own
    choice on this graph.

    Returns the merges inside the modules as unit ids [K, 2], grouped by module (module j's
    are rows start[j]:start[j + 1]), their changes [K], the changes of the merges over the
    modules, the module of each unit [m] (numbered as :func:`aggregate` numbers them), how
    many modules (of 3 or more units) kept their merges, and the cost of the partition
    ``label``, sum_X phi(X) from the modules' vol, g and s (:func:`partition_cost`
    up to rounding, without another pass over the edges)."""
    ip, ix, wx, uvol = graph[0], graph[1], graph[2], graph[3]
    m = uvol.shape[0]
    coarse, module = aggregate(graph, label)
    k = coarse[3].shape[0]
    order, first = group_order(module, k)
    n_prev = prev_start.shape[0] - 1
    prev_size = np.zeros(max(n_prev, 0), dtype=np.int64)
    for u in range(m):
        if prev_module[u] >= 0:
            prev_size[prev_module[u]] += 1
    pos = np.full(m, -1, dtype=np.int64)
    parent = np.arange(m)
    nxt = np.full(m, -1, dtype=np.int64)
    tail = np.arange(m)
    set_size = np.ones(m, dtype=np.int64)
    set_vol = uvol.copy()
    inner = np.empty((max(m - 1, 0), 2), dtype=np.int64)
    inner_d = np.empty(max(m - 1, 0))
    start = np.zeros(k + 1, dtype=np.int64)
    n_inner = 0
    kept = 0
    for j in range(k):
        index = order[first[j] : first[j + 1]]
        size = index.shape[0]
        start[j] = n_inner
        if size < 3:
            continue  # one or two children: no merge lowers H
        log_p = np.log2(coarse[3][j])
        p = prev_module[index[0]]
        same = p >= 0 and prev_size[p] == size
        if same:
            for q in range(size):
                if prev_module[index[q]] != p:
                    same = False
                    break
        if same:
            kept += 1
            for t in range(prev_start[p], prev_start[p + 1]):
                a = _find(parent, prev_pairs[t, 0])
                b = _find(parent, prev_pairs[t, 1])
                small, big = (a, b) if set_size[a] < set_size[b] else (b, a)
                w = 0.0
                x = small
                while x >= 0:
                    for e in range(ip[x], ip[x + 1]):
                        if _find(parent, ix[e]) == big:
                            w += wx[e]
                    x = nxt[x]
                nxt[tail[big]] = small
                tail[big] = tail[small]
                parent[small] = big
                set_size[big] += set_size[small]
                set_vol[big] += set_vol[small]
                inner[n_inner, 0] = prev_pairs[t, 0]
                inner[n_inner, 1] = prev_pairs[t, 1]
                inner_d[n_inner] = 2.0 * scale[1] * w * (np.log2(set_vol[big]) - log_p)
                n_inner += 1
            continue
        sub = _induced(graph, index, pos)
        _, pairs, _, deltas = merges(sub, (log_p, scale[1], STOP * (1.0 + abs(log_p))), True)
        for t in range(pairs.shape[0]):
            inner[n_inner, 0] = index[pairs[t, 0]]
            inner[n_inner, 1] = index[pairs[t, 1]]
            inner_d[n_inner] = deltas[t]
            n_inner += 1
    start[k] = n_inner
    _, _, _, outer_d = merges(coarse, scale, True)
    cost = 0.0
    for j in range(k):
        cost += _phi(coarse[3][j], coarse[4][j], coarse[5][j], scale)
    return inner[:n_inner], start, inner_d[:n_inner], outer_d, module, kept, cost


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
    order = group_order(unit, k)[0]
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
def _coarsen(coarse: Graph, clabel: np.ndarray,
             unit: np.ndarray) -> tuple[Graph, np.ndarray]:  # fmt: skip  # pragma: no cover
    """The level above ``coarse`` after its units moved to the modules ``clabel``, and each
    agent's unit there (``unit`` its unit in ``coarse``): :func:`aggregate` of the coarse graph,
    which is :func:`aggregate` of the agents under the new labels (modules numbered by first
    agent the same way; sums up to rounding) from far fewer edges."""
    upper, up = aggregate(coarse, clabel)
    return upper, up[unit]


@njit(cache=True)
def improve(graph: Graph, label: np.ndarray, scale: Scale,
            dissolve: bool = True) -> None:  # fmt: skip  # pragma: no cover
    """Unit moves and (with ``dissolve``) dissolves, then moves at coarser levels, until no
    level changes. Once the coarse levels moved nothing, unit moves that move nothing either
    end the search: the coarse levels of that same partition were just searched."""
    searched = False
    while True:
        stats = _module_stats(graph, label, scale)
        moved = _unit_moves(graph, label, stats, scale)
        while dissolve and _dissolve(graph, label, stats, scale):
            moved += 1 + _unit_moves(graph, label, stats, scale)
        if searched and moved == 0:
            return
        changed = False
        coarse, unit = aggregate(graph, label)
        while True:
            clabel = np.arange(coarse[3].shape[0])
            if _unit_moves(coarse, clabel, _module_stats(coarse, clabel, scale), scale) == 0:
                break
            for u in range(label.shape[0]):
                label[u] = clabel[unit[u]]
            changed = True
            coarse, unit = _coarsen(coarse, clabel, unit)
        if not changed:
            return
        searched = True


@njit(cache=True)
def _region(graph: Graph, label: np.ndarray, u: int, order: np.ndarray, first: np.ndarray,
            mark: np.ndarray) -> np.ndarray:  # fmt: skip  # pragma: no cover
    """The units of u's module and of the modules adjacent to it, in increasing order, found
    from the modules' units (``order``, ``first`` from :func:`group_order` of ``label``) in
    O(region); ``mark`` is a scratch [m] of False, left as found."""
    ip, ix = graph[0], graph[1]
    a = label[u]
    n_edges = 0
    for q in range(first[a], first[a + 1]):
        n_edges += ip[order[q] + 1] - ip[order[q]]
    mods = np.empty(n_edges + 1, dtype=np.int64)
    mods[0] = a
    mark[a] = True
    n_mods = 1
    for q in range(first[a], first[a + 1]):
        v = order[q]
        for p in range(ip[v], ip[v + 1]):
            b = label[ix[p]]
            if not mark[b]:
                mark[b] = True
                mods[n_mods] = b
                n_mods += 1
    size = 0
    for t in range(n_mods):
        size += first[mods[t] + 1] - first[mods[t]]
        mark[mods[t]] = False
    index = np.empty(size, dtype=np.int64)
    size = 0
    for t in range(n_mods):
        for q in range(first[mods[t]], first[mods[t] + 1]):
            index[size] = order[q]
            size += 1
    index.sort()
    return index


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
def perturb_and_search(graph: Graph, best: np.ndarray, scale: Scale, draws: np.ndarray,
                       active: np.ndarray) -> None:  # fmt: skip  # pragma: no cover
    """Iterated local search, one row of ``draws`` (uniforms in [0, 1)) per perturbation: pick a
    unit of ``active`` (units of volume > 0), take its module and the adjacent ones, move a few
    of their units, search that region again and keep the result where its cost is lower. Only
    the region's modules change, so the region's cost decides."""
    if active.shape[0] < 2:
        return
    m = best.shape[0]
    order, first = group_order(best, m)
    pos = np.full(m, -1, dtype=np.int64)
    mark = np.zeros(m, dtype=np.bool_)
    for r in range(draws.shape[0]):
        row = draws[r]
        index = _region(graph, best, active[int(row[0] * active.shape[0])], order, first, mark)
        sub = _induced(graph, index, pos)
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
            order, first = group_order(best, m)
