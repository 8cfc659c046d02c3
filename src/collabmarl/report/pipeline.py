"""``make_report``: runs in, tables, figures, ``index.html`` and ``metrics.json`` out.

:func:`compute` makes every number of the report, one section at a time; the renderers
(:mod:`~collabmarl.report.tables`, :mod:`~collabmarl.report.figures`,
:mod:`~collabmarl.report.html_page` and :func:`summary`) only read its result.
"""

from __future__ import annotations

import json
import math
import shutil
import sys
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from tqdm import tqdm

from collabmarl.atomic import DiskFull, disk_full, find_disk_full, move_into
from collabmarl.errors import CollabError
from collabmarl.labeling import group_history, parse_layout, resolve_labels
from collabmarl.labeling.history import GroupHistory
from collabmarl.report import figures, html_page, tables
from collabmarl.report.loading import (
    COMBINED,
    TIMERS,
    Problem,
    Results,
    algorithm_order,
    comparisons,
    from_relative,
    load_results,
    relative_name,
    scores_at,
    split_algorithm,
)
from collabmarl.report.model import Report, group_problems
from collabmarl.runs import check_writable
from collabmarl.stats.bootstrap import headline_gain
from collabmarl.stats.metrics import (
    Estimate,
    aggregate_metrics,
    interval_estimates,
    iqm_difference,
    mean_batched,
    performance_profiles,
    probability_of_improvement,
    run_mean_batched,
    sample_efficiency,
)
from collabmarl.stats.normalise import (
    DEFAULT_MODE,
    MODES,
    Normalisation,
    marl_eval_bounds,
    minmax_bounds,
    read_bounds,
)
from collabmarl.versions import describe_set, differ, version_sets

__all__ = ["compute", "label_history", "make_report", "summary"]

HEADLINE_VARIANT = "c"
"""The variant the paper calls COLLAB (the label alone): the treated side of the headline gain."""
SUMMARY_PROBLEMS = 10
"""How many lines of problems :func:`summary` prints; ``index.html`` lists them all."""

Combined = dict[str, tuple[np.ndarray, list[int]]]
"""``algorithm -> (scores (n_seeds, n_tasks), seeds)``: the runs behind COMBINED."""
Pairs = dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]
"""``task or COMBINED -> improvement key -> (variant scores, baseline scores)``."""
Bootstrap = dict[str, Any]
"""The keywords of every :mod:`collabmarl.stats.metrics` call: reps, seed, confidence, tick."""


def make_report(
    folders: Sequence[str | Path],
    out: str | Path,
    *,
    normalisation: str = DEFAULT_MODE,
    bounds: str | Path | None = None,
    reps: int = 2000,
    seed: int = 0,
    confidence: float = 0.95,
    fallback: str = "last",
    pairs: Mapping[str, str] | None = None,
    progress: bool = True,
    budgets: Sequence[int] = (),
    versus: Sequence[Sequence[str]] = (),
) -> Report:
    """Build the full report of the runs under ``folders`` into ``out``.

    Args:
        folders: run folders, folders of runs (searched recursively) or marl-eval json files
            (:func:`~collabmarl.report.loading.load_results`).
        out: output folder; created if needed, files in it are overwritten, once the whole new
            report is written (a full disk leaves an old report there intact).
        normalisation: ``marl-eval`` (per task, over every episode of every run in the
            report, :func:`~collabmarl.stats.normalise.marl_eval_bounds`), ``minmax`` (per
            task, over the runs' final scores and evaluation means, the rule of the reports
            drawn before ``marl-eval`` existed) or ``fixed`` (:data:`~collabmarl.stats.
            normalise.MODES`).
        bounds: YAML file of per-task bounds, required by ``fixed`` and used only by it.
        reps: bootstrap replications per estimate.
        seed: seed of every bootstrap (the same seed gives the same numbers).
        confidence: CI coverage.
        fallback: final score of runs without ``collab_eval.json``: ``last`` (the mean of the
            last evaluation step's returns) or ``absolute`` (the mean of the
            ``absolute_metrics`` returns, as marl-eval scores a run).
        pairs: ``{C: BASE}``, algorithms to compare whatever their names (``--pair C=BASE``).
        progress: show a progress bar for the bootstrap work, on stderr.
        budgets: frames at which to score every run as well, from its ``collab_eval.json``
            evaluations of its checkpoints there (:func:`~collabmarl.report.loading.scores_at`):
            the aggregates and P(C-X > X) at each budget, under ``budgets`` in
            ``metrics.json``, a table and a figure. A run without a score at a budget is left
            out of that budget and named.
        versus: ``[(A, B)]``, pairs of algorithms of any names to compare as well as each
            variant with its baseline (``--versus A:B``): P(A > B) beside P(C-X > X), and the
            IQM difference at each budget, e.g. the one-hot label against the raw one.

    The arguments are recorded in ``metrics.json`` (``arguments``, paths relative to ``out``),
    so that :func:`redraw` draws the report again from them alone; runs are named by their
    paths relative to ``out`` too (:func:`~collabmarl.report.loading.relative_name`), so the
    report is the same bytes whichever folder it is drawn from, and in a copy of its folders.

    Raises:
        CollabError: on a bad setting, or when no run can be used (the problems are listed).
    """
    _check_normalisation(normalisation, bounds)
    check_writable(out, "--out")
    budgets = _check_budgets(budgets)
    results = load_results(folders, fallback=fallback, pairs=pairs, names_from=out)
    if results.runs.empty:
        groups = group_problems(results.problems, runs=[])
        listed = "".join(f"\n  - {g.label()}: {g.reason}" for g in groups[:SUMMARY_PROBLEMS])
        more = len(groups) - SUMMARY_PROBLEMS
        listed += f"\n  ... and {more} more kinds of problem" if more > 0 else ""
        raise CollabError(f"no usable run among {len(results.problems)} found:{listed}")
    # with --budget, an algorithm whose runs all stopped short still has scores to compare
    held = {*results.algorithms, *(results.stopped["algorithm"] if budgets else [])}
    versus = _check_versus(versus, algorithm_order(held))
    norm = _normalisation(normalisation, bounds, results)
    metrics = compute(results, norm, reps=reps, seed=seed, confidence=confidence,
                      progress=progress, versus=versus)  # fmt: skip
    metrics["settings"]["fallback"] = fallback
    if pairs:
        metrics["settings"]["pairs"] = dict(pairs)
    if versus:
        metrics["settings"]["versus"] = versus
    if budgets:
        settings = {"reps": reps, "seed": seed, "confidence": confidence}
        metrics["budgets"], missing = budget_metrics(results, norm, budgets, settings, versus)
        stopped = set(results.stopped["run"])
        metrics["problems"] = [
            {**p, "reason": p["reason"] + _AT_BUDGETS} if p["where"] in stopped else p
            for p in metrics["problems"]
        ]
        metrics["problems"] += [p.__dict__ for p in missing]
    metrics["arguments"] = _arguments(
        folders, out, normalisation=normalisation, bounds=bounds, reps=reps, seed=seed,
        confidence=confidence, fallback=fallback, pairs=pairs, budgets=budgets, versus=versus,
    )  # fmt: skip
    report = _write_report(Report(Path(out), results, norm, metrics))
    report.summary = summary(report)
    return report


