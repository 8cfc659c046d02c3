"""A figure in the style of the paper's Figure 5: entropy against step, and four snapshots of
the agents at their positions, coloured by community, with edges drawn by weight."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import numpy as np
import pandas as pd

from collabmarl.entropy.graphs import GraphConfig, interaction_graph
from collabmarl.entropy.trajectory import Trajectory
from collabmarl.errors import CollabError

__all__ = ["plot_timeline"]

_LINES = (("H1", "$H^1$ (flat)", "#7f7f7f", "-", 2.0),
          ("H2", "$H^2$ (communities)", "#1f77b4", "-", 2.6),
          ("Hinf", "$H^\\infty$ (optimal tree)", "#d62728", "--", 1.6))  # fmt: skip


def plot_timeline(
    table: pd.DataFrame,
    trajectory: Trajectory,
    *,
    graph: GraphConfig | None = None,
    frames: list[int] | None = None,
    title: str | None = None,
) -> Any:
    """Draw the timeline of one episode; returns the matplotlib Figure (Agg, no display needed).

    Parameters
    ----------
    table : the output of :func:`entropy_timeline` (rows of ``trajectory.episode`` are used)
    trajectory : the trajectory the table was computed from
    graph : the GraphConfig used for the table (edges are redrawn from it)
    frames : four frame indices for the snapshots; default evenly spaced
    title : optional figure title
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = table[table["episode"] == trajectory.episode].sort_values("frame")
    if len(rows) != trajectory.n_frames:
        raise CollabError(
            f"table has {len(rows)} rows for episode {trajectory.episode} but the trajectory has "
            f"{trajectory.n_frames} frames; pass the table computed from this trajectory"
        )
    cfg = graph if graph is not None else GraphConfig()
    t_max = trajectory.n_frames - 1
    snaps = frames if frames is not None else sorted({round(t_max * k / 3) for k in range(4)})
    if any(not 0 <= f <= t_max for f in snaps):
        raise CollabError(f"frames={snaps} must lie in 0..{t_max}")
    weights = interaction_graph(
        trajectory.positions, trajectory.velocities, trajectory.accelerations,
        dt=trajectory.dt, **asdict(cfg),
    )  # fmt: skip

    fig = plt.figure(figsize=(4.2 * max(len(snaps), 2), 8.4), layout="constrained")
    grid = fig.add_gridspec(2, len(snaps), height_ratios=[1.0, 1.25])
    _plot_curves(fig.add_subplot(grid[0, :]), rows, snaps, t_max, title)
    xy = trajectory.positions[:, :, :2]
    lo, hi = xy[snaps].min(axis=(0, 1)), xy[snaps].max(axis=(0, 1))
    box = ((lo + hi) / 2, 0.55 * float(max(hi - lo)) + 1e-3)  # one square box for all snapshots
    wmax = max(float(weights[snaps].max()), 1e-12)
    for k, f in enumerate(snaps):
        _plot_snapshot(fig.add_subplot(grid[1, k]), f"({_LETTERS[k % 8]}) step {f}",
                       rows.iloc[f], xy[f], weights[f] / wmax, box)  # fmt: skip
    return fig


_LETTERS = "abcdefgh"


def _plot_curves(ax: Any, rows: pd.DataFrame, snaps: list[int], t_max: int,
                 title: str | None) -> None:  # fmt: skip
    """H^1, H^2 and H^inf against step, with the snapshot frames marked (a), (b), ..."""
    for col, label, color, style, width in _LINES:
        ax.plot(rows["frame"], rows[col], label=label, color=color, ls=style, lw=width)
    for k, f in enumerate(snaps):
        ax.axvline(f, color="black", ls=":", lw=1)
        right = f > 0.9 * t_max
        ax.annotate(f"({_LETTERS[k % 8]})", (f, 1.0), xycoords=("data", "axes fraction"),
                    xytext=(-3 if right else 3, -14), textcoords="offset points", fontsize=11,
                    ha="right" if right else "left")  # fmt: skip
    ax.set_xlabel("step", fontsize=12)
    ax.set_ylabel("structural entropy (bits)", fontsize=12)
    ax.tick_params(labelsize=10)
    ax.set_xlim(0, max(t_max, 1))
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=10, framealpha=0.9)
    ax.set_title(title or "Structural entropy of the interaction graph", fontsize=13)


def _plot_snapshot(ax: Any, name: str, row: pd.Series, xy: np.ndarray, w: np.ndarray,
                   box: tuple[np.ndarray, float]) -> None:  # fmt: skip
    """Agents at ``xy`` [n, 2] coloured by the row's communities, edges by weight ``w`` (scaled
    to [0, 1]), in the square ``box`` (centre, half side)."""
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    cmap = plt.get_cmap("tab10")
    comm = np.array([int(c) for c in str(row["communities"]).split()])
    for i, j in zip(*np.nonzero(np.triu(w, 1)), strict=True):
        ax.plot(xy[[i, j], 0], xy[[i, j], 1], color="#444444",
                lw=0.6 + 3.4 * w[i, j], alpha=0.15 + 0.6 * w[i, j], zorder=1)  # fmt: skip
    ax.scatter(xy[:, 0], xy[:, 1], c=[cmap(c % 10) for c in comm], s=160,
               edgecolors="black", linewidths=0.8, zorder=2)  # fmt: skip
    if len(xy) <= 20:
        for i in range(len(xy)):
            ax.annotate(str(i), xy[i], ha="center", va="center", fontsize=8, zorder=3)
    centre, half = box
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_aspect("equal", adjustable="box")
    ax.set_title(
        f"{name}: $H^2$={row['H2']:.3f} bits\n"
        f"{int(row['n_communities'])} communities, {int(row['n_edges'])} edges",
        fontsize=10,
    )
    ax.set_xlabel("x", fontsize=10)
    ax.set_ylabel("y", fontsize=10)
    ax.tick_params(labelsize=8)
    handles = [
        Line2D(
            [],
            [],
            marker="o",
            ls="",
            color=cmap(c % 10),
            markeredgecolor="black",
            markersize=8,
            label=f"community {c}",
        )  # fmt: skip
        for c in np.unique(comm)[:10]
    ]
    ax.legend(handles=handles, fontsize=8, loc="best", framealpha=0.8)
