"""Structural entropy over time: one row per frame of a trajectory (a tidy table).

Per frame: H^1, H^2 and H^inf (exact where the graph is within range, else greedy, as the
``method`` column says), the communities of the optimal height-2 tree, and their NMI/ARI against
given coalition labels. Greedy frames start from the previous frame's communities (a warm start,
``docs/paper-notes.md`` §6), and a frame whose graph has moved far from the last one solved from
single agents is solved from single agents again.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any, TypeAlias

import numpy as np
import pandas as pd
import scipy.sparse as sp
from numba import njit
from scipy.sparse.csgraph import connected_components
from tqdm.auto import tqdm

from collabmarl.entropy.communities import community_ari, community_nmi
from collabmarl.entropy.exact import EXACT_MAX_AGENTS, optimal_tree_unchecked
from collabmarl.entropy.graphs import GraphConfig, interaction_graph, proximity_graphs
from collabmarl.entropy.greedy import Levels, greedy_tree_unchecked, warm_levels
from collabmarl.entropy.trajectory import Trajectory
from collabmarl.entropy.tree import degree_entropy
from collabmarl.errors import CollabError

__all__ = [
    "entropy_timeline",
    "graph_change",
    "timeline_json",
    "TIMELINE_COLUMNS",
    "MAX_GRAPH_CELLS",
    "REBUILD",
    "DIRTY",
]

#: Most weights (frames x agents x agents) of one episode's interaction graphs, which are held
#: in memory at once: 5e7 float64 is 400 MB per array.
MAX_GRAPH_CELLS = 50_000_000

#: Default of ``rebuild``: the relative change of the graph since the last frame solved from
#: single agents beyond which a frame is solved from single agents again (:func:`graph_change`).
REBUILD = 1.0

#: Perturbations of a greedy frame's local search (``greedy_tree``'s default); a warm frame
#: with dirty agents runs this share of them: ceil(RESTARTS * dirty agents / agents).
RESTARTS = 50

#: Default of ``dirty``: an agent is searched again on a warm frame once the L1 change of its
#: edge weights since it was last searched exceeds this share of its degree.
DIRTY = 0.05

#: Columns of the table, in order.
TIMELINE_COLUMNS = [
    "episode", "frame", "time", "n_agents", "n_edges", "vol",
    "H1", "H2", "Hinf", "method", "n_communities", "communities", "nmi", "ari",
]  # fmt: skip

Graph: TypeAlias = "np.ndarray | sp.csr_array"
"""One frame's weights: dense [n, n], or sparse on the radius path."""