def _write_report(report: Report) -> Report:
    """Write the tables, figures, ``metrics.json`` and ``index.html`` of ``report`` into a
    temporary folder inside ``report.out``, then move each file into place
    (:func:`~collabmarl.atomic.move_into`: renames, which need no space). A full disk stops the
    build before any file of an old report in ``report.out`` is replaced.

    Raises:
        DiskFull: when the disk fills during the build; the old report is left intact.
    """
    out = report.out
    out.mkdir(parents=True, exist_ok=True)
    try:
        build = Path(tempfile.mkdtemp(prefix=".report-new-", dir=out))
    except OSError as err:
        raise disk_full(out / ".report-new", "the report", err) or err from None
    what = "the report's tables"
    try:
        report.out = build
        _write_tables(report)
        what = "the report's figures"
        figures.write_all(report.metrics, build / "figures")
        what = "the report's metrics.json"
        _write_json(build / "metrics.json", report.metrics)
        what = "the report's index.html"
        html_page.write(report)
    except BaseException as err:
        # the error first: it names the file and the free space, before the removal frees some
        full = find_disk_full(err, build, what) if isinstance(err, Exception) else None
        shutil.rmtree(build, ignore_errors=True)
        if full is None:
            raise
        raise DiskFull(
            f"{full} The old report in {out} is intact: the new one was being built in a "
            "temporary folder beside it, now removed, and no file of it was replaced."
        ) from None
    finally:
        report.out = out
    report.files = move_into(build, out)
    return report


def redraw(report_dir: str | Path, *, progress: bool = True) -> Report:
    """Draw the report in ``report_dir`` again from the arguments its ``metrics.json`` records
    (folders and bounds relative to it), into the same folder, from any working folder.

    Raises:
        CollabError: if ``report_dir`` has no ``metrics.json`` with recorded arguments.
    """
    folder = Path(report_dir)
    path = folder / "metrics.json"
    try:
        arguments = json.loads(path.read_bytes().decode("utf-8"))["arguments"]
        folders = [from_relative(folder, f) for f in arguments["folders"]]
        bounds = arguments["bounds"]
        options = {k: arguments[k] for k in ("normalisation", "reps", "seed", "confidence",
                                              "fallback", "pairs", "budgets")}  # fmt: skip
        options["versus"] = arguments.get("versus", [])  # recorded only when given
    except FileNotFoundError:
        raise CollabError(f"--redraw {folder}: no metrics.json there; is it a report?") from None
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as err:
        raise CollabError(
            f"--redraw {folder}: {path} does not record the arguments that drew it "
            f"({type(err).__name__}: {err}); draw it with collab report FOLDERS --out {folder}."
        ) from None
    return make_report(
        folders, folder, bounds=None if bounds is None else from_relative(folder, bounds),
        progress=progress, **options,
    )  # fmt: skip


def _arguments(
    folders: Sequence[str | Path], out: str | Path, *, bounds: str | Path | None,
    pairs: Mapping[str, str] | None, budgets: Sequence[int], versus: list[list[str]],
    **options: Any,
) -> dict[str, Any]:  # fmt: skip
    """The ``arguments`` section of ``metrics.json``: what :func:`redraw` needs. ``versus``
    is recorded only when given, so that the reports drawn before it existed redraw as they
    were."""
    return {
        "folders": [relative_name(f, out) for f in folders],
        "bounds": None if bounds is None else relative_name(bounds, out),
        **options,
        "pairs": dict(pairs or {}),
        "budgets": list(budgets),
        **({"versus": versus} if versus else {}),
    }


