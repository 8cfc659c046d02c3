"""Issue 26: each algorithm's normalised scores at each budget beside the paper's Table 1.

The paper gives one min-max normalised number per task and algorithm after 3M frames
(``results/reproduction/paper_table1.csv`` transcribes it; it has no one-hot variant, no
C-MAPPO and no C-IPPO). Ours are the IQM of the normalised scores over seeds with 95% CIs at
each budget of this study's reports (``collab report --budget``; one row per task and algorithm
of each report, a column per budget of any), and the reproduction's 180k-frame runs for
comparison. This study normalises on the reproduction's bounds (``bounds.yaml``), so the two of
ours share a scale; the paper's bounds came from its own runs, so its numbers compare by order
and size, not to the digit.
Usage::

    .venv/bin/python results/budget/side_by_side.py results/budget/report/metrics.json \
        results/budget/report-wheel/metrics.json results/budget/report-ippo-qmix/metrics.json
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

from collabmarl.report.loading import algorithm_order, budget_tasks

HERE = Path(__file__).parent
PAPER = HERE.parent / "reproduction" / "paper_table1.csv"
REPRODUCTION = HERE.parent / "reproduction" / "report" / "metrics.json"


def _cell(cell: dict | None) -> str:
    if cell is None:
        return "–"
    est = cell["iqm"]
    return f"{est['point']:.2f} [{est['ci_low']:.2f}, {est['ci_high']:.2f}] ({cell['n_runs']})"


def main(metrics_paths: list[Path]) -> None:
    reports = [json.loads(path.read_text()) for path in metrics_paths]
    reproduction = json.loads(REPRODUCTION.read_text())["metrics"]
    with PAPER.open() as f:
        paper = {row["algorithm"]: row for row in csv.DictReader(f)}
    budgets = sorted({f for report in reports for f in report["budgets"]}, key=int)
    print("IQM of normalised score [95% CI] (runs); the paper's after 3M frames.\n")
    header = ["task", "algorithm", "paper, 3M", "reproduction, 180k"]
    header += [f"here, {int(f):,}" for f in budgets]
    print("| " + " | ".join(header) + " |")
    print("| --- | --- |" + " ---: |" * (len(header) - 2))
    for report in reports:
        budget = report["budgets"]
        for task in budget_tasks(report):
            # with the algorithms whose runs all stopped short (they have scores at budgets)
            scored = algorithm_order(a for b in budget.values() for a in b["metrics"].get(task, {}))
            for algorithm in scored:
                theirs = paper[algorithm][task] if algorithm in paper else "not in the paper"
                ours = [_cell(reproduction.get(task, {}).get(algorithm))]
                ours += [_cell(budget[f]["metrics"].get(task, {}).get(algorithm))
                         if f in budget else "–" for f in budgets]  # fmt: skip
                print(f"| {task} | {algorithm} | {theirs} | " + " | ".join(ours) + " |")


if __name__ == "__main__":
    main([Path(arg) for arg in sys.argv[1:]])