def entropy_timeline(
    trajectory: Trajectory | Sequence[Trajectory],
    *,
    graph: GraphConfig | None = None,
    labels: Any = None,
    progress: bool | None = None,
    radius: float | None = None,
    warm_start: bool = True,
    rebuild: float = REBUILD,
    dirty: float = DIRTY,
) -> pd.DataFrame:
    r"""Per-frame structural entropy of a trajectory, as a tidy table.

    Each frame's interaction graph (:func:`interaction_graph`, eq. 3.5/3.6) gives

    .. math:: H^1(G_t) \ge H^2(G_t) \ge H^\infty(G_t)

    in bits, and the communities (children of the root of the optimal height-2 tree).

    Frames within the exact range (:data:`EXACT_MAX_AGENTS`) are solved exactly; the others by
    :func:`~collabmarl.entropy.greedy_tree`. **Warm start** (``warm_start=True``): a greedy frame
    starts from the previous frame's communities, split into their connected parts and searched
    locally (``greedy_tree(start=...)``, ``docs/paper-notes.md`` §6), so edges that appear,
    vanish or change weight cost only a local search. It is solved from single agents instead
    when it is the episode's first greedy frame or when the graph has moved far from the last
    frame r so solved:

    .. math:: \delta_t = \frac{\sum_{ij} |W_{t,ij} - W_{r,ij}|}{\sum_{ij} W_{r,ij}}
              > \mathrm{rebuild}

    (:func:`graph_change`). **Dirty agents** (``dirty`` > 0): a warm frame searches only the
    agents whose edges moved since they were last searched,

    .. math:: D_{t,i} = \sum_{s = l_i + 1}^{t} \sum_j |W_{s,ij} - W_{s-1,ij}|
              > \mathrm{dirty} \cdot d_{t,i}

    (:math:`l_i` the last frame that searched agent i, or the last one solved from single
    agents; :math:`D_{t,i}` bounds the L1 change of row i since then), and the modules that
    hold them (``greedy_tree``'s local moves start from them, a moved agent wakes its
    neighbours), with ceil(50 x the dirty share) perturbations drawn among the dirty agents;
    the other communities are kept, split into their connected parts. And each
    community part whose agents did not change keeps last frame's binary subtree for H^inf, its
    cost summed again on the new weights (``warm_levels(..., previous=...)``). A frame's H^inf
    is the binary hierarchy over its communities (``greedy_tree(height=None,
    start=communities, refine=False)``, or with those reused subtrees), at most its H^2.
    ``method`` says ``exact``, ``greedy`` (from single agents) or ``warm``. With
    ``warm_start=False`` every greedy frame is solved from single agents, H^inf by binary merges
    from single agents, as before warm starts existed.

    Parameters
    ----------
    trajectory : Trajectory or sequence of Trajectory
        Several trajectories (episodes) are stacked, told apart by the ``episode`` column.
    graph : GraphConfig, optional
        Kernel, hyper-parameters, threshold and window; default ``GraphConfig()``.
    labels : array_like [n], optional
        Coalition label per agent; default the trajectory's own ``labels``. Without labels the
        nmi/ari columns are NaN.
    progress : bool or None
        Show a tqdm bar; None: only on a terminal.
    radius : float > 0, optional
        Sparse graphs: only pairs of agents within ``radius`` are weighed, found with a KD-tree
        (:func:`~collabmarl.entropy.graphs.proximity_graphs`), frame by frame, with no n x n
        matrix and no :data:`MAX_GRAPH_CELLS` limit: for large swarms. None (default): every
        pair, the dense graphs of :func:`interaction_graph`.
    warm_start : bool, default True
        Start greedy frames from the previous frame's communities (above).
    rebuild : float >= 0, default :data:`REBUILD`
        Solve a greedy frame from single agents when :math:`\delta_t` exceeds it; 0: every
        frame whose graph changed.
    dirty : float >= 0, default :data:`DIRTY`
        Share of an agent's degree its edges must move by before a warm frame searches it
        again (above; ``docs/paper-notes.md`` §6). 0: every warm frame searches every agent and
        builds H^inf afresh (the full warm search).

    Returns
    -------
    pandas.DataFrame
        Columns :data:`TIMELINE_COLUMNS`; ``communities`` is the label per agent as a
        space-separated string, ``method`` is ``exact``, ``greedy`` or ``warm``.

    References
    ----------
    Li & Pan (2016), IEEE Trans. Inf. Theory 62(6). doi:10.1109/TIT.2016.2555904

    Examples
    --------
    >>> x = np.zeros((2, 4, 2))
    >>> x[:, :, 0] = [0.0, 0.1, 3.0, 3.1]
    >>> tl = entropy_timeline(Trajectory(x), graph=GraphConfig(beta=0, gamma=0, tau=0.01))
    >>> tl[["frame", "H1", "H2", "communities"]].to_string(index=False)
    ' frame  H1  H2 communities\n     0 2.0 1.0     0 0 1 1\n     1 2.0 1.0     0 0 1 1'
    """
    trajs = [trajectory] if isinstance(trajectory, Trajectory) else list(trajectory)
    if not trajs or not all(isinstance(t, Trajectory) for t in trajs):
        raise CollabError("trajectory must be a Trajectory or a non-empty list of them")
    cfg = graph if graph is not None else GraphConfig()
    _check_options(radius, warm_start, rebuild, dirty)
    for tr in trajs:
        cells = tr.n_frames * tr.n_agents**2
        if radius is None and cells > MAX_GRAPH_CELLS:
            raise CollabError(
                f"episode {tr.episode}: {tr.n_frames} frames x {tr.n_agents}^2 agent pairs is "
                f"{cells:,} weights, more than the {MAX_GRAPH_CELLS:,} held at once; use fewer "
                "frames or agents, or sparse graphs (radius=...)"
            )
    total = sum(t.n_frames for t in trajs)
    rows: list[dict[str, Any]] = []
    with tqdm(total=total, disable=None if progress is None else not progress, unit="frame") as bar:
        for tr in trajs:
            truth = _labels(labels if labels is not None else tr.labels, tr.n_agents)
            cache: dict[tuple[int, ...], tuple[float, float]] = {}
            solver = _Greedy(warm_start, rebuild, dirty)
            names = [str(i) for i in range(tr.n_agents)]  # community ids as text, made once
            for f, w in enumerate(_graphs(tr, cfg, radius)):
                rows.append(_frame_row(w, truth, cache, tr, f, solver, names))
                bar.update(1)
    return pd.DataFrame(rows, columns=TIMELINE_COLUMNS)


def graph_change(w: Graph, ref: Graph) -> float:
    r"""Relative L1 change of a weight matrix from a reference one, the timeline's rebuild rule:

    .. math:: \delta = \frac{\sum_{ij} |W_{ij} - R_{ij}|}{\sum_{ij} R_{ij}}

    (inf when R has no edge). Edges that appear, vanish or change weight all count.

    >>> graph_change(np.array([[0, 1.0], [1.0, 0]]), np.array([[0, 2.0], [2.0, 0]]))
    0.5
    """
    total = float(ref.sum())
    if sp.issparse(w) and sp.issparse(ref):
        diff = float(row_change(_as_csr(w), _as_csr(ref)).sum())
    else:
        diff = float(abs(w - ref).sum())
    return diff / total if total > 0 else float("inf")


