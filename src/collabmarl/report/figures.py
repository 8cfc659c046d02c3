"""Figures 4 and 6, performance profiles, probability of improvement and, for runs with a
dynamic layout, their label histories (PNG and PDF).

Sized for a paper: single-panel figures are 3.4 in wide (one column), grids 7 in (two
columns), with 8 pt text. Every number drawn comes from the ``metrics.json`` dictionary.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, cast

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import BoundaryNorm, ListedColormap  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from collabmarl.report.loading import (  # noqa: E402
    COMBINED,
    algorithm_order,
    budget_tasks,
    comparisons,
    split_algorithm,
)

__all__ = [
    "COLUMN",
    "improvement_by_budget",
    "iteration_time",
    "label_history",
    "performance_profile",
    "probability_of_improvement",
    "sample_efficiency",
    "write_all",
]

COLUMN = 3.4
"""Width of one paper column, in inches."""
PAGE = 7.0
STYLE: dict[str, Any] = {
    "font.size": 8,
    "axes.titlesize": 8,
    "axes.labelsize": 8,
    "legend.fontsize": 7,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "savefig.bbox": "tight",
    "savefig.dpi": 200,
}
TIMER_PARTS = (
    ("collection_time", "collection", "#4C72B0"),
    ("training_time", "training", "#DD8452"),
    ("evaluation_time", "evaluation", "#55A868"),
)


def colours(algorithms: list[str]) -> dict[str, Any]:
    """One colour per algorithm, stable across figures."""
    cmap = plt.get_cmap("tab10")
    return {a: cmap(i % 10) for i, a in enumerate(algorithms)}


def write_all(metrics: dict[str, Any], folder: Path) -> list[Path]:
    """Draw every figure into ``folder`` as PNG and PDF; returns the files written."""
    folder.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    with plt.rc_context(cast(Any, STYLE)):
        for name, draw in (
            ("fig4_sample_efficiency", sample_efficiency),
            ("fig6_iteration_time", iteration_time),
            ("performance_profile", performance_profile),
            ("probability_of_improvement", probability_of_improvement),
        ):
            files += _save(draw(metrics), folder, name)
        if metrics.get("budgets"):
            files += _save(improvement_by_budget(metrics), folder, BUDGET_FIGURE)
        for run in metrics.get("label_history", {}).get("runs", []):
            files += _save(label_history(run), folder, run["figure"])
    return files


BUDGET_FIGURE = "probability_of_improvement_by_budget"
"""The figure of P(C-X > X) against frames, drawn for a report with ``--budget``."""


def improvement_by_budget(metrics: dict[str, Any]) -> Figure:
    """P(variant > baseline) against the frames of each budget, with its CI as a band, one
    panel per task and over all tasks, one line per variant pair (dashed for a ``--versus``
    pair, in the colour of its first algorithm); 0.5 marks no difference."""
    budgets = metrics["budgets"]
    frames = sorted(int(f) for f in budgets)
    by_panel: dict[str, dict[str, list[tuple[int, dict[str, float]]]]] = {}
    for f in frames:
        for where, by_key in budgets[str(f)]["probability_of_improvement"].items():
            for key, est in by_key.items():
                by_panel.setdefault(where, {}).setdefault(key, []).append((f, est))
    panels = [t for t in [*budget_tasks(metrics), COMBINED] if by_panel.get(t)]
    if not panels:
        return _empty("no probability of improvement at any budget: no variant has its baseline")
    # with the algorithms that only stopped runs have, which only the budgets hold
    held = {a for b in budgets.values() for place in b["metrics"].values() for a in place}
    algorithms = algorithm_order({*metrics["algorithms"], *held})
    colour = colours(algorithms)
    compared, versus = _compared(metrics, algorithms)
    fig, axes = _grid(len(panels), width=PAGE, height=2.0)
    for ax, panel in zip(axes, panels, strict=True):
        for key, points in by_panel[panel].items():
            c = colour[compared[key][0]]
            xs = [f for f, _ in points]
            ax.fill_between(
                xs,
                [e["ci_low"] for _, e in points],
                [e["ci_high"] for _, e in points],
                color=c,
                alpha=0.2,
                lw=0,
            )
            ax.plot(xs, [e["point"] for _, e in points], "o--" if key in versus else "o-",
                    color=c, ms=3, label=f"P({_plain(key)})")  # fmt: skip
        ax.axhline(0.5, color="grey", ls="--", lw=0.8)
        ax.set_ylim(-0.02, 1.02)
        if len(frames) > 1:  # budgets grow by factors: a log axis spaces them evenly
            ax.set_xscale("log")
        ax.set_xticks(frames, [frames_label(f) for f in frames])
        ax.minorticks_off()
        ax.set_title(_title(panel))
        ax.set_xlabel("frames")
        ax.set_ylabel("probability of improvement")
    axes[0].legend(loc="best", frameon=False)
    fig.tight_layout()
    return fig


def frames_label(frames: int) -> str:
    """A budget as a tick shows it.

    >>> [frames_label(f) for f in (6000, 180000, 960000, 1980000, 3000000)]
    ['6k', '180k', '960k', '1.98M', '3M']
    """
    if frames >= 1_000_000:
        return f"{frames / 1e6:g}M"
    return f"{frames / 1e3:g}k" if frames >= 1000 else str(frames)


def _save(fig: Figure, folder: Path, name: str) -> list[Path]:
    """``fig`` as ``name.png`` and ``name.pdf``, closed after."""
    files = []
    for suffix, metadata in ((".png", {}), (".pdf", {"CreationDate": None})):
        path = folder / f"{name}{suffix}"  # no date in the PDF: same runs, same bytes
        fig.savefig(path, metadata=metadata)
        files.append(path)
    plt.close(fig)
    return files


def _grid(n: int, *, width: float, height: float) -> tuple[Figure, list[Any]]:
    cols = 1 if n == 1 else min(n, 3)
    rows = -(-n // cols)
    fig_width = COLUMN if cols == 1 else width
    fig, axes = plt.subplots(rows, cols, figsize=(fig_width, height * rows), squeeze=False)
    flat = list(axes.ravel())
    for ax in flat[n:]:
        ax.set_visible(False)
    return fig, flat[:n]


def _panels(metrics: dict[str, Any], by_panel: dict[str, Any]) -> list[str]:
    """The tasks, then ``COMBINED``, that have something to draw in ``by_panel``."""
    return [t for t in [*metrics["tasks"], COMBINED] if by_panel.get(t)]


def _title(panel: str) -> str:
    return "all tasks" if panel == COMBINED else _plain(panel)


def _plain(name: str) -> str:
    """A run's task or algorithm name as literal text: ``$`` would start matplotlib mathtext."""
    return name.replace("$", r"\$")


