"""``OUT/index.html``: one self-contained page (images inlined as base64, no scripts)."""

from __future__ import annotations

import base64
import html
from pathlib import Path
from typing import Any

from collabmarl.report import figures, tables
from collabmarl.report.loading import COMBINED
from collabmarl.report.model import ProblemGroup, Report
from collabmarl.versions import describe_set, differ

__all__ = ["render", "write"]

FIGURES = (
    ("fig4_sample_efficiency", "Figure 4: sample efficiency, IQM of normalised return"),
    ("fig6_iteration_time", "Figure 6: seconds per training iteration, by phase"),
    ("performance_profile", "Performance profiles, per task and over all tasks"),
    ("probability_of_improvement", "Probability of improvement of each variant on its baseline"),
)

BUDGET_CAPTION = "Probability of improvement of each variant on its baseline, at each budget"

CSS = """
body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:13px}
th,td{border-bottom:1px solid #ddd;padding:3px 8px;text-align:right;white-space:nowrap}
th:first-child,td:first-child,th:nth-child(2),td:nth-child(2){text-align:left}
tr.group td{border-top:2px solid #888}
caption{caption-side:top;text-align:left;font-style:italic;padding-bottom:4px;max-width:900px;
white-space:normal}
.ci{color:#777;font-size:11px}
img{max-width:100%;border:1px solid #eee}
.excluded{color:#a00}
code{background:#f4f4f4;padding:0 3px}
"""


def write(report: Report) -> Path:
    """Write ``report.out / index.html`` and return its path."""
    path = report.out / "index.html"
    path.write_text(render(report), encoding="utf-8")
    return path


def render(report: Report) -> str:
    """The page of ``report``, its figures read from ``report.out / figures``."""
    parts = [
        *_head(report),
        *_protocol(report),
        "<h2>Runs and seeds per cell</h2>",
        _cells_table(report),
        *(tables.to_html(t) for t in tables.report_tables(report).values()),
        *_headline(report),
        "<h2>Figures</h2>",
        *(_figure(report.out, name, caption) for name, caption in FIGURES),
        *(
            [_figure(report.out, figures.BUDGET_FIGURE, BUDGET_CAPTION)]
            if report.metrics.get("budgets")
            else []
        ),
        *_label_history(report),
        *_problems(report),
        "</body></html>",
    ]
    return "\n".join(parts)


def _head(report: Report) -> list[str]:
    m = report.metrics
    return [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<title>collab report</title>",
        f"<style>{CSS}</style></head><body>",
        "<h1>collab report</h1>",
        f"<p>{len(report.results.runs)} runs, tasks {_esc(', '.join(m['tasks']))}; "
        f"algorithms {_esc(', '.join(m['algorithms']))}.</p>",
    ]


def _protocol(report: Report) -> list[str]:
    settings = report.metrics["settings"]
    return [
        "<h2>Protocol</h2><ul>",
        f"<li><b>Normalisation:</b> {_esc(report.normalisation.describe())}.</li>",
        f"<li><b>Final score of a run:</b> mean return over the episodes of "
        "<code>collab_eval.json</code> (the final checkpoint, <code>collab evaluate</code>) "
        f"when present and current; otherwise <code>{_esc(settings['fallback'])}</code> "
        "(<code>last</code>: the mean of the last evaluation step's returns in the marl-eval "
        "json; <code>absolute</code>: the mean of its <code>absolute_metrics</code> returns, "
        "as marl-eval scores a run, which BenchMARL fills with the best episode ever seen)."
        "</li>",
        f"<li><b>Statistics:</b> rliable, {settings['reps']} stratified-bootstrap replications, "
        f"seed {settings['seed']}, {settings['confidence']:.0%} percentile CIs. "
        f"{COMBINED} uses, per algorithm, the seeds present on every task.</li>",
        *_versus(settings.get("versus", [])),
        *_versions(report.metrics["versions"]),
        "</ul>",
    ]


