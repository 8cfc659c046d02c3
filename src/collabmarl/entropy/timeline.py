"""Structural entropy over time: one row per frame of a trajectory (a tidy table).

Per frame: H^1, H^2 and H^inf (exact where the graph is within range, else greedy, as the
``method`` column says), the communities of the optimal height-2 tree, and their NMI/ARI against
given coalition labels.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from tqdm.auto import tqdm

from collabmarl.entropy.communities import community_ari, community_nmi
from collabmarl.entropy.exact import EXACT_MAX_AGENTS, optimal_tree_unchecked
from collabmarl.entropy.graphs import GraphConfig, interaction_graph
from collabmarl.entropy.greedy import greedy_tree
from collabmarl.entropy.trajectory import Trajectory
from collabmarl.entropy.tree import degree_entropy
from collabmarl.errors import CollabError

__all__ = ["entropy_timeline", "timeline_json", "TIMELINE_COLUMNS", "MAX_GRAPH_CELLS"]

#: Most weights (frames x agents x agents) of one episode's interaction graphs, which are held
#: in memory at once: 5e7 float64 is 400 MB per array.
MAX_GRAPH_CELLS = 50_000_000

#: Columns of the table, in order.
TIMELINE_COLUMNS = [
    "episode", "frame", "time", "n_agents", "n_edges", "vol",
    "H1", "H2", "Hinf", "method", "n_communities", "communities", "nmi", "ari",
]  # fmt: skip


def entropy_timeline(
    trajectory: Trajectory | Sequence[Trajectory],
    *,
    graph: GraphConfig | None = None,
    labels: Any = None,
    progress: bool | None = None,
) -> pd.DataFrame:
    r"""Per-frame structural entropy of a trajectory, as a tidy table.

    Each frame's interaction graph (:func:`interaction_graph`, eq. 3.5/3.6) gives

    .. math:: H^1(G_t) \ge H^2(G_t) \ge H^\infty(G_t)

    in bits, and the communities (children of the root of the optimal height-2 tree).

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

    Returns
    -------
    pandas.DataFrame
        Columns :data:`TIMELINE_COLUMNS`; ``communities`` is the label per agent as a
        space-separated string, ``method`` is ``exact`` or ``greedy``.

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
    for tr in trajs:
        cells = tr.n_frames * tr.n_agents**2
        if cells > MAX_GRAPH_CELLS:
            raise CollabError(
                f"episode {tr.episode}: {tr.n_frames} frames x {tr.n_agents}^2 agent pairs is "
                f"{cells:,} weights, more than the {MAX_GRAPH_CELLS:,} held at once; use fewer "
                "frames or agents (proximity_graph handles one large frame)"
            )
    total = sum(t.n_frames for t in trajs)
    rows: list[dict[str, Any]] = []
    with tqdm(total=total, disable=None if progress is None else not progress, unit="frame") as bar:
        for tr in trajs:
            truth = _labels(labels if labels is not None else tr.labels, tr.n_agents)
            weights = interaction_graph(
                tr.positions, tr.velocities, tr.accelerations, dt=tr.dt, **asdict(cfg)
            )
            cache: dict[tuple[int, ...], tuple[float, float]] = {}
            for f in range(tr.n_frames):
                rows.append(_frame_row(weights[f], truth, cache, tr, f))
                bar.update(1)
    return pd.DataFrame(rows, columns=TIMELINE_COLUMNS)


def _labels(labels: Any, n: int) -> np.ndarray | None:
    if labels is None:
        return None
    lab = np.asarray(labels).ravel()
    if lab.size != n:
        raise CollabError(f"labels has {lab.size} entries but the trajectory has {n} agents")
    return lab


def _frame_row(
    w: np.ndarray,
    truth: np.ndarray | None,
    cache: dict[tuple[int, ...], tuple[float, float]],
    tr: Trajectory,
    frame: int,
) -> dict[str, Any]:
    deg = w.sum(axis=1)
    active = deg > 0
    n_comp, comp = connected_components(sp.csr_array(w), directed=False)
    biggest = int(np.bincount(comp[active]).max()) if active.any() else 0
    exact = biggest <= EXACT_MAX_AGENTS[2] and int(active.sum()) <= EXACT_MAX_AGENTS[None]
    if exact:
        two = optimal_tree_unchecked(w, 2)
        h_inf = optimal_tree_unchecked(w, None).entropy
    else:
        two = greedy_tree(w, 2)
        h_inf = greedy_tree(w, None).entropy
    comm = two.communities()
    key = tuple(comm.tolist())
    nmi = ari = float("nan")
    if truth is not None:
        if key not in cache:
            cache[key] = (community_nmi(comm, truth), community_ari(comm, truth))
        nmi, ari = cache[key]
    return {
        "episode": tr.episode,
        "frame": frame,
        "time": frame * tr.dt if tr.dt is not None else float(frame),
        "n_agents": tr.n_agents,
        "n_edges": int(np.count_nonzero(np.triu(w, 1))),
        "vol": float(deg.sum()),
        "H1": degree_entropy(deg),
        "H2": two.entropy,
        "Hinf": h_inf,
        "method": "exact" if exact else "greedy",
        "n_communities": int(comm.max()) + 1,
        "communities": " ".join(map(str, key)),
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