def _empty(text: str) -> Figure:
    fig, ax = plt.subplots(figsize=(COLUMN, 1.2))
    ax.axis("off")
    ax.text(0.5, 0.5, text, ha="center", va="center", wrap=True)
    return fig


def sample_efficiency(metrics: dict[str, Any]) -> Figure:
    """Figure 4: IQM normalised return against frames with CI bands, per task and aggregated."""
    curves = metrics["sample_efficiency"]
    panels = _panels(metrics, curves)
    if not panels:
        return _empty("no learning curves: no evaluation steps shared by the runs")
    colour = colours(metrics["algorithms"])
    fig, axes = _grid(len(panels), width=PAGE, height=2.0)
    handles: dict[str, Any] = {}
    for ax, panel in zip(axes, panels, strict=True):
        counts = set()
        for algorithm in metrics["algorithms"]:
            c = curves[panel].get(algorithm)
            if c is None:
                continue
            counts.add(c["n_runs"])
            frames = np.asarray(c["frames"], dtype=float)
            if len(frames) == 1:  # one evaluation: a band would be invisible
                err = [[c["iqm"][0] - c["ci_low"][0]], [c["ci_high"][0] - c["iqm"][0]]]
                line = ax.errorbar(frames, c["iqm"], yerr=err, color=colour[algorithm],
                                   marker="o", ms=3, capsize=3)  # fmt: skip
            else:
                (line,) = ax.plot(frames, c["iqm"], color=colour[algorithm], lw=1.3)
                ax.fill_between(frames, c["ci_low"], c["ci_high"], color=colour[algorithm],
                                alpha=0.2)  # fmt: skip
            handles.setdefault(algorithm, line)
        n = "-".join(str(k) for k in sorted({min(counts), max(counts)}))
        ax.set_title(f"{_title(panel)} (n={n} runs each)")
        ax.set_xlabel("frames")
        ax.set_ylabel("IQM normalised return")
        ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 3))
    fig.tight_layout(rect=(0, 0, 1, 0.88 if len(axes) > 3 else 0.8))
    fig.legend(list(handles.values()), [_plain(a) for a in handles], loc="upper center",
               frameon=False, ncol=min(len(handles), 6), bbox_to_anchor=(0.5, 0.955))  # fmt: skip
    fig.suptitle(
        f"Sample efficiency ({metrics['settings']['normalisation']['mode']} normalisation, "
        f"{metrics['settings']['confidence']:.0%} CIs)",
        fontsize=8,
        y=1.0,
    )
    return fig


