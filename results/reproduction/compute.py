"""Issue 9: what the reproduction's runs cost, from the report's ``metrics.json``.

A run's time is its number of iterations times its mean iteration time (collection, training
and evaluation, BenchMARL's own timers), so it leaves out start-up and the final 100-episode
evaluation. Runs trained two or more at a time on 2 cores, under whatever else ran then, so
these are the times as run, not on an idle machine. Per task and algorithm (baseline and
C-variant together), the median minutes of a run of the main grid; then the hours of every
run in the report, by task. Usage::

    .venv/bin/python results/reproduction/compute.py results/reproduction/report/metrics.json
"""

from __future__ import annotations

import json
import statistics
import sys
from collections import defaultdict
from pathlib import Path

from side_by_side import BASES, ORDER, TASKS


def main(metrics_path: Path) -> None:
    runs = json.loads(metrics_path.read_text())["runs"]
    minutes: dict[tuple[str, str], list[float]] = defaultdict(list)
    hours: dict[str, float] = defaultdict(float)
    for run in runs:
        seconds = run["n_iterations"] * run["iteration_time"]
        hours[run["task"]] += seconds / 3600
        if run["algorithm"] in ORDER:
            minutes[(run["task"], run["base"])].append(seconds / 60)
    bases = [b for b in BASES if any((t, b) in minutes for t in TASKS)]
    print("Median minutes of a main-grid run (baseline and C-variant), as run:\n")
    print(f"| task | {' | '.join(bases)} |")
    print(f"| --- |{' ---: |' * len(bases)}")
    for task in TASKS:
        cells = [minutes.get((task, b)) for b in bases]
        row = " | ".join("–" if c is None else f"{statistics.median(c):.1f}" for c in cells)
        print(f"| {task} | {row} |")
    total = sum(hours.values())
    print(f"\nEvery run in the report ({len(runs)}), as run: {total:.1f} hours of one core")
    print("(" + ", ".join(f"{task} {hours[task]:.1f}" for task in TASKS if task in hours) + ").")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
