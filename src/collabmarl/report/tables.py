"""Tables 1 and 2 of the paper, as Markdown, LaTeX and HTML, best in bold and second underlined.

One table model (:class:`Table`) renders three ways, so the three always agree. Each cell
carries its point estimate, its 95% CI (which the paper's tables lack) and its rank among the
algorithms it competes with.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from collabmarl.report.loading import COMBINED, algorithm_order, budget_tasks, split_algorithm
from collabmarl.stats.metrics import METRICS, Estimate

if TYPE_CHECKING:
    from collabmarl.report.model import Report

__all__ = [
    "METRIC_LABELS",
    "Cell",
    "Table",
    "report_tables",
    "table1",
    "table2",
    "to_html",
    "to_latex",
    "to_markdown",
]

METRIC_LABELS = {
    "median": "S1 Median",
    "iqm": "S2 IQM",
    "mean": "S3 Mean",
    "optimality_gap": "S4 Opt. gap",
}
LOWER_IS_BETTER = {"optimality_gap", "iteration_time"}


@dataclass
class Cell:
    """One table cell: a value, an optional CI and a rank (1 = best, 2 = second)."""

    text: str
    ci: str = ""
    rank: int | None = None
    value: float = math.nan


@dataclass
class Table:
    """A table with a header, rows of cells and row groups (separated by a rule)."""

    caption: str
    header: list[str]
    rows: list[list[Cell]] = field(default_factory=list)
    group_starts: set[int] = field(default_factory=set)
    left: int = 2
    """How many leading columns are labels (left-aligned)."""


def fmt(value: float) -> str:
    """A number at a precision that suits its size.

    >>> fmt(0.51234), fmt(-416.27), fmt(float("nan"))
    ('0.51', '-416.3', '–')
    """
    if not math.isfinite(value):
        return "–"
    return f"{value:.1f}" if abs(value) >= 100 else f"{value:.2f}"


def signed(value: float | None, *, percent: bool) -> str:
    """A gain: a signed percentage of a fraction, or a signed number; ``–`` where it is
    undefined (NaN in the report, null in metrics.json).

    >>> signed(0.084, percent=True), signed(-0.0412, percent=False), signed(None, percent=True)
    ('+8.4%', '-0.041', '–')
    """
    if value is None or not math.isfinite(value):
        return "–"
    return f"{100 * value:+.1f}%" if percent else f"{value:+.3f}"


def estimate_cell(est: Estimate | None) -> Cell:
    if est is None:
        return Cell("–")
    return Cell(fmt(est.point), f"[{fmt(est.low)}, {fmt(est.high)}]", value=est.point)


def rank(cells: Sequence[Cell], *, lower_is_better: bool) -> None:
    """Mark the best (1) and second best (2) distinct values among ``cells``, in place.

    Ties share a rank. Nothing is ranked when fewer than two cells have a value.

    >>> cells = [Cell("a", value=1.0), Cell("b", value=3.0), Cell("c", value=2.0)]
    >>> rank(cells, lower_is_better=False); [c.rank for c in cells]
    [None, 1, 2]
    """
    present = [c for c in cells if math.isfinite(c.value)]
    if len(present) < 2:
        return
    # Rank what the reader sees: values equal at the printed precision tie.
    shown = {id(c): _shown(c) for c in present}
    ordered = sorted(set(shown.values()), reverse=not lower_is_better)
    for c in present:
        position = ordered.index(shown[id(c)]) + 1
        c.rank = position if position <= 2 else None


def _shown(cell: Cell) -> float:
    try:
        return float(cell.text)
    except ValueError:
        return cell.value


def report_tables(report: Report) -> dict[str, Table]:
    """Tables 1 and 2 of ``report``, by file name (``table1``, ``table2``)."""
    m = report.metrics
    estimates = {
        col: {
            a: {k: Estimate(v["point"], v["ci_low"], v["ci_high"])
                for k, v in cell.items() if isinstance(v, dict)}
            for a, cell in per_alg.items()
        }
        for col, per_alg in m["metrics"].items()
    }  # fmt: skip
    flags = {
        a: (_flag(c["label"]), _flag(c["aggregate"]))
        for a, c in report.results.runs.groupby("algorithm").first().iterrows()
    }
    confidence = m["settings"]["confidence"]
    found = {
        "table1": table1(
            estimates,
            m["algorithms"],
            [*m["tasks"], COMBINED],
            normalisation=report.normalisation.mode,
            confidence=confidence,
        ),
        "table2": table2(estimates, flags, m["algorithms"], m["tasks"], confidence=confidence),
    }
    if m.get("budgets"):
        found["budget_improvement"] = budget_table(m, "improvement", confidence=confidence)
        found["budget_iqm"] = budget_table(m, "iqm", confidence=confidence)
        found["budget_iqm_difference"] = budget_table(m, "iqm_difference", confidence=confidence)
    return found


def budget_table(metrics: Mapping[str, Any], kind: str, *, confidence: float) -> Table:
    """The scores at each budget (``collab report --budget``), a column per budget: with
    ``kind`` ``improvement``, P(variant > baseline) per task and over all tasks; with
    ``iqm_difference``, IQM(variant) - IQM(baseline) of normalised score there; with ``iqm``,
    each algorithm's IQM of normalised score, with the number of runs it rests on (runs that
    stopped short leave the later budgets with fewer, and one run's interval is a point)."""
    budgets = metrics["budgets"]
    frames = sorted(budgets, key=int)
    places = [*budget_tasks(metrics), COMBINED]
    header = ["Task", "Algorithm" if kind == "iqm" else "Pair"]
    header += [f"{int(f):,} frames" for f in frames]
    what = BUDGET_TABLES[kind]
    runs = " and, in parentheses, the number of runs" if kind == "iqm" else ""
    table = Table(
        f"{what} at each budget, from every run's evaluation of its checkpoint there, with "
        f"{confidence:.0%} CIs{runs}; – where no run has a score at that budget.",
        header,
    )
    for place in places:
        names = _budget_names(metrics, place, kind)
        if names:
            table.group_starts.add(len(table.rows))
        for name in names:
            cells = [Cell("all tasks" if place == COMBINED else place), Cell(name)]
            for f in frames:
                cell = estimate_cell(_at_budget(budgets[f], place, kind, name))
                if kind == "iqm" and cell.ci:
                    cell.ci += f" ({budgets[f]['metrics'][place][name]['n_runs']})"
                cells.append(cell)
            table.rows.append(cells)
    return table