def _versus(pairs: list[list[str]]) -> list[str]:
    """The pairs given with ``--versus``, compared as well as each variant with its baseline."""
    if not pairs:
        return []
    shown = ", ".join(f"<code>P({_esc(a)} &gt; {_esc(b)})</code>" for a, b in pairs)
    return [f"<li><b>Also compared</b> (<code>--versus</code>): {shown}, in the tables and "
            "figures of probability of improvement beside each variant against its baseline "
            "(dashed in the figure against budget).</li>"]  # fmt: skip


def _versions(sets: list[dict[str, Any]]) -> list[str]:
    """What the runs ran on, with the commits of each version set; when the sets are more
    than one, which runs ran on which, said plainly."""
    if len(sets) == 1:
        return [f"<li><b>Versions:</b> {_esc(describe_set(sets[0]))}.</li>"]
    items = [f"<li><b>Versions differ:</b> {_esc(differ(sets))}.<ul>"]
    for found in sets:
        names = ", ".join(f"<code>{_esc(n)}</code>" for n in found["runs"])
        items.append(f"<li>{len(found['runs'])} run(s): {_esc(describe_set(found))}: {names}</li>")
    items.append("</ul></li>")
    return items


def _headline(report: Report) -> list[str]:
    """The paper's headline claim as we compute it: per task, the best C-variant against the
    strongest baseline, then the mean over tasks. Nothing when no task has both."""
    found = report.metrics.get("headline_gain")
    if found is None:
        return []
    rel, diff = found["relative_return"], found["normalised_difference"]
    rows = [
        "<h2>Best C-variant against the strongest baseline</h2><table><caption>Per task, "
        "C* is the mean final return (over seeds) of the best of "
        f"{_esc(', '.join(found['treated']))} and B* that of the strongest of "
        f'{_esc(", ".join(found["baselines"]))}. The paper\'s "+8.4%" has no formula; this '
        "is our reading of it (<code>docs/paper-notes.md</code> §13): (C* - B*) / |B*| of the "
        "raw return, and C* - B* of the normalised score, each averaged over the tasks. CIs "
        "resample the seeds of every cell and choose the best again in each draw.</caption>",
        "<thead><tr><th>Task</th><th>C*</th><th>B*</th><th>(C* - B*) / |B*|</th>"
        "<th>normalised C* - B*</th></tr></thead><tbody>",
    ]
    for task, r in rel["per_task"].items():
        d = diff["per_task"][task]
        rows.append(
            f"<tr><td>{_esc(task)}</td><td>{_esc(r['best_treated'])}</td>"
            f"<td>{_esc(r['strongest_baseline'])}</td><td>{_interval(r, percent=True)}</td>"
            f"<td>{_interval(d, percent=False)}</td></tr>"
        )
    rows.append(
        f"<tr class='group'><td>mean over tasks</td><td></td><td></td>"
        f"<td>{_interval(rel['overall'], percent=True)}</td>"
        f"<td>{_interval(diff['overall'], percent=False)}</td></tr></tbody></table>"
    )
    return ["".join(rows)]


def _interval(est: dict[str, Any], *, percent: bool) -> str:
    """``point [low, high]`` of a gain's estimate (:func:`~collabmarl.report.tables.signed`)."""
    low, high = (tables.signed(est[k], percent=percent) for k in ("ci_low", "ci_high"))
    return f"{tables.signed(est['point'], percent=percent)} <span class='ci'>[{low}, {high}]</span>"


def _cells_table(report: Report) -> str:
    """How many runs, of which seeds, each (task or COMBINED, algorithm) cell has."""
    m = report.metrics
    columns = [*m["tasks"], COMBINED]
    rows = ["<table><thead><tr><th>Algorithm</th>"]
    rows += [f"<th>{_esc(c)}</th>" for c in columns]
    rows.append("</tr></thead><tbody>")
    for algorithm in m["algorithms"]:
        rows.append(f"<tr><td>{_esc(algorithm)}</td>")
        for col in columns:
            cell = m["metrics"].get(col, {}).get(algorithm)
            if cell is None:
                rows.append("<td>–</td>")
                continue
            seeds = ",".join(str(s) for s in cell["seeds"])
            rows.append(f"<td>{cell['n_runs']} runs (seeds {_esc(seeds)})</td>")
        rows.append("</tr>")
    rows.append("</tbody></table>")
    return "".join(rows)