def iteration_time(metrics: dict[str, Any]) -> Figure:
    """Figure 6: seconds per iteration, stacked collection / training / evaluation, per task;
    each labeled variant sits beside its baseline."""
    tasks = [
        t for t in metrics["tasks"]
        if any("collection_time" in c for c in metrics["metrics"][t].values())
    ]  # fmt: skip
    if not tasks:
        return _empty("no iteration times: every run lacks its timers_*.csv")
    fig, axes = _grid(len(tasks), width=PAGE, height=2.3)
    for ax, task in zip(axes, tasks, strict=True):
        cells = metrics["metrics"][task]
        names = [a for a in metrics["algorithms"] if "collection_time" in cells.get(a, {})]
        positions, x, previous = [], 0.0, None
        for a in names:
            base = split_algorithm(a)[0]
            x += 1.6 if previous is not None and base != previous else 1.0
            positions.append(x)
            previous = base
        bottom = np.zeros(len(names))
        for key, label, colour in TIMER_PARTS:
            height = np.array([cells[a][key]["point"] for a in names])
            ax.bar(positions, height, 0.8, bottom=bottom, color=colour, label=label)
            bottom += height
        ax.set_xticks(positions, [f"{_plain(a)} ({cells[a]['n_timed_runs']})" for a in names],
                      rotation=35, ha="right", rotation_mode="anchor")  # fmt: skip
        ax.tick_params(axis="x", labelsize=6.5)
        ax.set_title(_plain(task))
        ax.set_ylabel("seconds per iteration")
        ax.grid(axis="x", visible=False)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.tight_layout(rect=(0, 0, 1, 0.9))
    fig.legend(handles, labels, loc="upper center", ncol=3, frameon=False)
    return fig


def performance_profile(metrics: dict[str, Any]) -> Figure:
    """Run-score distributions per task and over all tasks: the fraction of runs whose
    normalised score exceeds each tau, with CI bands."""
    profiles = metrics["performance_profiles"]
    panels = _panels(metrics, profiles)
    if not panels:
        return _empty("no performance profile: no run has a score")
    colour = colours(metrics["algorithms"])
    fig, axes = _grid(len(panels), width=PAGE, height=2.2)
    handles: dict[str, Any] = {}
    for ax, where in zip(axes, panels, strict=True):
        for algorithm in metrics["algorithms"]:
            p = profiles[where].get(algorithm)
            if p is None:
                continue
            (handles[algorithm],) = ax.plot(
                p["tau"], p["fraction"], color=colour[algorithm], lw=1.3, drawstyle="steps-post"
            )
            ax.fill_between(p["tau"], p["ci_low"], p["ci_high"], color=colour[algorithm],
                            alpha=0.2, step="post")  # fmt: skip
        ax.set_xlabel(r"normalised score $\tau$")
        ax.set_ylabel(r"fraction of runs $> \tau$")
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(_title(where))
    if len(panels) == 1:
        axes[0].legend(
            list(handles.values()), [_plain(a) for a in handles], loc="best", frameon=False
        )
        fig.tight_layout()
    else:
        fig.tight_layout(rect=(0, 0, 1, 1 - 0.3 / fig.get_figheight()))  # 0.3 in for the legend
        fig.legend(list(handles.values()), [_plain(a) for a in handles], loc="upper center",
                   frameon=False, ncol=min(len(handles), 6))  # fmt: skip
    return fig


def probability_of_improvement(metrics: dict[str, Any]) -> Figure:
    """P(variant > baseline) per task and over all tasks, with CIs; 0.5 marks no difference."""
    rows = [
        (where, key, est)
        for where in _panels(metrics, metrics["probability_of_improvement"])
        for key, est in metrics["probability_of_improvement"][where].items()
    ]
    if not rows:
        return _empty("no probability of improvement: no variant has its baseline in the report")
    colour = colours(metrics["algorithms"])
    compared, _ = _compared(metrics, metrics["algorithms"])
    fig, ax = plt.subplots(figsize=(COLUMN, 0.45 + 0.25 * len(rows)))
    ys = np.arange(len(rows))[::-1]
    for y, (_, key, est) in zip(ys, rows, strict=True):
        c = colour[compared[key][0]]
        ax.plot([est["ci_low"], est["ci_high"]], [y, y], color=c, lw=5, alpha=0.45,
                solid_capstyle="butt")  # fmt: skip
        ax.plot([est["point"]], [y], "|", color="black", ms=9)
    labels = [f"P({_plain(k)}), {_title(w)}" for w, k, _ in rows]
    ax.set_yticks(ys, labels)
    ax.axvline(0.5, color="grey", ls="--", lw=0.8)
    ax.set_xlim(-0.02, 1.02)
    ax.set_ylim(-0.7, len(rows) - 0.3)
    ax.set_xlabel("probability of improvement")
    ax.grid(axis="y", visible=False)
    fig.tight_layout()
    return fig


def _compared(
    metrics: dict[str, Any], algorithms: list[str]
) -> tuple[dict[str, tuple[str, str]], set[str]]:
    """Every pair of ``algorithms`` that the report compares, by name (names may hold " > ":
    look a pair up, never split its name), and the names of its ``--versus`` pairs."""
    versus = metrics["settings"].get("versus", [])
    compared = comparisons(algorithms, versus)
    return compared, set(compared) - set(comparisons(algorithms))