def _check_versus(versus: Sequence[Sequence[str]], algorithms: Sequence[str]) -> list[list[str]]:
    """``versus`` as ``[[A, B]]`` once each pair is known to name two different algorithms of
    the runs and not to repeat a comparison that the report makes anyway."""
    checked: list[list[str]] = []
    for pair in versus:
        first, second = pair
        shown = f"--versus {first}:{second}"
        unknown = [name for name in (first, second) if name not in algorithms]
        if unknown:
            raise CollabError(
                f"{shown}: no run of algorithm {unknown[0]!r}; the runs have: "
                f"{', '.join(algorithms)}."
            )
        if first == second:
            raise CollabError(f"{shown} compares an algorithm with itself; name two.")
        if comparisons([first, second]):  # P(B > A) is 1 - P(A > B), ties counted half
            raise CollabError(
                f"{shown}: the report compares each labeled variant with its baseline anyway; "
                "drop it."
            )
        if [first, second] in checked:
            raise CollabError(f"{shown} is given twice; drop one.")
        checked.append([first, second])
    return checked


def _check_budgets(budgets: Sequence[int]) -> list[int]:
    bad = [b for b in budgets if isinstance(b, bool) or not isinstance(b, int) or b <= 0]
    if bad:
        raise CollabError(f"--budget {bad[0]!r} must be a positive whole number of frames.")
    return sorted(set(budgets))


_AT_BUDGETS = "; it is scored at each --budget it reached"
"""Added to the problem of a stopped run (:attr:`~collabmarl.report.loading.Results.stopped`)
in a report with ``--budget``."""


def budget_metrics(
    results: Results, norm: Normalisation, budgets: Sequence[int], settings: dict[str, Any],
    versus: Sequence[Sequence[str]] = (),
) -> tuple[dict[str, Any], list[Problem]]:  # fmt: skip
    """``{frames: {n_runs, metrics, probability_of_improvement, iqm_difference}}``: the
    aggregates (S1-S4 and mean return) of every cell, P(C-X > X) and IQM(C-X) - IQM(X) (and
    the same of each ``versus`` pair), from each run's score at ``frames``, normalised as the
    report is; and a Problem for each run left out of a budget. The runs stopped short of
    their frames (a run that diverged, :attr:`~collabmarl.report.loading.Results.stopped`)
    count at each budget they reached, beside the complete ones."""
    out: dict[str, Any] = {}
    stopped = results.stopped
    unbounded = ~stopped["task"].isin(list(norm.bounds))
    missing = [
        Problem(
            str(run),
            f"left out of every budget: the {norm.mode} normalisation has no "
            f"bounds for {task}, whose runs all stopped early; give --normalise fixed "
            "--bounds FILE with its bounds",
            True,
        )  # fmt: skip
        for run, task in zip(stopped["run"][unbounded], stopped["task"][unbounded], strict=True)
    ]
    kept = stopped[~unbounded]
    candidates = pd.concat([results.runs, kept], ignore_index=True) if len(kept) else results.runs
    boot: Bootstrap = {**settings, "tick": lambda: None}
    for frames in budgets:
        runs, left_out = scores_at(candidates, frames, root=results.root)
        missing += left_out
        if runs.empty:
            out[str(frames)] = {"n_runs": 0, "metrics": {}, "probability_of_improvement": {},
                                "iqm_difference": {}}  # fmt: skip
            continue
        runs = _scored(runs, norm)
        tasks = sorted(set(runs["task"]))
        algorithms = algorithm_order(set(runs["algorithm"]))
        combined = _combined_scores(runs, tasks, algorithms, [])
        compared = comparisons(algorithms, versus)
        pairs = _pairs(runs, tasks, compared, combined)
        table, improvement = _cell_table(runs, tasks, combined, pairs, compared, boot)
        difference = {where: {k: e.as_dict() for k, e in iqm_difference(p, **boot).items()}
                      for where, p in pairs.items()}  # fmt: skip
        out[str(frames)] = {"n_runs": len(runs), "metrics": table,
                            "probability_of_improvement": improvement,
                            "iqm_difference": difference}  # fmt: skip
    return out, missing


def _cell_table(
    runs: pd.DataFrame, tasks: list[str], combined: Combined, pairs: Pairs,
    compared: dict[str, tuple[str, str]], boot: Bootstrap,
) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, Any]]]:  # fmt: skip
    """Every cell's aggregates (per task and COMBINED) with its P(A > B) for each compared
    pair, and the probabilities of improvement by place: the report's and each budget's."""
    table = {task: _task_cells(runs[runs["task"] == task], boot) for task in tasks}
    table[COMBINED] = _combined_cells(combined, boot)
    improvement = _improvement(pairs, boot)
    _add_improvement(table, improvement, compared)
    return table, improvement


def _check_normalisation(mode: str, bounds: str | Path | None) -> None:
    if mode not in MODES:
        raise CollabError(f"--normalise {mode!r} is unknown; use one of {list(MODES)}.")
    if mode == "fixed" and bounds is None:
        raise CollabError("--normalise fixed needs --bounds FILE.yaml with each task's low/high.")
    if mode != "fixed" and bounds is not None:
        raise CollabError("--bounds is only used with --normalise fixed; drop it or add that.")


