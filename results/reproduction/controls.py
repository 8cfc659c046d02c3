"""Issue 9, stage 5: the controls' tables in the README, drawn from the report's ``metrics.json``.

Per algorithm (MAPPO, QMIX) and task, the final return of each seed of the baseline X, the
default label ``c-X`` and each control (``a``, ``ca``, ``c1h``, ``id``, ``cshuf``; the README
says what each changes), their mean, and P(control > X) with its 95% CI. Every number is the
report's; this script only lays them out. Usage::

    .venv/bin/python results/reproduction/controls.py results/reproduction/report/metrics.json
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from main_grid import DIGITS, fmt_ci, seed_returns
from side_by_side import TASKS

ALGORITHMS = ("mappo", "qmix")
PREFIXES = ("c", "a", "ca", "c1h", "id", "cshuf")
"""The variants beside the baseline, in the README's order; the grids name them ``PREFIX-X``."""


def main(metrics_path: Path) -> None:
    metrics = json.loads(metrics_path.read_text())
    runs, improvement = metrics["runs"], metrics["probability_of_improvement"]
    for base in ALGORITHMS:
        print(f"{base}: final returns per seed (0, 1, 2), their mean, and P(X > {base}):\n")
        print(f"| task | variant | seeds 0, 1, 2 | mean | P(X > {base}) |")
        print("| --- | --- | --- | ---: | ---: |")
        names = (base, *(f"{prefix}-{base}" for prefix in PREFIXES))
        for task in TASKS:
            cells = metrics["metrics"].get(task, {})
            if not any(name in cells for name in names[2:]):
                continue  # no control on this task (passage)
            for name in (name for name in names if name in cells):
                mean = cells[name]["mean_return"]["point"]
                pair = improvement[task].get(f"{name} > {base}")
                print(f"| {task} | {name} | {seed_returns(runs, task, name)} | "
                      f"{mean:.{DIGITS[task]}f} | "
                      f"{'' if pair is None else fmt_ci(pair)} |")  # fmt: skip
        print()


if __name__ == "__main__":
    main(Path(sys.argv[1]))
