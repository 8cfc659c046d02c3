"""Issue 9: the paper's Table 1 beside ours, per task and algorithm.

The paper gives one min-max normalised number per task and algorithm (its S1 = S2 = S3, so one
run or one mean each; ``paper_table1.csv`` transcribes it) and S1-S4 over all tasks. Ours are
the IQM and the mean of the normalised final returns over seeds, with 95% CIs, from the
report's ``metrics.json``. Both are min-max normalised per task, but over different sets of
runs, so only the order of algorithms within a task compares, not the numbers. With 3 seeds
the IQM is the mean. Usage::

    .venv/bin/python results/reproduction/side_by_side.py results/reproduction/report/metrics.json
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

PAPER = Path(__file__).with_name("paper_table1.csv")
TASKS = ("balance", "discovery", "passage", "wheel")
BASES = ("ippo", "mappo", "maddpg", "iddpg", "vdn", "qmix", "masac")
ORDER = [name for base in BASES for name in (base, f"c-{base}")]


def _cell(est: dict[str, float] | None) -> str:
    if est is None:
        return "–"
    return f"{est['point']:.2f} [{est['ci_low']:.2f}, {est['ci_high']:.2f}]"


def main(metrics_path: Path) -> None:
    metrics = json.loads(metrics_path.read_text())
    with PAPER.open() as f:
        paper = {row["algorithm"]: row for row in csv.DictReader(f)}
    print("| task | algorithm | paper | ours, IQM | ours, mean | seeds |")
    print("| --- | --- | ---: | ---: | ---: | ---: |")
    for task in (*TASKS, "COMBINED"):
        for algorithm in ORDER:
            cell = metrics["metrics"].get(task, {}).get(algorithm)
            if task == "COMBINED":
                row = paper.get(algorithm)
                theirs = (
                    "not in the paper"
                    if row is None
                    else (f"{row['combined_s2']} (IQM), {row['combined_s3']} (mean)")
                )
            else:
                theirs = paper[algorithm][task] if algorithm in paper else "not in the paper"
            n = "–" if cell is None else str(cell["n_runs"])
            print(f"| {task} | {algorithm} | {theirs} | {_cell(cell and cell['iqm'])} | "
                  f"{_cell(cell and cell['mean'])} | {n} |")  # fmt: skip


if __name__ == "__main__":
    main(Path(sys.argv[1]))
