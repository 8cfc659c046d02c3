"""Interaction graphs between agents from their dynamics (paper eq. 3.5 and 3.6).

``gaussian`` (3.5) uses squared norms and ``inverse`` (3.6) plain norms, as printed; edges are
kept where W > tau, strictly; the diagonal is zero (``docs/paper-notes.md`` §2). Missing
velocities and accelerations are central finite differences with the given ``dt``.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from typing import Any

import numpy as np
import scipy.sparse as sp
from numba import njit
from scipy.spatial import cKDTree

from collabmarl.entropy.graph_config import GraphConfig
from collabmarl.entropy.partition_kernels import group_order
from collabmarl.errors import CollabError

__all__ = ["GraphConfig", "interaction_graph", "proximity_graph", "proximity_graphs"]


def interaction_graph(
    positions: Any,
    velocities: Any = None,
    accelerations: Any = None,
    *,
    dt: float | None = None,
    **config: Any,
) -> np.ndarray:
    r"""Per-frame weight matrices between agents, shape [T, n, n], zero diagonal, W > tau kept.

    .. math::

        W_{ij} = e^{-\alpha (\|x_i - x_j\|^2 + \beta \|\dot x_i - \dot x_j\|^2
                 + \gamma \|\ddot x_i - \ddot x_j\|^2)} \quad \text{(3.5, gaussian)}

        W_{ij} = \frac{1}{\|x_i - x_j\| + \beta \|\dot x_i - \dot x_j\|
                 + \gamma \|\ddot x_i - \ddot x_j\| + \epsilon} \quad \text{(3.6, inverse)}

    Parameters
    ----------
    positions : array_like, shape [T, n, d], d in {2, 3}
    velocities, accelerations : array_like [T, n, d], optional
        When missing (and their weight beta/gamma > 0) they are central finite differences of
        positions/velocities with ``dt``; VMAS stores no accelerations
        (``docs/paper-notes.md`` §2).
    dt : float, optional
        Time between frames, needed only for finite differences.
    **config
        Fields of :class:`GraphConfig`: kernel, alpha, beta, gamma, eps, tau, window, reduce.
        With ``window > 1`` frame t aggregates the thresholded graphs of frames t-window+1..t.

    Returns
    -------
    numpy.ndarray, shape [T, n, n]

    Examples
    --------
    >>> x = np.array([[[0.0, 0.0], [1.0, 0.0], [5.0, 0.0]]])
    >>> W = interaction_graph(x, beta=0, gamma=0, tau=1e-3)
    >>> W.shape, round(float(W[0, 0, 1]), 4), float(W[0, 0, 2])
    ((1, 3, 3), 0.3679, 0.0)
    """
    cfg = GraphConfig(**config)
    pos, vel, acc = _dynamics(cfg, positions, velocities, accelerations, dt)
    dv2 = _sq_dist(vel) if cfg.needs_velocity else None
    w = _kernel(cfg, _pair_sq(pos), dv2, _sq_dist(acc))
    n = pos.shape[1]
    w[:, np.arange(n), np.arange(n)] = 0.0
    w[~(w > cfg.tau)] = 0.0
    if cfg.window > 1:
        w = _windowed(w, cfg.window, cfg.reduce)
    return w


def proximity_graph(
    positions: Any,
    velocities: Any = None,
    accelerations: Any = None,
    *,
    radius: float | None = None,
    k: int | None = None,
    **config: Any,
) -> sp.csr_array:
    """One frame's interaction graph as a sparse matrix, never building a dense n x n array.

    Candidate pairs are agents within ``radius`` of each other and/or each agent's ``k`` nearest
    neighbours (scipy.spatial.cKDTree); they are weighted by the kernel of
    :func:`interaction_graph` and kept where W > tau.

    Parameters
    ----------
    positions : array_like [n, d]
    velocities, accelerations : array_like [n, d], optional
        Required when beta (gamma) > 0: one frame has no finite differences.
    radius : float, optional
    k : int, optional
    **config
        Kernel fields of :class:`GraphConfig` (window is not used).

    Examples
    --------
    >>> x = np.array([[0.0, 0.0], [0.5, 0.0], [3.0, 0.0]])
    >>> proximity_graph(x, radius=1.0, beta=0, gamma=0).nnz
    2
    """
    cfg = GraphConfig(**config)
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] not in (2, 3):
        raise CollabError(f"positions must be [n, d] with d = 2 or 3, got shape {pos.shape}")
    _finite(pos, "positions")
    if radius is None and k is None:
        raise CollabError("proximity_graph needs radius=... or k=... to choose candidate pairs")
    n = pos.shape[0]
    pairs = [np.empty((0, 2), dtype=np.int64)]
    if radius is not None:
        if not np.isfinite(radius) or radius <= 0:
            raise CollabError(f"radius={radius} must be finite and > 0")
        pairs.append(_radius_pairs(pos, float(radius)))
    if k is not None:
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise CollabError(f"k={k!r} must be an int >= 1")
        tree = cKDTree(pos)
        kk = min(k + 1, n)
        _, idx = tree.query(pos, k=kk)
        idx = np.asarray(idx).reshape(n, kk)
        src = np.repeat(np.arange(n), kk)
        dst = idx.ravel()
        keep = src != dst
        pairs.append(np.sort(np.stack([src[keep], dst[keep]], axis=1), axis=1))
    if k is None:
        i, j = pairs[1][:, 0], pairs[1][:, 1]  # each pair once, i < j
    else:
        key = np.unique(np.concatenate(pairs) @ np.array([n, 1], dtype=np.int64))
        i, j = key // n, key % n
    parts: list[np.ndarray | None] = []
    for name, arr, needed in (
        ("velocities", velocities, cfg.needs_velocity),
        ("accelerations", accelerations, cfg.needs_acceleration),
    ):
        if not needed:
            parts.append(None)
            continue
        if arr is None:
            weight = "beta" if name == "velocities" else "gamma"
            raise CollabError(
                f"{name} are needed for {weight}={getattr(cfg, weight)} > 0 on a single frame; "
                f"pass them or set {weight}=0"
            )
        a = np.asarray(arr, dtype=np.float64)
        if a.shape != pos.shape:
            raise CollabError(f"{name} has shape {a.shape} but positions has {pos.shape}")
        _finite(a, name)
        parts.append(_pair_sq_kernel(a, i, j))
    weights = _kernel(cfg, _pair_sq_kernel(pos, i, j), parts[0], parts[1])
    keep = weights > cfg.tau
    i, j, weights = i[keep], j[keep], weights[keep]
    return _symmetric_csr(i, j, weights, n)


def proximity_graphs(
    positions: Any,
    velocities: Any = None,
    accelerations: Any = None,
    *,
    dt: float | None = None,
    radius: float | None = None,
    k: int | None = None,
    **config: Any,
) -> Iterator[sp.csr_array]:
    r"""The sparse twin of :func:`interaction_graph`: one sparse matrix per frame, lazily.

    Frame t holds the kernel weights (eq. 3.5/3.6) of the pairs :func:`proximity_graph` finds
    (within ``radius`` and/or among each agent's ``k`` nearest), kept where W > tau; with
    ``window > 1`` it aggregates frames t-window+1..t as :func:`interaction_graph` does
    (``mean`` over the frames available, or ``sum``). Missing velocities and accelerations are
    the same central finite differences with ``dt``. Where every pair of agents is a candidate
    (a radius beyond the swarm's diameter) the weights equal :func:`interaction_graph`'s.

    .. math:: W^{(t)}_{ij} = \frac{1}{|F_t|} \sum_{s \in F_t} W_{ij}(s)\,
              [\, \|x_i(s) - x_j(s)\| \le r \,], \qquad F_t = \{t - \mathrm{window} + 1,
              \dots, t\} \cap \{0, \dots\}

    Parameters
    ----------
    positions, velocities, accelerations, dt
        As :func:`interaction_graph` takes them ([T, n, d]).
    radius, k
        As :func:`proximity_graph` takes them.
    **config
        Fields of :class:`GraphConfig`.

    Yields
    ------
    scipy.sparse.csr_array [n, n]
        Symmetric, zero diagonal, no stored zeros.

    Examples
    --------
    >>> x = np.array([[[0.0, 0.0], [0.5, 0.0], [3.0, 0.0]]] * 2)
    >>> [g.nnz for g in proximity_graphs(x, radius=1.0, beta=0, gamma=0)]
    [2, 2]
    """
    cfg = GraphConfig(**config)
    pos, vel, acc = _dynamics(cfg, positions, velocities, accelerations, dt)
    kernel = {f: getattr(cfg, f) for f in ("kernel", "alpha", "beta", "gamma", "eps", "tau")}
    recent: deque[sp.csr_array] = deque(maxlen=cfg.window)
    for t in range(pos.shape[0]):
        recent.append(
            proximity_graph(
                pos[t],
                None if vel is None else vel[t],
                None if acc is None else acc[t],
                radius=radius,
                k=k,
                **kernel,
            )
        )
        if cfg.window == 1:
            yield recent[0]
            continue
        total = recent[0]
        for g in list(recent)[1:]:
            total = total + g
        if cfg.reduce == "mean":
            total = total / len(recent)
        yield sp.csr_array(total)


def _kernel(
    cfg: GraphConfig, dx2: np.ndarray, dv2: np.ndarray | None, da2: np.ndarray | None
) -> np.ndarray:
    if cfg.kernel == "gaussian":
        expo = dx2.copy() if dv2 is not None or da2 is not None else dx2
        if dv2 is not None:
            expo += cfg.beta * dv2
        if da2 is not None:
            expo += cfg.gamma * da2
        return np.exp(-cfg.alpha * expo)
    denom = np.sqrt(dx2) + cfg.eps
    if dv2 is not None:
        denom += cfg.beta * np.sqrt(dv2)
    if da2 is not None:
        denom += cfg.gamma * np.sqrt(da2)
    return 1.0 / denom


def _radius_pairs(pos: np.ndarray, radius: float) -> np.ndarray:
    """The pairs (i, j), i < j, at distance <= radius, as [pairs, 2] int64 (those of
    ``cKDTree.query_pairs``, in another order): a uniform grid of cells a little wider than the
    radius, each agent checked against the agents of its 3^d neighbouring cells, the squared
    distance summed over the axes in order as :func:`_pair_sq_kernel` does. Where the grid would
    have many more cells than agents (a few far outliers) the unbalanced KD-tree finds them."""
    n = pos.shape[0]
    if n < 2:
        return np.empty((0, 2), dtype=np.int64)
    side = radius * (1.0 + 1e-6)  # wider than radius: a pair within it spans at most one cell
    lo = pos.min(axis=0)
    span = np.floor((pos.max(axis=0) - lo) / side) + 1.0
    if float(np.prod(span)) > 4.0 * n + 64:
        tree = cKDTree(pos, balanced_tree=False, compact_nodes=False)
        return tree.query_pairs(radius, output_type="ndarray").astype(np.int64, copy=False)
    return _grid_pairs(pos, lo, side, span.astype(np.int64), radius * radius)


@njit(cache=True)
def _grid_pairs(
    pos: np.ndarray, lo: np.ndarray, side: float, dims: np.ndarray, r2: float
) -> np.ndarray:  # pragma: no cover
    """Cell list: agents counting-sorted by cell (positions copied in that order), then each
    cell against itself and the neighbouring cells with a larger linear index (half of the
    3^d - 1 around it, so each pair is checked once)."""
    n, d = pos.shape
    ncell = 1
    for k in range(d):
        ncell *= dims[k]
    cell = np.empty(n, dtype=np.int64)
    for a in range(n):
        c = 0
        for k in range(d):
            q = int((pos[a, k] - lo[k]) / side)
            q = min(max(q, 0), dims[k] - 1)
            c = c * dims[k] + q
        cell[a] = c
    order, start = group_order(cell, ncell)
    sp3 = np.zeros((n, 3))
    for p in range(n):
        for k in range(d):
            sp3[p, k] = pos[order[p], k]
    # the half neighbourhood: offsets whose first nonzero axis step is +1
    m = 3**d
    offs = np.zeros((m, 3), dtype=np.int64)
    nh = 0
    for t in range(m):
        u = t
        o = np.zeros(3, dtype=np.int64)
        for k in range(d - 1, -1, -1):
            o[k] = u % 3 - 1
            u //= 3
        first = 0
        for k in range(d):
            if o[k] != 0:
                first = o[k]
                break
        if first > 0:
            offs[nh] = o
            nh += 1
    d3 = np.ones(3, dtype=np.int64)
    for k in range(d):
        d3[k] = dims[k]
    cap = max(16, 8 * n)
    out = np.empty((cap, 2), dtype=np.int64)
    count = 0
    for c in range(ncell):
        s0, s1 = start[c], start[c + 1]
        if s0 == s1:
            continue
        rest = c
        cz = rest % d3[2]
        rest //= d3[2]
        cy = rest % d3[1]
        cx = rest // d3[1]
        if d == 2:  # the linear index is cx * dims[1] + cy: shift the axes
            cz, cy, cx = cy, cx, 0
        for t in range(-1, nh):
            if t < 0:
                nb = c
            else:
                if d == 2:
                    qx, qy, qz = 0, cy + offs[t, 0], cz + offs[t, 1]
                else:
                    qx, qy, qz = cx + offs[t, 0], cy + offs[t, 1], cz + offs[t, 2]
                if qx < 0 or qy < 0 or qz < 0 or qy >= d3[0 if d == 2 else 1]:
                    continue
                if qz >= (d3[1] if d == 2 else d3[2]) or (d == 3 and qx >= d3[0]):
                    continue
                nb = (qy * d3[1] + qz) if d == 2 else ((qx * d3[1] + qy) * d3[2] + qz)
            t0, t1 = start[nb], start[nb + 1]
            for p in range(s0, s1):
                x0, x1, x2 = sp3[p, 0], sp3[p, 1], sp3[p, 2]
                for q in range(p + 1 if t < 0 else t0, t1):
                    e0 = x0 - sp3[q, 0]
                    total = e0 * e0
                    e1 = x1 - sp3[q, 1]
                    total += e1 * e1
                    if d == 3:
                        e2 = x2 - sp3[q, 2]
                        total += e2 * e2
                    if total <= r2:
                        if count == cap:
                            cap *= 2
                            bigger = np.empty((cap, 2), dtype=np.int64)
                            bigger[:count] = out[:count]
                            out = bigger
                        i, j = order[p], order[q]
                        if i > j:
                            i, j = j, i
                        out[count, 0] = i
                        out[count, 1] = j
                        count += 1
    return out[:count]


def _symmetric_csr(i: np.ndarray, j: np.ndarray, w: np.ndarray, n: int) -> sp.csr_array:
    """The symmetric CSR matrix with w at (i, j) and (j, i), each pair given once, i != j, in
    canonical form (sorted columns, no duplicates)."""
    indptr, indices, data = _csr_kernel(
        np.ascontiguousarray(i, dtype=np.int64), np.ascontiguousarray(j, dtype=np.int64),
        np.ascontiguousarray(w, dtype=np.float64), n,
    )  # fmt: skip
    out = sp.csr_array((data, indices, indptr), shape=(n, n))
    out.has_canonical_format = True
    return out


@njit(cache=True)
def _pair_sq_kernel(x: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:  # pragma: no cover
    """Squared distance of each pair (i[t], j[t]), summed over the axes in order (as
    ``np.sum((x[i] - x[j]) ** 2, axis=1)``), without the [pairs, d] temporaries."""
    out = np.empty(i.shape[0])
    for t in range(i.shape[0]):
        a, b = i[t], j[t]
        total = 0.0
        for k in range(x.shape[1]):
            diff = x[a, k] - x[b, k]
            total += diff * diff
        out[t] = total
    return out


@njit(cache=True)
def _csr_kernel(
    i: np.ndarray, j: np.ndarray, w: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover
    """Both directions of each pair counting-sorted by column, then stably by row (a radix
    sort in O(pairs + n)), so each row's columns come out sorted. Each pair adds one entry to
    rows i and j and one to columns i and j, so the column counts are the row counts."""
    indptr = np.zeros(n + 1, dtype=np.int64)
    for t in range(i.shape[0]):
        indptr[i[t] + 1] += 1
        indptr[j[t] + 1] += 1
    for r in range(n):
        indptr[r + 1] += indptr[r]
    fill = indptr[:-1].copy()
    row = np.empty(2 * i.shape[0], dtype=np.int64)  # by column: the row of each entry
    val = np.empty(2 * i.shape[0])
    for t in range(i.shape[0]):
        for a, b in ((i[t], j[t]), (j[t], i[t])):
            row[fill[b]] = a
            val[fill[b]] = w[t]
            fill[b] += 1
    fill = indptr[:-1].copy()
    indices = np.empty(2 * i.shape[0], dtype=np.int64)
    data = np.empty(2 * i.shape[0])
    for c in range(n):
        for p in range(indptr[c], indptr[c + 1]):
            r = row[p]
            indices[fill[r]] = c
            data[fill[r]] = val[p]
            fill[r] += 1
    return indptr, indices, data


def _dynamics(
    cfg: GraphConfig, positions: Any, velocities: Any, accelerations: Any, dt: float | None
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Positions [T, n, d] and the velocities and accelerations the kernel needs (given, or
    finite differences), checked."""
    pos = _check_frames(positions, "positions")
    need_v_for_a = cfg.needs_acceleration and accelerations is None
    vel = _derived(
        velocities, pos, "velocities", "positions", dt, cfg.needs_velocity or need_v_for_a
    )
    acc = None
    if cfg.needs_acceleration:
        acc = _derived(accelerations, pos, "accelerations", "velocities", dt, True, source=vel)
    return pos, vel, acc


def _sq_dist(x: np.ndarray | None) -> np.ndarray | None:
    return None if x is None else _pair_sq(x)


def _pair_sq(x: np.ndarray) -> np.ndarray:
    """Squared distances between agents per frame: [T, n, d] -> [T, n, n]."""
    out = np.zeros((x.shape[0], x.shape[1], x.shape[1]))
    for k in range(x.shape[2]):
        diff = x[:, :, None, k] - x[:, None, :, k]
        out += diff * diff
    return out


def _check_frames(values: Any, name: str) -> np.ndarray:
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise CollabError(f"{name} must be a numeric array [T, n, d]: {exc}") from exc
    if arr.ndim != 3 or arr.shape[2] not in (2, 3) or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise CollabError(
            f"{name} must have shape [T, n, d] with d = 2 or 3, got {arr.shape}; add a frame "
            "axis for a single frame (x[None])"
        )
    _finite(arr, name)
    return arr


def _finite(arr: np.ndarray, name: str) -> None:
    bad = ~np.isfinite(arr)
    if bad.any():
        where = tuple(int(v) for v in np.argwhere(bad)[0])
        raise CollabError(f"{name}{list(where)} = {arr[where]} is not finite; clean the input")


def _derived(
    given: Any,
    pos: np.ndarray,
    name: str,
    source_name: str,
    dt: float | None,
    needed: bool,
    *,
    source: np.ndarray | None = None,
) -> np.ndarray | None:
    if given is not None:
        arr = _check_frames(given, name)
        if arr.shape != pos.shape:
            raise CollabError(f"{name} has shape {arr.shape} but positions has {pos.shape}")
        return arr
    if not needed:
        return None
    if dt is None or isinstance(dt, bool) or not np.isfinite(dt) or dt <= 0:
        raise CollabError(
            f"dt={dt!r}: {name} were not given, so they are finite differences of {source_name} "
            "and need a time step dt > 0 (or set their weight to 0)"
        )
    if pos.shape[0] < 2:
        raise CollabError(
            f"{name} were not given and one frame has no finite differences; pass {name} or "
            "set their weight to 0"
        )
    # central differences along time, one-sided at the ends
    return np.gradient(source if source is not None else pos, float(dt), axis=0)


def _windowed(w: np.ndarray, window: int, reduce: str) -> np.ndarray:
    csum = np.cumsum(w, axis=0)
    out = csum.copy()
    out[window:] -= csum[:-window]
    if reduce == "mean":
        counts = np.minimum(np.arange(1, w.shape[0] + 1), window).astype(np.float64)
        out /= counts[:, None, None]
    return out