def row_change(w: sp.csr_array, ref: sp.csr_array) -> np.ndarray:
    r"""The L1 change of each row, :math:`\sum_j |W_{ij} - R_{ij}|` [n], of two sparse
    matrices of the same shape, in one pass over their CSR arrays.

    >>> a = sp.csr_array(np.array([[0, 1.0], [1.0, 0]]))
    >>> row_change(a, sp.csr_array(2 * a)).tolist()
    [1.0, 1.0]
    """
    a, b = _canonical(w), _canonical(ref)
    return _row_l1(a.indptr, a.indices, a.data, b.indptr, b.indices, b.data)


def _as_csr(w: Any) -> sp.csr_array:
    """``w`` as a CSR array, itself where it is one (a copy would drop its canonical-format
    flag, which row_change would check again)."""
    return w if isinstance(w, sp.csr_array) else sp.csr_array(w)


def _canonical(w: sp.csr_array) -> sp.csr_array:
    if w.has_canonical_format:
        return w
    w = w.copy()
    w.sum_duplicates()
    return w


@njit(cache=True)
def _row_l1(
    ip: np.ndarray, ix: np.ndarray, wx: np.ndarray, jp: np.ndarray, jx: np.ndarray, vx: np.ndarray
) -> np.ndarray:  # pragma: no cover
    """Row sums of |A - B| for two CSR matrices with sorted columns (a merge per row)."""
    n = ip.shape[0] - 1
    out = np.zeros(n)
    for r in range(n):
        p, q = ip[r], jp[r]
        pe, qe = ip[r + 1], jp[r + 1]
        total = 0.0
        while p < pe or q < qe:
            if q >= qe or (p < pe and ix[p] < jx[q]):
                total += abs(wx[p])
                p += 1
            elif p >= pe or jx[q] < ix[p]:
                total += abs(vx[q])
                q += 1
            else:
                total += abs(wx[p] - vx[q])
                p += 1
                q += 1
        out[r] = total
    return out


def _check_options(radius: Any, warm_start: Any, rebuild: Any, dirty: Any) -> None:
    if radius is not None and (
        isinstance(radius, bool)
        or not isinstance(radius, int | float | np.integer | np.floating)
        or not np.isfinite(radius)
        or radius <= 0
    ):
        raise CollabError(f"radius={radius!r} must be a finite number > 0, or None (dense)")
    if not isinstance(warm_start, bool | np.bool_):
        raise CollabError(f"warm_start={warm_start!r} must be True or False")
    if (
        isinstance(rebuild, bool)
        or not isinstance(rebuild, int | float | np.integer | np.floating)
        or not rebuild >= 0
    ):
        raise CollabError(
            f"rebuild={rebuild!r} must be a number >= 0 (the relative change of the graph that "
            f"forces a solve from single agents; default {REBUILD})"
        )
    if (
        isinstance(dirty, bool)
        or not isinstance(dirty, int | float | np.integer | np.floating)
        or not (dirty >= 0 and np.isfinite(dirty))
    ):
        raise CollabError(
            f"dirty={dirty!r} must be a finite number >= 0 (the share of an agent's degree its "
            f"edges must move by before a warm frame searches it again; default {DIRTY})"
        )


def _graphs(tr: Trajectory, cfg: GraphConfig, radius: float | None) -> Iterator[Graph]:
    """The frames' weight matrices: dense [n, n] arrays, or sparse with a radius."""
    args = (tr.positions, tr.velocities, tr.accelerations)
    if radius is None:
        yield from interaction_graph(*args, dt=tr.dt, **asdict(cfg))
    else:
        yield from proximity_graphs(*args, dt=tr.dt, radius=float(radius), **asdict(cfg))


