"""Issue 9: the main grid's tables in the README, drawn from the report's ``metrics.json``.

Three Markdown tables, for every algorithm of the main grid (the seven baselines and their
C-variants; not the controls) that the report holds:

1. per task and algorithm, the final return of each seed for X and C-X, with P(C-X > X) and its
   95% CI;
2. over all tasks, the IQM of the min-max normalised scores of X and C-X, with P(C-X > X);
3. the paper's "+8.4%": per task the best C-variant C* against the strongest baseline B*, in
   mean return, (C* - B*) / |B*|, and normalised, C* - B*, then their mean over tasks
   (``docs/paper-notes.md`` §13).

Every number is the report's; this script only lays them out, so that the README's tables are
redrawn by a command each time a stage adds runs (and moves the normalisation bounds). Usage::

    .venv/bin/python results/reproduction/main_grid.py results/reproduction/report/metrics.json
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from side_by_side import BASES, TASKS

DIGITS = {"balance": 1, "discovery": 2, "passage": 0, "wheel": 2}
"""Decimals of a final return per task: enough to tell the seeds apart, and no more."""


def fmt_ci(est: dict[str, float], fmt: str = ".2f", scale: float = 1.0, unit: str = "") -> str:
    """``point [low, high]`` of an estimate, each times ``scale``, in ``fmt``, then ``unit``."""
    point, low, high = (f"{scale * est[k]:{fmt}}{unit}" for k in ("point", "ci_low", "ci_high"))
    return f"{point} [{low}, {high}]"


def seed_returns(runs: list[dict], task: str, algorithm: str) -> str:
    """The final returns of an algorithm's runs on a task, in seed order, comma-separated."""
    mine = sorted(
        (r["seed"], r["return"]) for r in runs if (r["task"], r["algorithm"]) == (task, algorithm)
    )
    return ", ".join(f"{value:.{DIGITS[task]}f}" for _, value in mine)


def main(metrics_path: Path) -> None:
    metrics = json.loads(metrics_path.read_text())
    runs, improvement = metrics["runs"], metrics["probability_of_improvement"]
    present = {(r["task"], r["algorithm"]) for r in runs}
    bases = [b for b in BASES if any((t, b) in present and (t, f"c-{b}") in present for t in TASKS)]

    print("Final returns per seed (0, 1, 2), with P(C-X > X) per task [95% CI]:\n")
    print("| task | algorithm | baseline | C-variant | P(C-X > X) |")
    print("| --- | --- | --- | --- | --- |")
    for task in TASKS:
        for base in bases:
            pair = improvement.get(task, {}).get(f"c-{base} > {base}")
            if pair is None:
                continue
            print(f"| {task} | {base} | {seed_returns(runs, task, base)} | "
                  f"{seed_returns(runs, task, f'c-{base}')} | {fmt_ci(pair)} |")  # fmt: skip

    print("\nOver all tasks, the IQM of normalised scores and P(C-X > X) [95% CI]:\n")
    print("| algorithm | baseline IQM | C-variant IQM | P(C-X > X) |")
    print("| --- | --- | --- | --- |")
    combined = metrics["metrics"]["COMBINED"]
    overall = [b for b in bases if f"c-{b} > {b}" in improvement["COMBINED"]]
    for base in overall:
        pair = improvement["COMBINED"][f"c-{base} > {base}"]
        print(f"| {base} | {fmt_ci(combined[base]['iqm'], '.3f')} | "
              f"{fmt_ci(combined[f'c-{base}']['iqm'], '.3f')} | {fmt_ci(pair)} |")  # fmt: skip

    if len(overall) < len(bases):
        partial = ", ".join(b for b in bases if b not in overall)
        print(f"\n{partial}: not on every task yet, so in no overall score.")

    gain = metrics["headline_gain"]
    relative, normalised = gain["relative_return"], gain["normalised_difference"]
    among = ", ".join(gain["baselines"])
    print(f"\nThe best C-variant against the strongest baseline, among {among} and C-variants:\n")
    print("| task | C* | B* | (C* - B*) / \\|B*\\| | normalised C* - B* |")
    print("| --- | --- | --- | ---: | ---: |")
    for task in TASKS:
        rel, norm = relative["per_task"][task], normalised["per_task"][task]
        print(f"| {task} | {rel['best_treated']} | {rel['strongest_baseline']} | "
              f"{fmt_ci(rel, '+.1f', 100, '%')} | "
              f"{fmt_ci(norm, '+.3f')} |")  # fmt: skip
    print(f"| **mean over tasks** | | | **{fmt_ci(relative['overall'], '+.1f', 100, '%')}** | "
          f"**{fmt_ci(normalised['overall'], '+.3f')}** |")  # fmt: skip


if __name__ == "__main__":
    main(Path(sys.argv[1]))