BUDGET_TABLES = {
    "improvement": "P(variant > baseline)",
    "iqm_difference": "IQM(variant) - IQM(baseline) of normalised final score",
    "iqm": "IQM of normalised final score",
}
"""What each kind of :func:`budget_table` holds, as its caption opens."""
_BUDGET_KEYS = {"improvement": "probability_of_improvement", "iqm_difference": "iqm_difference"}
"""Where a budget of ``metrics.json`` holds each kind that is by pair."""


def _budget_names(metrics: Mapping[str, Any], place: str, kind: str) -> list[str]:
    """The pairs (``improvement``, ``iqm_difference``) or algorithms (``iqm``) with a value at
    some budget."""
    budgets = metrics["budgets"].values()
    if kind in _BUDGET_KEYS:
        return sorted({k for b in budgets for k in b[_BUDGET_KEYS[kind]].get(place, {})})
    return algorithm_order({a for b in budgets for a in b["metrics"].get(place, {})})


def _at_budget(budget: Mapping[str, Any], place: str, kind: str, name: str) -> Estimate | None:
    """One budget's P(pair), IQM difference of a pair or IQM of an algorithm at ``place``;
    None where it has none."""
    if kind in _BUDGET_KEYS:
        found = budget[_BUDGET_KEYS[kind]].get(place, {}).get(name)
    else:
        found = budget["metrics"].get(place, {}).get(name, {}).get("iqm")
    return None if found is None else Estimate(found["point"], found["ci_low"], found["ci_high"])


def _flag(value: Any) -> bool | None:
    """A run's label or aggregate flag; None (shown ``?``) when it is not known."""
    return (
        None if value is None or (isinstance(value, float) and math.isnan(value)) else bool(value)
    )


def table1(
    estimates: Mapping[str, Mapping[str, Mapping[str, Estimate]]],
    algorithms: Sequence[str],
    columns: Sequence[str],
    *,
    normalisation: str,
    confidence: float,
) -> Table:
    """Table 1: S1-S4 of normalised final scores per task, and COMBINED over all tasks.

    ``estimates[column][algorithm][metric]``; ``columns`` are the tasks then ``COMBINED``.
    """
    table = Table(
        caption=(
            f"Table 1: normalised final return ({normalisation}), S1-S4 over seeds with "
            f"{confidence:.0%} stratified-bootstrap CIs. COMBINED: over all tasks. Bold: best, "
            "underlined: second (lowest optimality gap is best)."
        ),
        header=["Metric", "Algorithm", *columns],
    )
    for metric in METRICS:
        table.group_starts.add(len(table.rows))
        block = []
        for i, algorithm in enumerate(algorithms):
            label = Cell(METRIC_LABELS[metric] if i == 0 else "")
            cells = [
                estimate_cell(estimates.get(col, {}).get(algorithm, {}).get(metric))
                for col in columns
            ]
            block.append([label, Cell(algorithm), *cells])
        for j in range(len(columns)):
            rank([row[2 + j] for row in block], lower_is_better=metric in LOWER_IS_BETTER)
        table.rows.extend(block)
    return table