LABELS_SHOWN = 10
"""Distinct colours in a label history (tab10); label l takes colour l mod 10."""
GROUPS_SHOWN = 6
"""Agent groups drawn in one label history, the first in the file's order; the title says
when there are more."""


def label_history(run: dict[str, Any]) -> Figure:
    """One run's labels over training: per group, a heatmap of each agent's label (colour)
    against the frames of each update, each update's labels holding until the next; below, the
    number of coalitions and the NMI with the labels before each update. A dashed line marks
    the last update that changed a label."""
    groups = dict(list(run["groups"].items())[:GROUPS_SHOWN])
    sizes = [len(g["labels"][0]) for g in groups.values()]
    heights = [min(2.4, 0.25 + 0.12 * n) for n in sizes] + [0.9]
    fig, axes = plt.subplots(
        len(heights), 1, sharex=True, figsize=(COLUMN, sum(heights) + 0.5),
        gridspec_kw={"height_ratios": heights},
    )  # fmt: skip
    palette = [plt.get_cmap("tab10")(i) for i in range(LABELS_SHOWN)]
    cmap = ListedColormap(palette)
    norm = BoundaryNorm(np.arange(LABELS_SHOWN + 1) - 0.5, LABELS_SHOWN)
    lines = axes[-1]
    nmi = lines.twinx()
    for (group, g), ax in zip(groups.items(), axes[:-1], strict=True):
        frames = np.asarray(g["frames"], dtype=float)
        labels = np.asarray(g["labels"]) % LABELS_SHOWN
        step = frames[-1] - frames[-2] if len(frames) > 1 else frames[0]
        edges = np.append(frames, frames[-1] + max(step, 1.0))
        ax.pcolormesh(edges, np.arange(labels.shape[1] + 1) - 0.5, labels.T, cmap=cmap,
                      norm=norm)  # fmt: skip
        ax.set_ylim(labels.shape[1] - 0.5, -0.5)  # agent 0 on top
        if labels.shape[1] <= 8:
            ax.set_yticks(range(labels.shape[1]))
        else:
            ax.yaxis.get_major_locator().set_params(integer=True)
        ax.set_ylabel("agent" if len(groups) == 1 else f"{_plain(group)}\nagent")
        ax.grid(visible=False)
        present = sorted(set(np.asarray(g["labels"]).ravel().tolist()))[:LABELS_SHOWN]
        handles = [Patch(color=palette[v % LABELS_SHOWN]) for v in present]
        ax.legend(handles, [str(v) for v in present], title="label", loc="upper left",
                  bbox_to_anchor=(1.01, 1.0), frameon=False, fontsize=6, title_fontsize=6,
                  handlelength=1.0)  # fmt: skip
        style = "-" if ax is axes[0] else "--"
        where = "" if len(groups) == 1 else f" ({_plain(group)})"
        lines.plot(frames, g["n_coalitions"], color="black", lw=1, ls=style, marker="o", ms=2,
                   drawstyle="steps-post", label=f"coalitions{where}")  # fmt: skip
        nmi.plot(frames, g["nmi_previous"], color="#DD8452", lw=1, ls=style, marker="o", ms=2,
                 label=f"NMI with previous{where}")  # fmt: skip
        if g["last_change"] is not None:
            for a in (ax, lines):
                a.axvline(g["last_change"]["frames"], color="grey", ls=":", lw=0.8)
    top = max(max(g["n_coalitions"]) for g in groups.values())
    lines.set_ylim(0, top + 1)
    lines.yaxis.get_major_locator().set_params(integer=True)
    lines.set_ylabel("coalitions")
    nmi.set_ylim(-0.05, 1.05)
    nmi.tick_params(axis="y", colors="#DD8452")
    nmi.grid(visible=False)
    nmi.spines["right"].set_visible(True)
    lines.set_xlabel("frames")
    lines.ticklabel_format(axis="x", style="sci", scilimits=(0, 3))
    handles = lines.get_legend_handles_labels()[0] + nmi.get_legend_handles_labels()[0]
    lines.legend(handles, [str(h.get_label()) for h in handles], loc="lower left",
                 bbox_to_anchor=(0.0, 1.0), frameon=False, fontsize=6, ncol=2,
                 borderaxespad=0.2)  # fmt: skip
    hidden = len(run["groups"]) - len(groups)
    more = f"; first {len(groups)} of {len(run['groups'])} groups" if hidden else ""
    axes[0].set_title(
        f"{_plain(run['algorithm'])}, {_plain(run['task'])}, seed {run['seed']} "
        f"({_plain(run['layout'])}{more})"
    )
    fig.tight_layout()
    return fig