def _normalisation(mode: str, bounds: str | Path | None, results: Results) -> Normalisation:
    """The bounds of ``mode`` (:data:`~collabmarl.stats.normalise.MODES`) for ``results``."""
    if mode == "marl-eval":
        return marl_eval_bounds(results.ranges)
    if mode == "minmax":
        return minmax_bounds(results.runs, results.curves)
    return read_bounds(bounds, results.tasks)  # type: ignore[arg-type]


def compute(
    results: Results,
    norm: Normalisation,
    *,
    reps: int,
    seed: int,
    confidence: float,
    progress: bool = False,
    versus: Sequence[Sequence[str]] = (),
) -> dict[str, Any]:
    """Every number of the report, as the dictionary that becomes ``metrics.json``; ``versus``
    as :func:`make_report` takes it."""
    runs, curves = _scored(results.runs, norm), _scored(results.curves, norm)
    tasks, algorithms = results.tasks, results.algorithms
    notes: list[Problem] = []  # the statistics' problems, after loading's
    combined = _combined_scores(runs, tasks, algorithms, notes)
    compared = comparisons(algorithms, versus)
    pairs = _pairs(runs, tasks, compared, combined)
    settings = {"reps": reps, "seed": seed, "confidence": confidence}
    with _progress(_n_bootstraps(runs, combined, pairs), progress) as tick:
        boot: Bootstrap = {**settings, "tick": tick}
        table, improvement = _cell_table(runs, tasks, combined, pairs, compared, boot)
        curve = _curves(curves, runs, tasks, algorithms, notes, boot)
        profiles = _profiles(runs, combined, boot)
    computed = {
        "settings": _settings(settings, norm),
        "tasks": tasks,
        "algorithms": algorithms,
        "metrics": table,
        "probability_of_improvement": improvement,
        "performance_profiles": profiles,
        "headline_gain": _headline(runs, tasks, algorithms, settings),
        "versions": version_sets(
            (Path(str(run)).name, str(versions))
            for run, versions in zip(runs["run"], runs["versions"], strict=True)
        ),
        "sample_efficiency": curve,
        "runs": _jsonable(runs.to_dict(orient="records")),
    }
    if results.labels:  # only runs with a dynamic layout have one; the others' report is as was
        computed["label_history"] = label_history(results, notes)
    computed["problems"] = [p.__dict__ for p in [*results.problems, *notes]]
    return computed


def label_history(results: Results, notes: list[Problem]) -> dict[str, Any]:
    """The ``label_history`` section: each run's labels per update, per group, with the NMI
    with the previous labels and with the task's default layout; and per (task, algorithm,
    group) cell, when each run's labels last changed and the mean NMI with the default layout
    (the mean over each run's updates, then over its runs).

    Runs come in the report's order (task, algorithm, seed); run i's figure is
    ``figures/label_history_<i>``. A default layout that does not fit the group is a note, and
    its NMI is null.
    """
    runs = results.runs.set_index("run")
    order = {a: i for i, a in enumerate(algorithm_order(results.runs["algorithm"]))}
    keyed = sorted(
        results.labels.items(),
        key=lambda item: (runs.at[item[0], "task"], order[runs.at[item[0], "algorithm"]],
                          int(runs.at[item[0], "seed"]), item[0]),
    )  # fmt: skip
    entries = []
    for i, (run, found) in enumerate(keyed):
        row = runs.loc[run]
        default = _default_layout(found.task_name)
        groups = {}
        for group in found.updates[0].groups:
            n_agents = len(found.updates[0].groups[group].labels)
            labels = _default_labels(default, n_agents, group, run, notes)
            groups[group] = _group_dict(group_history(found.updates, group, labels))
        entries.append({
            "run": run, "task": str(row["task"]), "algorithm": str(row["algorithm"]),
            "seed": int(row["seed"]), "figure": f"label_history_{i}",
            "layout": found.updates[-1].layout, "default_layout": _layout_text(default),
            "groups": groups,
        })  # fmt: skip
    return {"runs": entries, "cells": _label_cells(entries)}


def _default_layout(task_name: str) -> Any:
    """The task's hand-set layout (``conf/task_coalitions.yaml``): a layout, or a mapping of
    agent group to layout."""
    from collabmarl.experiment.task import default_layout

    return default_layout(task_name)[0]


def _layout_text(layout: Any) -> str:
    """A default layout as the report shows it.

    >>> _layout_text("contiguous:2"), _layout_text({"agent": "single", "adversary": "single"})
    ('contiguous:2', 'adversary: single, agent: single')
    """
    if isinstance(layout, dict):
        return ", ".join(f"{g}: {layout[g]}" for g in sorted(layout, key=str))
    return str(layout)


def _default_labels(
    layout: Any, n_agents: int, group: str, run: str, notes: list[Problem]
) -> np.ndarray | None:
    """The labels of ``layout`` for a group of ``n_agents``; None, with a note, if it does
    not fit."""
    try:
        return resolve_labels(parse_layout(layout), n_agents, group=group)
    except CollabError as err:
        notes.append(Problem(run, f"no NMI with the default layout in the label history: {err}",
                             excluded=False))  # fmt: skip
        return None


