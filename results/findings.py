"""Issue 37: the findings of every study in one table, drawn from the committed reports.

The root README and the docs' Results page both quote this table verbatim (a test checks
that, and that every number the README's findings give is one of this table's), so the
summary a reader sees first is the reports' numbers and cannot drift from them. Each row is a
comparison of one study's report: P(A > B) with its 95% stratified-bootstrap CI, over the
tasks named (the report's aggregate over them), at the budget named, from the report's own
``metrics.json``. An interval that leaves 0.5 out is in bold. This script only lays them out;
which comparisons are shown is :data:`ROWS`. Usage::

    .venv/bin/python results/findings.py > results/findings.md
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

HERE = Path(__file__).parent

VARIANTS = {"c": "raw label", "c1h": "one-hot label", "se": "SE label", "shuffle": "shuffled label"}
"""What each variant prefix of an algorithm name stands for; a bare name has no label."""
UPPER = {"ippo": "IPPO", "mappo": "MAPPO", "maddpg": "MADDPG", "iddpg": "IDDPG", "vdn": "VDN",
         "qmix": "QMIX", "masac": "MASAC"}  # fmt: skip


CAPTION = (
    "Each study's comparisons: P(A > B) over the tasks named, with its 95% stratified-bootstrap\n"
    "interval, from the study's committed report (in bold where it leaves out 0.5)."
)


@dataclass(frozen=True)
class Row:
    """One comparison of one study's report."""

    report: str
    """The report's folder, relative to ``results/``."""
    pairs: tuple[str, ...]
    """Keys of the report's probability of improvement, ``A > B``; several: the range of them."""
    task: str = "COMBINED"
    """A task of the report, or ``COMBINED``: its aggregate over every task."""
    budgets: tuple[int, ...] = ()
    """Frames to score at (``collab report --budget``); empty: each run's final checkpoint."""
    per_task: bool = False
    """Count the tasks' (task, pair) cells whose interval lies above 0.5 and below it, instead."""


WHEEL = (960_000, 3_000_000)
"""The wheel study's budgets shown: the budget study's longest, and the paper's."""

ROWS = (
    Row("wheel/report-mappo", ("c-mappo > mappo",), budgets=WHEEL),
    Row("wheel/report-mappo", ("c1h-mappo > mappo",), budgets=WHEEL),
    Row("wheel/report-mappo", ("c1h-mappo > c-mappo",), budgets=WHEEL),
    Row("wheel/report-qmix", ("c-qmix > qmix",), budgets=WHEEL),
    Row("budget/report", ("c-mappo > mappo",), budgets=(960_000,)),
    Row("budget/report", ("c1h-mappo > mappo",), budgets=(960_000,)),
    Row("budget/report", ("c1h-mappo > c-mappo",), "discovery", (180_000, 480_000, 960_000)),
    Row("budget/report-ippo-qmix", ("c-ippo > ippo",), budgets=(960_000,)),
    Row("budget/report-ippo-qmix", ("c-qmix > qmix",), budgets=(960_000,)),
    Row("budget/report-wheel", ("c-mappo > mappo",), budgets=(480_000,)),
    Row("budget/report-wheel", ("c1h-mappo > mappo",), budgets=(480_000,)),
    Row("reproduction/report", tuple(f"c-{base} > {base}" for base in UPPER)),
    Row("reproduction/report", tuple(f"c-{base} > {base}" for base in UPPER), per_task=True),
    Row("dynamic/report", ("se-mappo > mappo",)),
    Row("dynamic/report", ("c-mappo > mappo",)),
    Row("dynamic/report", ("shuffle-mappo > mappo",)),
)


@cache
def _metrics(report: str) -> dict[str, Any]:
    return json.loads((HERE / report / "metrics.json").read_text())


def frames_text(frames: int) -> str:
    """180000 as 180k, 1980000 as 1.98M, 3000000 as 3M."""
    if frames >= 1_000_000:
        return f"{frames / 1_000_000:.3g}M"
    return f"{frames / 1_000:.3g}k"


def _name(algorithm: str) -> tuple[str, str]:
    """The base algorithm's name and the label of an algorithm name, e.g. ('MAPPO', 'raw label')."""
    prefix, _, base = algorithm.rpartition("-")
    return UPPER.get(base, base), VARIANTS.get(prefix, prefix) if prefix else "no label"


def _comparison(pair: str) -> tuple[str, str]:
    better, worse = pair.split(" > ")
    (base, a), (_, b) = _name(better), _name(worse)
    return base, f"{a} > {b}"