def _figure(out: Path, name: str, caption: str) -> str:
    """The figure's PNG inlined as base64, captioned with the name of its PDF."""
    data = base64.b64encode((out / "figures" / f"{name}.png").read_bytes()).decode("ascii")
    return (
        f"<figure><img alt='{_esc(caption)}' src='data:image/png;base64,{data}'>"
        f"<figcaption>{_esc(caption)} (<code>figures/{name}.pdf</code>)</figcaption></figure>"
    )


def _label_history(report: Report) -> list[str]:
    """The runs with a dynamic layout: per cell, when the labels last changed and their mean
    NMI with the task's default layout; then each run's label-history figure. Nothing when no
    run has a ``coalitions.jsonl``."""
    found = report.metrics.get("label_history")
    if not found:
        return []
    rows = [
        "<table><caption>Each update of a dynamic layout (coalition=se, shuffle) is a line of "
        "the run's <code>coalitions.jsonl</code>. <i>Last change</i>: the update after which "
        "no label changed again (<i>still changing</i>: it was the run's last update). "
        "<i>NMI with default</i>: the NMI between each update's labels and the task's "
        "hand-set layout, averaged over the run's updates, then over its runs.</caption>",
        "<thead><tr><th>Task</th><th>Algorithm</th><th>Group</th><th>Runs</th>"
        "<th>Last change, per seed</th><th>NMI with default</th></tr></thead><tbody>",
    ]
    for cell in found["cells"]:
        changes = "<br>".join(_last_change(r) for r in cell["runs"])
        mean = cell["mean_nmi_default"]
        nmi = "–" if mean is None else f"{mean:.3f}"
        rows.append(
            f"<tr><td>{_esc(cell['task'])}</td><td>{_esc(cell['algorithm'])}</td>"
            f"<td>{_esc(cell['group'])}</td><td>{cell['n_runs']}</td><td>{changes}</td>"
            f"<td>{nmi} (<code>{_esc(cell['default_layout'])}</code>)</td></tr>"
        )
    rows.append("</tbody></table>")
    parts = ["<h2>Label history</h2>", "".join(rows)]
    for run in found["runs"]:
        caption = (
            f"{run['algorithm']} on {run['task']}, seed {run['seed']} ({run['layout']}): the "
            "label of each agent from each update on; below, the number of coalitions and the "
            "NMI with the labels before each update"
        )
        parts.append(_figure(report.out, run["figure"], caption))
    return parts


def _last_change(run: dict[str, Any]) -> str:
    """One seed's entry of the label-history table."""
    where = f"seed {run['seed']}: "
    last = run["last_change"]
    if last is None:
        return where + f"no change in {run['n_updates']} update(s)"
    text = (f"update {last['update']} of {run['n_updates']}, iteration {last['iteration']}, "
            f"{last['frames']} frames")  # fmt: skip
    return where + text + ("" if run["settled"] else " (still changing)")


def _problems(report: Report) -> list[str]:
    """The heading (counting every problem) and one item per distinct note."""
    heading = f"<h2>Problems ({len(report.problems)})</h2>"
    groups = report.problem_groups
    if not groups:
        return [heading, "<p>None: every run was read in full.</p>"]
    return [heading, "<ul>", *(_problem_item(g) for g in groups), "</ul>"]


def _problem_item(group: ProblemGroup) -> str:
    cls = " class='excluded'" if group.excluded else ""
    tag = "excluded" if group.excluded else "note"
    where = group.label(code=lambda name: f"<code>{_esc(name)}</code>")
    return f"<li{cls}><b>{tag}</b> {where}: {_esc(group.reason)}</li>"


def _esc(text: str) -> str:
    return html.escape(str(text))
