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
    from matplotlib.lines import Line2D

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
    top = fig.add_subplot(grid[0, :])
    for col, label, color, style, width in _LINES:
        top.plot(rows["frame"], rows[col], label=label, color=color, ls=style, lw=width)
    for k, f in enumerate(snaps):
        top.axvline(f, color="black", ls=":", lw=1)
        right = f > 0.9 * t_max
        top.annotate(f"({'abcdefgh'[k % 8]})", (f, 1.0), xycoords=("data", "axes fraction"),
                     xytext=(-3 if right else 3, -14), textcoords="offset points", fontsize=11,
                     ha="right" if right else "left")  # fmt: skip
    top.set_xlabel("step", fontsize=12)
    top.set_ylabel("structural entropy (bits)", fontsize=12)
    top.tick_params(labelsize=10)
    top.set_xlim(0, max(t_max, 1))
    top.grid(alpha=0.3)
    top.legend(loc="best", fontsize=10, framealpha=0.9)
    top.set_title(title or "Structural entropy of the interaction graph", fontsize=13)

    xy = trajectory.positions[:, :, :2]
    lo, hi = xy[snaps].min(axis=(0, 1)), xy[snaps].max(axis=(0, 1))
    centre = (lo + hi) / 2
    half = 0.55 * float(max(hi - lo)) + 1e-3  # one square box for all snapshots
    cmap = plt.get_cmap("tab10")
    wmax = max(float(weights[snaps].max()), 1e-12)
    for k, f in enumerate(snaps):
        ax = fig.add_subplot(grid[1, k])
        row = rows.iloc[f]
        comm = np.array([int(c) for c in str(row["communities"]).split()])
        w = weights[f]
        for i, j in zip(*np.nonzero(np.triu(w, 1)), strict=True):
            s = w[i, j] / wmax
            ax.plot(xy[f, [i, j], 0], xy[f, [i, j], 1], color="#444444",
                    lw=0.6 + 3.4 * s, alpha=0.15 + 0.6 * s, zorder=1)  # fmt: skip
        ax.scatter(xy[f, :, 0], xy[f, :, 1], c=[cmap(c % 10) for c in comm], s=160,
                   edgecolors="black", linewidths=0.8, zorder=2)  # fmt: skip
        if trajectory.n_agents <= 20:
            for i in range(trajectory.n_agents):
                ax.annotate(str(i), xy[f, i], ha="center", va="center", fontsize=8, zorder=3)
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_aspect("equal", adjustable="box")
        ax.set_title(
            f"({'abcdefgh'[k % 8]}) step {f}: $H^2$={row['H2']:.3f} bits\n"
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
    return fig