def _estimate(est: dict[str, float]) -> str:
    text = f"{est['point']:.2f} [{est['ci_low']:.2f}, {est['ci_high']:.2f}]"
    return f"**{text}**" if not est["ci_low"] <= 0.5 <= est["ci_high"] else text


def _scope(metrics: dict[str, Any], budget: int | None) -> dict[str, Any]:
    return metrics if budget is None else metrics["budgets"][str(budget)]


def _seeds(row: Row) -> str:
    metrics = _metrics(row.report)
    seeds = set()
    for budget in row.budgets or (None,):
        cells = _scope(metrics, budget)["metrics"][row.task]
        for pair in row.pairs:
            for algorithm in pair.split(" > "):
                seeds.update(cells[algorithm]["seeds"])
    low, high = min(seeds), max(seeds)
    if sorted(seeds) == list(range(low, high + 1)):
        return f"{low}-{high}"
    return ", ".join(map(str, sorted(seeds)))


def _frames(row: Row) -> str:
    metrics = _metrics(row.report)
    if not row.budgets:
        (frames,) = {run["frames"] for run in metrics["runs"]}
        return frames_text(frames)
    text = ", ".join(frames_text(b) for b in row.budgets)
    budgets = metrics["budgets"]
    last = max(budgets, key=int)
    here = budgets[str(row.budgets[-1])]["n_runs"]
    if budgets[last]["n_runs"] < here:
        text += f" ({here} runs; {budgets[last]['n_runs']} reach {frames_text(int(last))})"
    return text


def _result(row: Row) -> str:
    metrics = _metrics(row.report)
    if len(row.pairs) == 1:
        cells = [_scope(metrics, b)["probability_of_improvement"][row.task][row.pairs[0]]
                 for b in row.budgets or (None,)]  # fmt: skip
        return ", ".join(_estimate(cell) for cell in cells)
    (budget,) = row.budgets or (None,)
    improvement = _scope(metrics, budget)["probability_of_improvement"]
    if row.per_task:
        return _per_task(row, improvement)
    cells = {pair: improvement[row.task][pair] for pair in row.pairs}
    low = min(cells, key=lambda pair: cells[pair]["point"])
    high = max(cells, key=lambda pair: cells[pair]["point"])
    holding = sum(cell["ci_low"] <= 0.5 <= cell["ci_high"] for cell in cells.values())
    return (f"{cells[low]['point']:.2f} ({_comparison(low)[0]}) to "
            f"{cells[high]['point']:.2f} ({_comparison(high)[0]}); "
            f"{holding} of {len(cells)} intervals hold 0.5")  # fmt: skip


def _per_task(row: Row, improvement: dict[str, Any]) -> str:
    """The cells (task, pair) whose interval lies above 0.5 and below it, named by task."""
    tasks = _metrics(row.report)["tasks"]
    cells = [(task, pair, improvement[task][pair]) for task in tasks for pair in row.pairs]
    sides = {"ahead": [(t, p) for t, p, c in cells if c["ci_low"] > 0.5],
             "behind": [(t, p) for t, p, c in cells if c["ci_high"] < 0.5]}  # fmt: skip
    parts = []
    for side, chosen in sides.items():
        by_task = {t: [_comparison(p)[0] for tt, p in chosen if tt == t] for t in tasks}
        named = "; ".join(f"{', '.join(names)} on {t}" for t, names in by_task.items() if names)
        parts.append(f"{side} in {len(chosen)} of {len(cells)}" + (f" ({named})" if named else ""))
    return ", ".join(parts)


def _tasks(row: Row) -> str:
    return ", ".join(_metrics(row.report)["tasks"]) if row.task == "COMBINED" else row.task


def _algorithms(row: Row) -> str:
    bases = {_comparison(pair)[0] for pair in row.pairs}
    comparison = " / ".join(sorted({_comparison(pair)[1] for pair in row.pairs}))
    names = next(iter(bases)) if len(bases) == 1 else f"{len(bases)} algorithms"
    cells = ", per (task, algorithm)" if row.per_task else ""
    return f"{names}: {comparison}{cells}"


def main() -> None:
    print(CAPTION + "\n")
    print("| study | tasks | frames | seeds | comparison (A > B) | P(A > B) [95% CI] |")
    print("| --- | --- | --- | --- | --- | --- |")
    for row in ROWS:
        study = f"`results/{row.report.split('/')[0]}/`"
        print(f"| {study} | {_tasks(row)} | {_frames(row)} | {_seeds(row)} | "
              f"{_algorithms(row)} | {_result(row)} |")  # fmt: skip


if __name__ == "__main__":
    main()