def _group_dict(history: GroupHistory) -> dict[str, Any]:
    """One group's :class:`~collabmarl.labeling.history.GroupHistory` as plain data."""
    last = history.last_change
    return {
        "iterations": history.iterations.tolist(),
        "frames": history.frames.tolist(),
        "labels": history.labels.tolist(),
        "n_coalitions": history.n_coalitions.tolist(),
        "changed": history.changed.tolist(),
        "nmi_previous": history.nmi_previous.tolist(),
        "nmi_default": None if history.nmi_default is None else history.nmi_default.tolist(),
        "last_change": None if last is None else {
            "update": last + 1, "iteration": int(history.iterations[last]),
            "frames": int(history.frames[last]),
        },
        "settled": history.settled,
    }  # fmt: skip


def _label_cells(entries: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (task, algorithm, group), in run order: each seed's last change and the mean NMI
    with the default layout."""
    cells: dict[tuple[str, str, str], dict[str, Any]] = {}
    for entry in entries:
        for group, g in entry["groups"].items():
            cell = cells.setdefault((entry["task"], entry["algorithm"], group), {
                "task": entry["task"], "algorithm": entry["algorithm"], "group": group,
                "default_layout": entry["default_layout"], "runs": [], "nmi_default": [],
            })  # fmt: skip
            cell["runs"].append({"seed": entry["seed"], "figure": entry["figure"],
                                 "n_updates": len(g["frames"]), "last_change": g["last_change"],
                                 "settled": g["settled"]})  # fmt: skip
            if g["nmi_default"] is not None:
                cell["nmi_default"].append(float(np.mean(g["nmi_default"])))
    out = []
    for cell in cells.values():
        means = cell.pop("nmi_default")
        cell["mean_nmi_default"] = float(np.mean(means)) if means else None
        cell["n_runs"] = len(cell["runs"])
        out.append(cell)
    return out


def _scored(table: pd.DataFrame, norm: Normalisation) -> pd.DataFrame:
    """A copy of ``table`` (runs or curves) with each row's normalised ``score``."""
    out = table.copy()
    out["score"] = [norm.apply(t, r) for t, r in zip(out["task"], out["return"], strict=True)]
    return out


def _n_bootstraps(runs: pd.DataFrame, combined: Combined, pairs: Pairs) -> int:
    """How many bootstrap calls :func:`compute` makes, for its progress bar: per task cell S1-S4,
    mean return, times, curve and profile; per COMBINED cell S1-S4, curve and profile; one per
    pair."""
    per_task = runs.groupby("task")["algorithm"].nunique().sum()
    return int(5 * per_task + 3 * len(combined) + sum(len(p) for p in pairs.values()))


@contextmanager
def _progress(total: int, show: bool) -> Iterator[Callable[[], None]]:
    """A ``tick`` that advances a progress bar (on stderr) over ``total`` bootstrap calls."""
    bar = tqdm(total=total, desc="bootstrap", disable=not show, file=sys.stderr)
    try:
        yield lambda: bar.update(1)
    finally:
        bar.close()


def _settings(settings: dict[str, Any], norm: Normalisation) -> dict[str, Any]:
    """The ``settings`` section: the bootstrap's and the normalisation's."""
    return {
        **settings,
        "bootstrap": "stratified (rliable 1.2), percentile CIs, one seed per entry",
        "normalisation": {
            "mode": norm.mode,
            "source": norm.source,
            "bounds": {t: list(b) for t, b in norm.bounds.items()},
        },
    }


def _task_cells(runs: pd.DataFrame, boot: Bootstrap) -> dict[str, dict[str, Any]]:
    """One task's cells, by algorithm: S1-S4 of its scores, its runs and seeds, its mean raw
    return and its mean seconds per iteration of each timer."""
    cells = dict(iter(runs.groupby("algorithm")))
    scores = {a: c["score"].to_numpy()[:, None] for a, c in cells.items()}
    out = {
        a: {**_as_dicts(est), "n_runs": len(cells[a]),
            "seeds": sorted(int(s) for s in cells[a]["seed"])}
        for a, est in aggregate_metrics(scores, **boot).items()
    }  # fmt: skip
    for a, mean in _mean_returns(cells, boot).items():
        out[a]["mean_return"] = mean
    for a, timers in _timers(cells, boot).items():
        out[a].update(timers)
    return out


def _mean_returns(cells: dict[str, pd.DataFrame], boot: Bootstrap) -> dict[str, dict[str, float]]:
    """Mean raw final return of each algorithm's runs (Table 2)."""
    raw = {a: c["return"].to_numpy()[:, None] for a, c in cells.items()}
    found = interval_estimates(raw, lambda s: np.array([s.mean()]), batched=mean_batched, **boot)
    return {a: Estimate(p[0], ci[0, 0], ci[1, 0]).as_dict() for a, (p, ci) in found.items()}


def _timers(cells: dict[str, pd.DataFrame], boot: Bootstrap) -> dict[str, dict[str, Any]]:
    """Mean seconds per iteration of each timer, over the runs that have them all (Figure 6)."""
    timed = {a: c[list(TIMERS)].dropna().to_numpy() for a, c in cells.items()}
    timed = {a: t for a, t in timed.items() if len(t)}
    out: dict[str, dict[str, Any]] = {}
    found = interval_estimates(timed, lambda s: s.mean(axis=0), batched=run_mean_batched, **boot)
    for a, (p, ci) in found.items():
        out[a] = {name: Estimate(p[i], ci[0, i], ci[1, i]).as_dict()
                  for i, name in enumerate(TIMERS)}  # fmt: skip
        out[a]["n_timed_runs"] = len(timed[a])
    return out


def _combined_cells(combined: Combined, boot: Bootstrap) -> dict[str, dict[str, Any]]:
    """The COMBINED column: S1-S4 over all tasks, of the seeds each algorithm has on all."""
    estimates = aggregate_metrics({a: m for a, (m, _) in combined.items()}, **boot)
    return {
        a: {**_as_dicts(est), "n_runs": int(combined[a][0].size), "seeds": combined[a][1]}
        for a, est in estimates.items()
    }


def _as_dicts(estimates: dict[str, Estimate]) -> dict[str, dict[str, float]]:
    return {k: v.as_dict() for k, v in estimates.items()}


def _combined_scores(
    runs: pd.DataFrame, tasks: list[str], algorithms: list[str], notes: list[Problem]
) -> Combined:
    """``algorithm -> (scores (n_seeds, n_tasks), seeds)``, over the seeds it has on every task."""
    out = {}
    for algorithm in algorithms:
        mine = runs[runs["algorithm"] == algorithm]
        present = set(mine["task"])
        if present != set(tasks):
            notes.append(
                Problem(
                    f"{COMBINED}/{algorithm}",
                    f"no run on task(s) {sorted(set(tasks) - present)}: left out of {COMBINED}",
                    excluded=False,
                )
            )
            continue
        seed_sets = [set(mine[mine["task"] == t]["seed"]) for t in tasks]
        common = sorted(set.intersection(*seed_sets))
        every = sorted(set.union(*seed_sets))
        if not common:
            notes.append(
                Problem(f"{COMBINED}/{algorithm}", "no seed common to all tasks", excluded=False)
            )
            continue
        if common != every:
            notes.append(
                Problem(
                    f"{COMBINED}/{algorithm}",
                    f"uses seeds {common}, those present on every task; seeds "
                    f"{sorted(set(every) - set(common))} are in the per-task columns only",
                    excluded=False,
                )
            )
        pivot = mine.pivot(index="seed", columns="task", values="score").loc[common, tasks]
        out[algorithm] = (pivot.to_numpy(), [int(s) for s in common])
    return out


def _pairs(
    runs: pd.DataFrame, tasks: list[str], compared: dict[str, tuple[str, str]], combined: Combined
) -> Pairs:
    """The scores of each compared pair (:func:`~collabmarl.report.loading.comparisons`,
    ``c-mappo > mappo``), per task and combined."""
    pairs: Pairs = {}
    for key, (first, second) in compared.items():
        for task in tasks:
            x = runs[(runs["task"] == task) & (runs["algorithm"] == first)]["score"]
            y = runs[(runs["task"] == task) & (runs["algorithm"] == second)]["score"]
            if len(x) and len(y):
                pairs.setdefault(task, {})[key] = (x.to_numpy()[:, None], y.to_numpy()[:, None])
        if first in combined and second in combined:
            pairs.setdefault(COMBINED, {})[key] = (combined[first][0], combined[second][0])
    return pairs


def _improvement(pairs: Pairs, boot: Bootstrap) -> dict[str, dict[str, Any]]:
    """``task or COMBINED -> improvement key -> P(variant > baseline)``."""
    return {
        where: {key: poi.as_dict() for key, poi in probability_of_improvement(p, **boot).items()}
        for where, p in pairs.items()
    }


def _add_improvement(
    table: dict[str, dict[str, dict[str, Any]]],
    improvement: dict[str, dict[str, Any]],
    compared: dict[str, tuple[str, str]],
) -> None:
    """Put each ``P(A > B)`` in A's cell too, in place."""
    # Names may hold " > " themselves: look the pair up instead of splitting the key.
    for where, by_key in improvement.items():
        for key, poi in by_key.items():
            first, second = compared[key]
            table[where][first][f"probability_of_improvement_vs_{second}"] = dict(poi)


def _headline(
    runs: pd.DataFrame, tasks: list[str], algorithms: list[str], settings: dict[str, Any]
) -> dict[str, Any] | None:
    """The best C-variant against the strongest baseline per task, then averaged
    (:func:`~collabmarl.stats.bootstrap.headline_gain`), in raw mean return relative to the
    baseline's, and in normalised score; None unless some task has both kinds of algorithm."""
    treated = [a for a in algorithms if split_algorithm(a)[1] == HEADLINE_VARIANT]
    baselines = [a for a in algorithms if not split_algorithm(a)[1]]
    if not treated or not baselines:
        return None
    present = [set(runs[runs["task"] == t]["algorithm"]) for t in tasks]
    if not any(set(treated) & p and set(baselines) & p for p in present):
        return None
    out: dict[str, Any] = {"treated": treated, "baselines": baselines}
    for name, column, relative in (("relative_return", "return", True),
                                   ("normalised_difference", "score", False)):  # fmt: skip
        values = {
            t: {a: c[column].to_numpy() for a, c in runs[runs["task"] == t].groupby("algorithm")}
            for t in tasks
        }
        gain = headline_gain(values, treated, baselines, relative=relative, **settings)
        out[name] = {
            "overall": gain.overall.as_dict(),
            "per_task": {
                t: {**est.as_dict(), "best_treated": gain.best_treated[t],
                    "strongest_baseline": gain.strongest_baseline[t]}
                for t, est in gain.per_task.items()
            },
        }  # fmt: skip
    return out


def _curves(
    curves: pd.DataFrame,
    runs: pd.DataFrame,
    tasks: list[str],
    algorithms: list[str],
    notes: list[Problem],
    boot: Bootstrap,
) -> dict[str, dict[str, Any]]:
    """IQM normalised return against frames, per task and over all tasks (Figure 4)."""
    pivots = _curve_pivots(curves[curves["run"].isin(set(runs["run"]))], tasks, notes)
    stacks = {
        task: {a: (p.to_numpy()[:, None, :], p.columns.to_numpy()) for a, p in by_alg.items()}
        for task, by_alg in pivots.items()
    }
    stacks[COMBINED] = _combined_curve_stacks(pivots, tasks, algorithms, notes)
    out: dict[str, dict[str, Any]] = {}
    for where, by_alg in stacks.items():
        scores = {a: s for a, (s, _) in by_alg.items()}
        for a, (p, lo, hi) in sample_efficiency(scores, **boot).items():
            out.setdefault(where, {})[a] = _curve_dict(by_alg[a][1], p, lo, hi, len(scores[a]))
    return out


def _curve_pivots(
    curves: pd.DataFrame, tasks: list[str], notes: list[Problem]
) -> dict[str, dict[str, pd.DataFrame]]:
    """``task -> algorithm -> scores (seed x frames)``, at the frames all its runs evaluated."""
    out: dict[str, dict[str, pd.DataFrame]] = {}
    for task in tasks:
        out[task] = {}
        for algorithm, cell in curves[curves["task"] == task].groupby("algorithm"):
            pivot = cell.pivot(index="seed", columns="frames", values="score").dropna(axis=1)
            if pivot.shape[1] == 0:
                notes.append(Problem(f"{task}/{algorithm}", "no evaluation frames shared by all "
                                     "its runs: no learning curve", excluded=False))  # fmt: skip
                continue
            out[task][str(algorithm)] = pivot
    return out


def _combined_curve_stacks(
    pivots: dict[str, dict[str, pd.DataFrame]],
    tasks: list[str],
    algorithms: list[str],
    notes: list[Problem],
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``algorithm -> (scores (seed, task, frames), frames)``, over the seeds and frames its
    curves share on every task."""
    out = {}
    for algorithm in algorithms:
        mine = {t: pivots[t][algorithm] for t in tasks if algorithm in pivots[t]}
        if len(mine) != len(tasks):
            continue
        seeds = sorted(set.intersection(*(set(p.index) for p in mine.values())))
        frames = sorted(set.intersection(*(set(p.columns) for p in mine.values())))
        if not seeds or not frames:
            reason = "tasks share no seed or evaluation frames: no aggregated learning curve"
            notes.append(Problem(f"{COMBINED}/{algorithm}", reason, excluded=False))
            continue
        stack = np.stack([mine[t].loc[seeds, frames].to_numpy() for t in tasks], axis=1)
        out[algorithm] = (stack, np.asarray(frames))
    return out


def _curve_dict(frames: np.ndarray, p: np.ndarray, lo: np.ndarray, hi: np.ndarray, n: int) -> Any:
    return {
        "frames": [int(f) for f in frames],
        "iqm": p.tolist(),
        "ci_low": lo.tolist(),
        "ci_high": hi.tolist(),
        "n_runs": n,
    }


def _profiles(runs: pd.DataFrame, combined: Combined, boot: Bootstrap) -> dict[str, Any]:
    """Performance profiles per task and over all tasks, on one grid of thresholds tau that
    spans [0, 1] and every score."""
    by_where = {
        task: {a: c["score"].to_numpy()[:, None] for a, c in cells.groupby("algorithm")}
        for task, cells in runs.groupby("task")
    }
    by_where[COMBINED] = {a: m for a, (m, _) in combined.items()}
    scores = runs["score"].to_numpy(dtype=float)
    taus = np.linspace(min(0.0, float(scores.min())), max(1.0, float(scores.max())), 101)
    return {
        where: {
            a: {"tau": taus.tolist(), "fraction": p.tolist(), "ci_low": lo.tolist(),
                "ci_high": hi.tolist()}
            for a, (p, lo, hi) in performance_profiles(by_algorithm, taus, **boot).items()
        }
        for where, by_algorithm in by_where.items()
        if by_algorithm
    }  # fmt: skip


def _jsonable(value: Any) -> Any:
    """``value`` with numpy scalars as Python numbers and NaN or infinity as None (null)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _write_json(path: Path, data: dict[str, Any]) -> None:
    path.write_text(json.dumps(_jsonable(data), indent=1, allow_nan=False))


def _write_tables(report: Report) -> None:
    """``tables/<name>.md`` and ``.tex`` of every table of the report."""
    folder = report.out / "tables"
    folder.mkdir(parents=True, exist_ok=True)
    for name, table in tables.report_tables(report).items():
        for suffix, render in ((".md", tables.to_markdown), (".tex", tables.to_latex)):
            (folder / f"{name}{suffix}").write_text(render(table))


def summary(report: Report) -> str:
    """The few lines ``collab report`` prints."""
    m, runs = report.metrics, report.results.runs
    sources = runs["return_source"].value_counts().to_dict()
    lines = [
        f"collab report: {len(runs)} runs, {len(m['tasks'])} task(s) {m['tasks']}, "
        f"{len(m['algorithms'])} algorithm(s) {m['algorithms']}, seeds "
        f"{sorted(int(s) for s in runs['seed'].unique())}",
        f"final score per run: {', '.join(f'{k} x{v}' for k, v in sorted(sources.items()))}",
        f"normalisation: {report.normalisation.describe()}",
        f"bootstrap: {m['settings']['reps']} reps, seed {m['settings']['seed']}, "
        f"{m['settings']['confidence']:.0%} CIs",
    ]
    combined = m["metrics"].get(COMBINED, {})
    for algorithm in m["algorithms"]:
        if algorithm in combined:
            iqm = combined[algorithm]["iqm"]
            lines.append(
                f"  {algorithm:>12}  IQM {iqm['point']:.3f} [{iqm['ci_low']:.3f}, "
                f"{iqm['ci_high']:.3f}]  ({combined[algorithm]['n_runs']} runs, all tasks)"
            )
    for key, est in m["probability_of_improvement"].get(COMBINED, {}).items():
        lines.append(f"  P({key}) = {est['point']:.3f} [{est['ci_low']:.3f}, {est['ci_high']:.3f}]")
    lines += _summary_headline(m.get("headline_gain"))
    lines += _summary_budgets(m.get("budgets"))
    lines += _summary_versions(m["versions"])
    if "label_history" in m:
        n = len(m["label_history"]["runs"])
        lines.append(f"label history: {n} run(s) with a dynamic layout, "
                     "figures/label_history_*.png, in index.html")  # fmt: skip
    lines += _summary_problems(report)
    lines.append(f"wrote {report.out / 'index.html'}, {report.out / 'metrics.json'}, "
                 f"{len(report.files)} files in all")  # fmt: skip
    return "\n".join(lines)


def _summary_budgets(budgets: dict[str, Any] | None) -> list[str]:
    """P(variant > baseline) and the IQM difference over all tasks at each budget, a line per
    budget and pair."""
    if not budgets:
        return []
    lines = [f"at each budget ({len(budgets)}), over all tasks:"]
    for frames in sorted(budgets, key=int):
        found = budgets[frames]
        pairs = found["probability_of_improvement"].get(COMBINED, {})
        differences = found["iqm_difference"].get(COMBINED, {})
        shown = []
        for key, e in pairs.items():
            shown.append(f"P({key}) = {e['point']:.3f} [{e['ci_low']:.3f}, {e['ci_high']:.3f}]")
            if (d := differences.get(key)) is not None:
                shown[-1] += (f", IQM difference {d['point']:+.3f} "
                              f"[{d['ci_low']:+.3f}, {d['ci_high']:+.3f}]")  # fmt: skip
        joined = "; ".join(shown) or "no pair on every task"
        lines.append(f"  {int(frames):>9,} frames, {found['n_runs']} runs: {joined}")
    return lines


def _summary_versions(sets: list[dict[str, Any]]) -> list[str]:
    """What the runs ran on (:func:`~collabmarl.versions.version_sets`): one line, or a
    warning and a line per version set."""
    if len(sets) == 1:
        return [f"versions: {describe_set(sets[0])}"]
    lines = [f"versions: {differ(sets)}:"]
    for found in sets:
        names = found["runs"]
        shown = ", ".join(names[:3]) + (f", ... {len(names) - 3} more" if len(names) > 3 else "")
        lines.append(f"  {len(names)} run(s) ({shown}): {describe_set(found)}")
    return lines


def _summary_headline(headline: dict[str, Any] | None) -> list[str]:
    """The headline gain's two lines, or none."""
    if headline is None:
        return []
    n = len(headline["relative_return"]["per_task"])
    lines = [f"best {HEADLINE_VARIANT}-variant against strongest baseline, mean over {n} task(s) "
             "(docs/paper-notes.md §13):"]  # fmt: skip
    for name, what, percent in (
        ("relative_return", "mean return, (C* - B*) / |B*|", True),
        ("normalised_difference", "normalised score, C* - B*", False),
    ):
        est = headline[name]["overall"]
        low, high = (tables.signed(est[k], percent=percent) for k in ("ci_low", "ci_high"))
        lines.append(f"  {what} = {tables.signed(est['point'], percent=percent)} [{low}, {high}]")
    return lines


def _summary_problems(report: Report) -> list[str]:
    """How many problems, then the first :data:`SUMMARY_PROBLEMS` distinct notes."""
    n, groups = len(report.problems), report.problem_groups
    lines = [f"problems: {n}" + (" (listed in index.html)" if n else "")]
    for g in groups[:SUMMARY_PROBLEMS]:
        lines.append(f"  {'EXCLUDED' if g.excluded else 'note'}: {g.label()}: {g.reason}")
    if len(groups) > SUMMARY_PROBLEMS:
        lines.append(f"  ... and {len(groups) - SUMMARY_PROBLEMS} more")
    return lines
