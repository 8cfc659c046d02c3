"""Issue 9, stage 6: does structural entropy track cooperation?

Reads what ``collab entropy`` wrote for each trained run (``trained/RUN/timeline.csv.gz``) and for
a uniform random policy with the run's seed (``random/TASK_sSEED/timeline.csv.gz``), and each
run's final return (``trained/RUN/collab_eval.json``, 100 deterministic episodes), and prints
markdown: one row per run, the per-cell means, the correlations across runs between the final
return and the mean H^2 (and the mean NMI of the communities against the task's default
labels), with bootstrap CIs, and C-MAPPO against MAPPO. It also draws
``entropy_vs_return.png``: final return against mean H^2, a panel per task. Usage::

    .venv/bin/python results/reproduction/entropy/summarise.py results/reproduction/entropy
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from collabmarl.stats.bootstrap import correlation  # noqa: E402

REPS, SEED = 2000, 0


def runs_table(root: Path) -> pd.DataFrame:
    """One row per trained run: its cell, final return, and mean H^2 and NMI of the trained and
    of the random policy."""
    rows = []
    for run in sorted((root / "trained").iterdir()):
        name, _, _ = run.name.rpartition("_")  # c-mappo_balance_s0_<hash> -> c-mappo_balance_s0
        algorithm, task, seed = name.split("_")
        trained = pd.read_csv(run / "timeline.csv.gz")
        random = pd.read_csv(root / "random" / f"{task}_{seed}" / "timeline.csv.gz")
        evaluation = json.loads((run / "collab_eval.json").read_text())
        rows.append({
            "task": task, "algorithm": algorithm, "seed": int(seed[1:]),
            "final_return": evaluation["mean_return"],
            "H2": trained["H2"].mean(), "H2_random": random["H2"].mean(),
            "nmi": trained["nmi"].mean(), "nmi_random": random["nmi"].mean(),
            "frames": len(trained),
        })  # fmt: skip
    return pd.DataFrame(rows).sort_values(["task", "algorithm", "seed"], ignore_index=True)


def _within(table: pd.DataFrame, column: str) -> pd.Series:
    """``column`` z-scored within each task, so that tasks with other scales can be pooled."""
    by_task = table.groupby("task")[column]
    return (table[column] - by_task.transform("mean")) / by_task.transform("std")


def _corr(x: pd.Series, y: pd.Series, method: str) -> str:
    est = correlation(x.to_numpy(), y.to_numpy(), method=method, reps=REPS, seed=SEED)
    return f"{est.point:+.2f} [{est.low:+.2f}, {est.high:+.2f}]"


def plot(table: pd.DataFrame, path: Path) -> None:
    """Final return against mean H^2, one panel per task, one marker per run; the dashed line is
    the random policy's mean H^2 over the same seeds."""
    tasks = sorted(table["task"].unique())
    fig, axes = plt.subplots(1, len(tasks), figsize=(5 * len(tasks), 4), squeeze=False)
    for ax, task in zip(axes[0], tasks, strict=True):
        cell = table[table["task"] == task]
        for (algorithm, group), marker in zip(cell.groupby("algorithm"), "os", strict=False):
            ax.scatter(group["H2"], group["final_return"], marker=marker, label=algorithm)
        ax.axvline(cell["H2_random"].mean(), color="grey", linestyle="--",
                   label="random policy")  # fmt: skip
        ax.set(title=task, xlabel="mean H^2 (bits)", ylabel="final return (100 episodes)")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110, metadata={"Software": None})
    plt.close(fig)


def main(root: Path) -> None:
    table = runs_table(root)
    plot(table, root / "entropy_vs_return.png")
    print("## Per run\n")
    print("| task | algorithm | seed | final return | mean H^2 | mean H^2, random | "
          "mean NMI | mean NMI, random |")  # fmt: skip
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in table.itertuples():
        print(f"| {r.task} | {r.algorithm} | {r.seed} | {r.final_return:.2f} | "
              f"{r.H2:.3f} | {r.H2_random:.3f} | {r.nmi:.3f} | {r.nmi_random:.3f} |")  # fmt: skip
    print(f"\nFrames per run, over all its episodes: {sorted(set(table['frames']))}.\n")

    print("## Per cell (mean over seeds)\n")
    print("| task | algorithm | final return | mean H^2 | trained - random H^2 | mean NMI | "
          "trained - random NMI |")  # fmt: skip
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: |")
    for (task, algorithm), c in table.groupby(["task", "algorithm"]):
        print(f"| {task} | {algorithm} | {c['final_return'].mean():.2f} | {c['H2'].mean():.3f} | "
              f"{(c['H2'] - c['H2_random']).mean():+.3f} | {c['nmi'].mean():.3f} | "
              f"{(c['nmi'] - c['nmi_random']).mean():+.3f} |")  # fmt: skip

    print(f"\n## Correlation with the final return, across runs ({REPS} bootstrap draws, "
          "95% CIs)\n")  # fmt: skip
    print("| runs | n | Spearman, H^2 | Pearson, H^2 | Spearman, NMI | Pearson, NMI |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for task, c in table.groupby("task"):
        print(f"| {task} | {len(c)} | {_corr(c['final_return'], c['H2'], 'spearman')} | "
              f"{_corr(c['final_return'], c['H2'], 'pearson')} | "
              f"{_corr(c['final_return'], c['nmi'], 'spearman')} | "
              f"{_corr(c['final_return'], c['nmi'], 'pearson')} |")  # fmt: skip
    pooled = {k: _within(table, k) for k in ("final_return", "H2", "nmi")}
    print(f"| both, z-scored within task | {len(table)} | "
          f"{_corr(pooled['final_return'], pooled['H2'], 'spearman')} | "
          f"{_corr(pooled['final_return'], pooled['H2'], 'pearson')} | "
          f"{_corr(pooled['final_return'], pooled['nmi'], 'spearman')} | "
          f"{_corr(pooled['final_return'], pooled['nmi'], 'pearson')} |")  # fmt: skip

    print("\n## C-MAPPO against MAPPO, seed by seed\n")
    print("| task | seed | H^2, c - none | NMI, c - none | return, c - none |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for task, c in table.groupby("task"):
        wide = c.pivot(index="seed", columns="algorithm")
        for seed in wide.index:
            d = {k: wide.at[seed, (k, "c-mappo")] - wide.at[seed, (k, "mappo")]
                 for k in ("H2", "nmi", "final_return")}  # fmt: skip
            print(
                f"| {task} | {seed} | {d['H2']:+.3f} | {d['nmi']:+.3f} | {d['final_return']:+.2f} |"
            )
        lower = int((wide[("H2", "c-mappo")] < wide[("H2", "mappo")]).sum())
        higher = int((wide[("nmi", "c-mappo")] > wide[("nmi", "mappo")]).sum())
        print(f"| {task} | all | lower on {lower} of {len(wide)} | higher on {higher} of "
              f"{len(wide)} | |")  # fmt: skip


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parent)