def table2(
    estimates: Mapping[str, Mapping[str, Mapping[str, Estimate]]],
    flags: Mapping[str, tuple[bool | None, bool | None]],
    algorithms: Sequence[str],
    tasks: Sequence[str],
    *,
    confidence: float,
) -> Table:
    """Table 2: the labeling x aggregation ablation, mean return and mean iteration time.

    ``estimates[task][algorithm]`` holds ``mean_return`` and ``iteration_time``; ``flags`` maps
    an algorithm to (label, aggregate). Ranks compare the variants of one base algorithm.
    """
    header = ["Algorithm", "Lbl.", "Aggr."]
    for task in tasks:
        header += [f"{task} return", f"{task} s/iter"]
    table = Table(
        caption=(
            "Table 2: labeling x aggregation. Mean final return (raw) and mean wall-clock "
            f"seconds per training iteration, over seeds, with {confidence:.0%} "
            "stratified-bootstrap CIs. Ranks compare the variants of each base algorithm "
            "(highest return, lowest time)."
        ),
        header=header,
        left=3,
    )
    bases: dict[str, list[str]] = {}
    for algorithm in algorithms:
        bases.setdefault(split_algorithm(algorithm)[0], []).append(algorithm)
    for members in bases.values():
        table.group_starts.add(len(table.rows))
        block = []
        for algorithm in members:
            label, aggregate = flags.get(algorithm, (None, None))
            row = [Cell(algorithm), Cell(_tick(label)), Cell(_tick(aggregate))]
            for task in tasks:
                cell = estimates.get(task, {}).get(algorithm, {})
                row += [
                    estimate_cell(cell.get("mean_return")),
                    estimate_cell(cell.get("iteration_time")),
                ]
            block.append(row)
        for j in range(3, len(header)):
            rank([row[j] for row in block], lower_is_better=(j - 3) % 2 == 1)
        table.rows.extend(block)
    return table


def _tick(flag: bool | None) -> str:
    return "?" if flag is None else ("✓" if flag else "✗")


def to_markdown(table: Table) -> str:
    """GitHub Markdown: ``**best**`` and ``<u>second</u>``, CI after the value."""
    lines = [f"*{table.caption}*", ""]
    lines.append("| " + " | ".join(table.header) + " |")
    aligns = ["---"] * table.left + ["---:"] * (len(table.header) - table.left)
    lines.append("| " + " | ".join(aligns) + " |")
    for row in table.rows:
        lines.append("| " + " | ".join(_md_cell(c) for c in row) + " |")
    return "\n".join(lines) + "\n"


def _md_cell(cell: Cell) -> str:
    text = cell.text
    if cell.rank == 1:
        text = f"**{text}**"
    elif cell.rank == 2:
        text = f"<u>{text}</u>"
    return f"{text} {cell.ci}" if cell.ci else text


def to_latex(table: Table) -> str:
    """A booktabs ``table`` (needs ``booktabs`` and ``amssymb``): ``\\textbf`` best,
    ``\\underline`` second, the CI in ``\\scriptsize``."""
    spec = "l" * table.left + "r" * (len(table.header) - table.left)
    lines = [
        r"\begin{table}[t]",
        r"\centering",
        r"\small",
        rf"\caption{{{_tex(table.caption)}}}",
        r"\resizebox{\linewidth}{!}{%",
        rf"\begin{{tabular}}{{{spec}}}",
        r"\toprule",
        " & ".join(_tex(h) for h in table.header) + r" \\",
    ]
    for i, row in enumerate(table.rows):
        lines.append(r"\midrule" if i in table.group_starts else "")
        lines.append(" & ".join(_tex_cell(c) for c in row) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}}", r"\end{table}"]
    return "\n".join(line for line in lines if line) + "\n"


def _tex_cell(cell: Cell) -> str:
    text = {"✓": r"$\checkmark$", "✗": r"$\times$"}.get(cell.text, _tex(cell.text))
    if cell.rank == 1:
        text = rf"\textbf{{{text}}}"
    elif cell.rank == 2:
        text = rf"\underline{{{text}}}"
    return rf"{text} {{\scriptsize {_tex(cell.ci)}}}" if cell.ci else text


def _tex(text: str) -> str:
    for char, repl in (("\\", r"\textbackslash{}"), ("&", r"\&"), ("%", r"\%"), ("_", r"\_"),
                       ("#", r"\#"), ("$", r"\$"), ("–", "--")):  # fmt: skip
        text = text.replace(char, repl)
    return text


def to_html(table: Table) -> str:
    """An HTML ``<table>`` with ``<b>`` best and ``<u>`` second."""
    out = [f"<table><caption>{html.escape(table.caption)}</caption><thead><tr>"]
    out += [f"<th>{html.escape(h)}</th>" for h in table.header]
    out.append("</tr></thead><tbody>")
    for i, row in enumerate(table.rows):
        cls = ' class="group"' if i in table.group_starts and i else ""
        out.append(f"<tr{cls}>")
        for cell in row:
            text = html.escape(cell.text)
            if cell.rank == 1:
                text = f"<b>{text}</b>"
            elif cell.rank == 2:
                text = f"<u>{text}</u>"
            ci = f' <span class="ci">{html.escape(cell.ci)}</span>' if cell.ci else ""
            out.append(f"<td>{text}{ci}</td>")
        out.append("</tr>")
    out.append("</tbody></table>")
    return "".join(out)
