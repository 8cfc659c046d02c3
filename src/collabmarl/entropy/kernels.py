"""Numba kernels of the exact solvers: per-subset statistics and the subset DPs.

Subsets of the agents are bitmasks. For a subset S, ``G[S] = g_S / vol(G)``,
``L[S] = log2 vol(S)`` (0 when vol(S) = 0) and ``c[S] = -G[S] L[S]``, so that the term of a node A
under parent S is ``G[A] L[S] + c[A]``. Candidates are scanned in a fixed order and a later one
replaces the best only if it is lower by more than a relative 1e-12: ties go to the first.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_TIE = 1e-12


@njit(cache=True)
def subset_stats(w: np.ndarray, vol_total: float) -> tuple[np.ndarray, ...]:  # pragma: no cover
    """G, L, c, sum_i G[{i}] and sum_i c[{i}] over i in S, for every subset S of the rows of w."""
    n = w.shape[0]
    size = 1 << n
    deg = np.zeros(n)
    for i in range(n):
        for j in range(n):
            deg[i] += w[i, j]
    low = np.zeros(size, dtype=np.int64)
    vol = np.zeros(size)
    inner = np.zeros(size)
    for s in range(1, size):
        low[s] = 0 if s & 1 else low[s >> 1] + 1
        i = low[s]
        r = s ^ (1 << i)
        acc = 0.0
        for j in range(n):
            if (r >> j) & 1:
                acc += w[i, j]
        vol[s] = vol[r] + deg[i]
        inner[s] = inner[r] + 2.0 * acc
    big_g = np.zeros(size)
    big_l = np.zeros(size)
    c = np.zeros(size)
    sum_g = np.zeros(size)
    sum_c = np.zeros(size)
    for s in range(1, size):
        g = vol[s] - inner[s]
        if g <= 1e-12 * vol_total:
            g = 0.0  # rounding of vol - inner on a set with no outgoing edge
        if vol[s] > 0.0:
            big_l[s] = np.log2(vol[s])
        big_g[s] = g / vol_total
        c[s] = -(big_g[s] * big_l[s])
        i = low[s]
        r = s ^ (1 << i)
        single = 1 << i
        sum_g[s] = sum_g[r] + big_g[single]
        sum_c[s] = sum_c[r] + c[single]
    return big_g, big_l, c, sum_g, sum_c


@njit(cache=True)
def binary_dp(
    big_g: np.ndarray, big_l: np.ndarray, c: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
    """H^inf DP: f[S] = min over splits S = A | B (A holds the lowest agent) of the two terms
    and f[A] + f[B]. Returns f and the chosen A per S.

    G and h = c + f of a subset sit side by side in one [2^n, 2] array, so that a candidate
    reads two cache lines, not four (the DP is bound by memory at n = 20); only a candidate
    below the best is tested against the tie rule."""
    size = big_g.shape[0]
    f = np.zeros(size)
    gh = np.empty((size, 2))
    gh[:, 0] = big_g
    gh[:, 1] = c
    split = np.zeros(size, dtype=np.int64)
    for s in range(1, size):
        lowbit = s & -s
        r = s ^ lowbit
        if r == 0:
            continue
        ls = big_l[s]
        best = np.inf
        arg = 0
        sub = 0
        while sub != r:
            a = lowbit | sub
            b = s ^ a
            cand = (gh[a, 0] + gh[b, 0]) * ls + gh[a, 1] + gh[b, 1]
            if cand < best and cand < best - _TIE * (1.0 + abs(cand)):
                best = cand
                arg = a
            sub = (sub - r) & r
        f[s] = best
        gh[s, 1] = c[s] + best
        split[s] = arg
    return f, split


@njit(cache=True)
def flat_cost(
    big_l: np.ndarray, sum_g: np.ndarray, sum_c: np.ndarray
) -> np.ndarray:  # pragma: no cover
    """F_1[S]: cost below S when every agent of S is a direct child of S."""
    return sum_g * big_l + sum_c


@njit(cache=True)
def partition_dp(universe: int, lam: float, big_g: np.ndarray, h: np.ndarray, p: np.ndarray,
                 choice: np.ndarray, q: np.ndarray) -> float:  # fmt: skip  # pragma: no cover
    """min over partitions {X_j} of ``universe`` of sum_j (lam G[X_j] + h[X_j]).

    Fills p[R] and choice[R] (the part holding R's lowest agent) for every submask R of universe.
    The part costs q[X] = lam G[X] + h[X] go into the scratch ``q`` first, once per submask, so
    that a candidate reads two arrays, not three (the DP is bound by memory at n = 20).
    """
    x = 0
    while True:
        q[x] = lam * big_g[x] + h[x]
        if x == universe:
            break
        x = (x - universe) & universe
    p[0] = 0.0
    r = 0
    while True:
        r = (r - universe) & universe
        if r == 0:
            break
        lowbit = r & -r
        rest = r ^ lowbit
        best = np.inf
        arg = 0
        sub = 0
        while True:
            x = lowbit | sub
            cand = q[x] + p[r ^ x]
            if cand < best and cand < best - _TIE * (1.0 + abs(cand)):
                best = cand
                arg = x
            if sub == rest:
                break
            sub = (sub - rest) & rest
        p[r] = best
        choice[r] = arg
    return p[universe]


@njit(cache=True)
def height_level(
    lam_all: np.ndarray,
    big_g: np.ndarray,
    c: np.ndarray,
    h_prev: np.ndarray,
    f_inf: np.ndarray,
    level: int,
) -> np.ndarray:  # pragma: no cover
    """F_level[S] for every S from h_prev = c + F_(level-1). Sets small enough that any tree on
    them has height <= level take the unrestricted optimum f_inf."""
    size = big_g.shape[0]
    f = np.zeros(size)
    p = np.zeros(size)
    q = np.zeros(size)
    choice = np.zeros(size, dtype=np.int64)
    for s in range(1, size):
        k = 0
        t = s
        while t:
            t &= t - 1
            k += 1
        if k == 1:
            continue
        if k - 1 <= level:
            f[s] = f_inf[s]
        else:
            f[s] = partition_dp(s, lam_all[s], big_g, h_prev, p, choice, q)
    return f
