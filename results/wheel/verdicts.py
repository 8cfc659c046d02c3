"""Issue 35: the wheel study's verdicts at each budget, drawn from its committed reports.

For each report (``report-qmix``, ``report-mappo``), one table: a row per budget of
``collab report --budget`` and per comparison ``A > B`` of the report's probability of
improvement, with each side's IQM of the normalised score, the IQM difference A - B and
P(A > B), all with their 95% stratified-bootstrap intervals (in bold where P's leaves out 0.5,
or the difference's leaves out 0). The paper's score after 3M frames
(``results/reproduction/paper_table1.csv``, Table 1) is beside each side's IQM at 3M; the paper
normalised on its own runs' bounds, so it compares by size, not to the digit.
``results/wheel/README.md`` quotes the output verbatim (a test checks it). Usage::

    .venv/bin/python results/wheel/verdicts.py > results/wheel/verdicts.md
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

from collabmarl.report.figures import frames_label
from collabmarl.report.loading import COMBINED

HERE = Path(__file__).parent
REPORTS = ("report-qmix", "report-mappo")
PAPER = HERE.parent / "reproduction" / "paper_table1.csv"
PAPER_FRAMES = 3_000_000
"""The frames a run of the paper trained (Table 1's scores are after them)."""


def _interval(est: dict[str, float], signed: bool = False) -> str:
    def number(value: float) -> str:
        # a difference that rounds to zero reads +0.00, not -0.00
        return f"{value:+.2f}".replace("-0.00", "+0.00") if signed else f"{value:.2f}"

    return f"{number(est['point'])} [{number(est['ci_low'])}, {number(est['ci_high'])}]"


def _bold_unless(text: str, est: dict[str, float], null: float) -> str:
    return text if est["ci_low"] <= null <= est["ci_high"] else f"**{text}**"


def _paper() -> dict[str, str]:
    with PAPER.open() as f:
        return {row["algorithm"]: row["wheel"] for row in csv.DictReader(f)}


def _side(cells: dict[str, Any], algorithm: str, frames: int, paper: dict[str, str]) -> str:
    cell = cells[algorithm]
    text = f"{_interval(cell['iqm'])} ({cell['n_runs']})"
    if frames == PAPER_FRAMES:
        text += f"; paper {paper.get(algorithm, 'none')}"
    return text


def table(metrics: dict[str, Any], paper: dict[str, str]) -> list[str]:
    """The lines of one report's table (see the module's docstring)."""
    lines = ["| frames | A > B | IQM A (runs) | IQM B (runs) | IQM A - B | P(A > B) |",
             "| ---: | --- | --- | --- | --- | --- |"]  # fmt: skip
    for frames, budget in sorted(metrics["budgets"].items(), key=lambda item: int(item[0])):
        cells = budget["metrics"][COMBINED]
        for pair, chance in budget["probability_of_improvement"][COMBINED].items():
            better, worse = pair.split(" > ")
            difference = budget["iqm_difference"][COMBINED][pair]
            lines.append(
                f"| {frames_label(int(frames))} | {pair} | "
                f"{_side(cells, better, int(frames), paper)} | "
                f"{_side(cells, worse, int(frames), paper)} | "
                f"{_bold_unless(_interval(difference, signed=True), difference, 0.0)} | "
                f"{_bold_unless(_interval(chance), chance, 0.5)} |"
            )
    return lines


def main() -> None:
    paper = _paper()
    print("IQM of the normalised score [95% CI] (runs), on `results/budget/bounds.yaml`'s scale;")
    print("the paper's after 3M frames beside ours at 3M (Table 1; `none`: no row for it).")
    for report in REPORTS:
        metrics = json.loads((HERE / report / "metrics.json").read_text())
        print(f"\n`{report}/`:\n")
        print("\n".join(table(metrics, paper)))


if __name__ == "__main__":
    main()