class _Greedy:
    """The greedy frames of one episode: warm starts, dirty agents and the rebuild rule."""

    def __init__(self, warm_start: bool, rebuild: float, dirty: float) -> None:
        self.warm_start = warm_start
        self.rebuild = rebuild
        self.dirty = dirty
        self.previous: np.ndarray | None = None  # the last frame's communities
        self.reference: Graph | None = None  # the last graph solved from single agents
        self.last: sp.csr_array | None = None  # the last graph this solver saw
        self.levels: Levels | None = None  # the last greedy frame's result
        self.drift: np.ndarray | None = None  # D_i, the change of row i since it was searched

    def solve(self, w: Graph, deg: np.ndarray) -> tuple[np.ndarray, float, float, str]:
        """The frame's communities, H^2, H^inf and method (``deg`` the row sums of ``w``)."""
        csr = _as_csr(w)
        if not self.warm_start:
            two = greedy_tree_unchecked(csr, 2)
            h_inf = greedy_tree_unchecked(csr, None).entropy
            return two.communities(), two.entropy, h_inf, "greedy"
        warm = self.previous is not None and self.reference is not None
        if warm and graph_change(w, self.reference) > self.rebuild:
            warm = False
        if not warm:
            self.reference = w
            levels = warm_levels(csr)
            self.drift = np.zeros((2, csr.shape[0]))
        elif self.dirty == 0 or self.levels is None or self.last is None:
            levels = warm_levels(csr, self.previous)
            self.drift = np.zeros((2, csr.shape[0]))
        else:
            assert self.drift is not None and self.previous is not None
            self.drift += row_change(csr, self.last)
            active = self.drift[0] > self.dirty * deg
            module = self.previous
            moved = np.bincount(module, self.drift[1]) > self.dirty * np.bincount(module, deg)
            split = moved[module]
            # the perturbations spread over the searched region: as many per agent as in full
            restarts = int(np.ceil(RESTARTS * active.mean()))
            levels = warm_levels(
                csr, self.previous, restarts=restarts, active=active, split=split,
                previous=self.levels,
            )  # fmt: skip
            self.drift[0, active] = 0.0
            self.drift[1, split] = 0.0
        self.previous, self.levels, self.last = levels.labels, levels, csr
        return levels.labels, levels.h2, levels.h_inf, "warm" if warm else "greedy"

    def seen(self, labels: np.ndarray) -> None:
        """An exact frame: its communities are the next warm start, searched in full."""
        self.previous = labels
        self.levels = None


def _labels(labels: Any, n: int) -> np.ndarray | None:
    if labels is None:
        return None
    lab = np.asarray(labels).ravel()
    if lab.size != n:
        raise CollabError(f"labels has {lab.size} entries but the trajectory has {n} agents")
    return lab


def _frame_row(
    w: Graph,
    truth: np.ndarray | None,
    cache: dict[tuple[int, ...], tuple[float, float]],
    tr: Trajectory,
    frame: int,
    solver: _Greedy,
    names: list[str],
) -> dict[str, Any]:
    deg = np.asarray(w.sum(axis=1)).ravel()
    active = deg > 0
    # components only where the count allows an exact frame (10k agents never do: it saved a
    # transpose and a labelling per frame)
    exact = int(active.sum()) <= EXACT_MAX_AGENTS[None]
    if exact:
        _, comp = connected_components(sp.csr_array(w), directed=False)
        biggest = int(np.bincount(comp[active]).max()) if active.any() else 0
        exact = biggest <= EXACT_MAX_AGENTS[2]
    if exact:
        two = optimal_tree_unchecked(w, 2)
        comm, h2, method = two.communities(), two.entropy, "exact"
        h_inf = optimal_tree_unchecked(w, None).entropy
        solver.seen(comm)
    else:
        comm, h2, h_inf, method = solver.solve(w, deg)
    key = tuple(comm.tolist())
    nmi = ari = float("nan")
    if truth is not None:
        if key not in cache:
            cache[key] = (community_nmi(comm, truth), community_ari(comm, truth))
        nmi, ari = cache[key]
    n_edges = int(np.count_nonzero(np.triu(w, 1))) if isinstance(w, np.ndarray) else w.nnz // 2
    return {
        "episode": tr.episode,
        "frame": frame,
        "time": frame * tr.dt if tr.dt is not None else float(frame),
        "n_agents": tr.n_agents,
        "n_edges": n_edges,
        "vol": float(deg.sum()),
        "H1": degree_entropy(deg),
        "H2": h2,
        "Hinf": h_inf,
        "method": method,
        "n_communities": int(comm.max()) + 1,
        "communities": " ".join(map(names.__getitem__, key)),
        "nmi": nmi,
        "ari": ari,
    }


def timeline_json(table: pd.DataFrame, meta: dict[str, Any] | None = None) -> str:
    """The table as JSON: ``{"meta": {...}, "frames": [one object per row]}`` (NaN -> null).

    >>> timeline_json(pd.DataFrame({"H1": [1.0, float("nan")]}))
    '{"meta": {}, "frames": [{"H1": 1.0}, {"H1": null}]}'
    """
    frames = json.loads(table.to_json(orient="records"))
    return json.dumps({"meta": meta or {}, "frames": frames})


def write_table(table: pd.DataFrame, directory: Path, *, parquet: bool = False) -> list[Path]:
    """Write ``timeline.csv`` (and ``timeline.parquet``) into ``directory``."""
    paths = [directory / "timeline.csv"]
    table.to_csv(paths[0], index=False)
    if parquet:
        paths.append(directory / "timeline.parquet")
        table.to_parquet(paths[-1], index=False)
    return paths
