"""``make_report``: runs in, tables, figures, ``index.html`` and ``metrics.json`` out."""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from tqdm import tqdm

from collabmarl.errors import CollabError
from collabmarl.report import figures, html_page, tables
from collabmarl.report.loading import TIMERS, Problem, Results, load_results, split_algorithm
from collabmarl.stats.metrics import (
    Estimate,
    aggregate_metrics,
    interval_estimates,
    performance_profiles,
    probability_of_improvement,
    sample_efficiency,
)
from collabmarl.stats.normalise import MODES, Normalisation, minmax_bounds, read_bounds
from collabmarl.runs import check_writable

__all__ = ["COMBINED", "Report", "make_report", "compute"]

COMBINED = "COMBINED"


@dataclass
class Report:
    """What :func:`make_report` computed and wrote."""

    out: Path
    results: Results
    normalisation: Normalisation
    metrics: dict[str, Any]
    files: list[Path] = field(default_factory=list)
    summary: str = ""

    @property
    def problems(self) -> list[Problem]:
        """Damaged runs and incomplete cells, loading's and the statistics' together."""
        return [Problem(**p) for p in self.metrics["problems"]]


def make_report(
    folders: Sequence[str | Path],
    out: str | Path,
    *,
    normalisation: str = "minmax",
    bounds: str | Path | None = None,
    reps: int = 2000,
    seed: int = 0,
    confidence: float = 0.95,
    fallback: str = "last",
    progress: bool = True,
) -> Report:
    """Build the full report of the runs under ``folders`` into ``out``.

    Args:
        folders: run folders or folders of runs (searched recursively).
        out: output folder; created if needed, files in it are overwritten.
        normalisation: ``minmax`` (per task, over every run in the report) or ``fixed``.
        bounds: YAML file of per-task bounds, required by ``fixed`` and used only by it.
        reps: bootstrap replications per estimate.
        seed: seed of every bootstrap (the same seed gives the same numbers).
        confidence: CI coverage.
        fallback: final score of runs without ``collab_eval.json`` (``last`` or ``absolute``).
        progress: show a progress bar for the bootstrap work, on stderr.

    Raises:
        CollabError: on a bad setting, or when no run can be used (the problems are listed).
    """
    if normalisation not in MODES:
        raise CollabError(f"--normalise {normalisation!r} is unknown; use one of {list(MODES)}.")
    if normalisation == "fixed" and bounds is None:
        raise CollabError("--normalise fixed needs --bounds FILE.yaml with each task's low/high.")
    if normalisation == "minmax" and bounds is not None:
        raise CollabError("--bounds is only used with --normalise fixed; drop it or add that.")
    check_writable(out, "--out")
    results = load_results(folders, fallback=fallback)
    if results.runs.empty:
        listed = "; ".join(f"{p.where}: {p.reason}" for p in results.problems)
        raise CollabError(f"no usable run among {len(results.problems)} found: {listed}")
    norm = (
        minmax_bounds(results.runs, results.curves)
        if normalisation == "minmax"
        else read_bounds(bounds, results.tasks)  # type: ignore[arg-type]
    )
    metrics = compute(results, norm, reps=reps, seed=seed, confidence=confidence, progress=progress)
    metrics["settings"]["fallback"] = fallback
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    report = Report(out, results, norm, metrics)
    report.files += _write_tables(report)
    report.files += figures.write_all(report.metrics, results, out / "figures")
    report.files.append(_write_json(out / "metrics.json", metrics))
    report.files.append(html_page.write(report))
    report.summary = summary(report)
    return report


def compute(
    results: Results,
    norm: Normalisation,
    *,
    reps: int,
    seed: int,
    confidence: float,
    progress: bool = False,
) -> dict[str, Any]:
    """Every number of the report, as the dictionary that becomes ``metrics.json``."""
    runs = results.runs.copy()
    runs["score"] = [norm.apply(t, r) for t, r in zip(runs["task"], runs["return"], strict=True)]
    curves = results.curves.copy()
    curves["score"] = [
        norm.apply(t, r) for t, r in zip(curves["task"], curves["return"], strict=True)
    ]
    tasks, algorithms = results.tasks, results.algorithms
    notes: list[Problem] = []
    combined = _combined_scores(runs, tasks, algorithms, notes)
    pairs = _pairs(runs, tasks, algorithms, combined)
    per_task = runs.groupby("task")["algorithm"].nunique().sum()
    n_jobs = 5 * per_task + 3 * len(combined) + sum(len(p) for p in pairs.values())
    bar = tqdm(total=int(n_jobs), desc="bootstrap", disable=not progress, file=sys.stderr)
    settings: dict[str, Any] = {"reps": reps, "seed": seed, "confidence": confidence}

    def tick() -> None:
        bar.update(1)

    table: dict[str, dict[str, dict[str, Any]]] = {t: {} for t in [*tasks, COMBINED]}
    for task in tasks:
        cells = {a: c for a, c in runs[runs["task"] == task].groupby("algorithm")}
        score = {a: c["score"].to_numpy()[:, None] for a, c in cells.items()}
        for a, est in aggregate_metrics(score, **settings, tick=tick).items():
            table[task][a] = {k: v.as_dict() for k, v in est.items()}
            table[task][a]["n_runs"] = len(cells[a])
            table[task][a]["seeds"] = sorted(int(s) for s in cells[a]["seed"])
        raw = {a: c["return"].to_numpy()[:, None] for a, c in cells.items()}
        for a, (p, ci) in interval_estimates(
            raw, lambda s: np.array([s.mean()]), **settings, tick=tick
        ).items():
            table[task][a]["mean_return"] = Estimate(p[0], ci[0, 0], ci[1, 0]).as_dict()
        timed = {
            a: c[list(TIMERS)].dropna().to_numpy()
            for a, c in cells.items()
            if not c[list(TIMERS)].dropna().empty
        }
        for a, (p, ci) in interval_estimates(
            timed, lambda s: s.mean(axis=0), **settings, tick=tick
        ).items():
            for i, name in enumerate(TIMERS):
                table[task][a][name] = Estimate(p[i], ci[0, i], ci[1, i]).as_dict()
            table[task][a]["n_timed_runs"] = len(timed[a])
    for a, est in aggregate_metrics(
        {a: m for a, (m, _) in combined.items()}, **settings, tick=tick
    ).items():
        table[COMBINED][a] = {k: v.as_dict() for k, v in est.items()}
        table[COMBINED][a]["n_runs"] = int(combined[a][0].size)
        table[COMBINED][a]["seeds"] = combined[a][1]
    improvement: dict[str, dict[str, Any]] = {}
    # Names may hold " > " themselves: look the pair up instead of splitting the key.
    pair_names = {f"{a} > {split_algorithm(a)[0]}": (a, split_algorithm(a)[0]) for a in algorithms}
    for where, where_pairs in pairs.items():
        for key, poi in probability_of_improvement(where_pairs, **settings, tick=tick).items():
            variant, baseline = pair_names[key]
            improvement.setdefault(where, {})[key] = poi.as_dict()
            table[where][variant][f"probability_of_improvement_vs_{baseline}"] = poi.as_dict()
    curve = _curves(curves, runs, tasks, algorithms, notes, settings, tick)
    profile_scores = {
        task: {a: c["score"].to_numpy()[:, None] for a, c in cells.groupby("algorithm")}
        for task, cells in runs.groupby("task")
    }
    profile_scores[COMBINED] = {a: m for a, (m, _) in combined.items()}
    scores = runs["score"].to_numpy(dtype=float)
    taus = np.linspace(min(0.0, float(scores.min())), max(1.0, float(scores.max())), 101)
    profiles = {
        where: {
            a: {"tau": taus.tolist(), "fraction": p.tolist(), "ci_low": lo.tolist(),
                "ci_high": hi.tolist()}
            for a, (p, lo, hi) in performance_profiles(
                by_algorithm, taus, **settings, tick=tick
            ).items()
        }
        for where, by_algorithm in profile_scores.items()
        if by_algorithm
    }  # fmt: skip
    bar.close()
    return {
        "settings": {
            **settings,
            "bootstrap": "stratified (rliable 1.2), percentile CIs, one seed per entry",
            "normalisation": {
                "mode": norm.mode,
                "source": norm.source,
                "bounds": {t: list(b) for t, b in norm.bounds.items()},
            },
        },
        "tasks": tasks,
        "algorithms": algorithms,
        "metrics": table,
        "probability_of_improvement": improvement,
        "performance_profiles": profiles,
        "sample_efficiency": curve,
        "runs": _jsonable(runs.to_dict(orient="records")),
        "problems": [p.__dict__ for p in [*results.problems, *notes]],
    }


def _combined_scores(
    runs: pd.DataFrame, tasks: list[str], algorithms: list[str], notes: list[Problem]
) -> dict[str, tuple[np.ndarray, list[int]]]:
    """``algorithm -> (scores (n_seeds, n_tasks), seeds)``, over the seeds it has on every task."""
    out = {}
    for algorithm in algorithms:
        mine = runs[runs["algorithm"] == algorithm]
        present = set(mine["task"])
        if present != set(tasks):
            notes.append(
                Problem(
                    f"{COMBINED}/{algorithm}",
                    f"no run on task(s) {sorted(set(tasks) - present)}: left out of COMBINED",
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
    runs: pd.DataFrame,
    tasks: list[str],
    algorithms: list[str],
    combined: dict[str, tuple[np.ndarray, list[int]]],
) -> dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """Each labeled variant against its baseline (``c-mappo > mappo``), per task and combined."""
    pairs: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]] = {}
    for algorithm in algorithms:
        base, variant = split_algorithm(algorithm)
        if not variant or base not in algorithms:
            continue
        key = f"{algorithm} > {base}"
        for task in tasks:
            x = runs[(runs["task"] == task) & (runs["algorithm"] == algorithm)]["score"]
            y = runs[(runs["task"] == task) & (runs["algorithm"] == base)]["score"]
            if len(x) and len(y):
                pairs.setdefault(task, {})[key] = (x.to_numpy()[:, None], y.to_numpy()[:, None])
        if algorithm in combined and base in combined:
            pairs.setdefault(COMBINED, {})[key] = (combined[algorithm][0], combined[base][0])
    return pairs


def _curves(
    curves: pd.DataFrame,
    runs: pd.DataFrame,
    tasks: list[str],
    algorithms: list[str],
    notes: list[Problem],
    settings: dict[str, Any],
    tick: Any,
) -> dict[str, dict[str, Any]]:
    """IQM normalised return against frames, per task and over all tasks (Figure 4)."""
    used = curves[curves["run"].isin(set(runs["run"]))]
    out: dict[str, dict[str, Any]] = {}
    by_algorithm: dict[str, dict[str, pd.DataFrame]] = {}
    for task in tasks:
        score_dict, grids = {}, {}
        for algorithm, cell in used[used["task"] == task].groupby("algorithm"):
            pivot = cell.pivot(index="seed", columns="frames", values="score").dropna(axis=1)
            if pivot.shape[1] == 0:
                notes.append(Problem(f"{task}/{algorithm}", "no evaluation frames shared by all "
                                     "its runs: no learning curve", excluded=False))  # fmt: skip
                continue
            score_dict[algorithm] = pivot.to_numpy()[:, None, :]
            grids[algorithm] = pivot.columns.to_numpy()
            by_algorithm.setdefault(str(algorithm), {})[task] = pivot
        for a, (p, lo, hi) in sample_efficiency(score_dict, **settings, tick=tick).items():
            out.setdefault(task, {})[a] = _curve_dict(grids[a], p, lo, hi, len(score_dict[a]))
    score_dict, grids = {}, {}
    for algorithm in algorithms:
        pivots = by_algorithm.get(algorithm, {})
        if set(pivots) != set(tasks):
            continue
        seeds = sorted(set.intersection(*(set(p.index) for p in pivots.values())))
        frames = sorted(set.intersection(*(set(p.columns) for p in pivots.values())))
        if not seeds or not frames:
            reason = "tasks share no seed or evaluation frames: no aggregated learning curve"
            notes.append(Problem(f"{COMBINED}/{algorithm}", reason, excluded=False))
            continue
        stack = np.stack([pivots[t].loc[seeds, frames].to_numpy() for t in tasks], axis=1)
        score_dict[algorithm], grids[algorithm] = stack, np.asarray(frames)
    for a, (p, lo, hi) in sample_efficiency(score_dict, **settings, tick=tick).items():
        out.setdefault(COMBINED, {})[a] = _curve_dict(grids[a], p, lo, hi, len(score_dict[a]))
    return out


def _curve_dict(frames: np.ndarray, p: np.ndarray, lo: np.ndarray, hi: np.ndarray, n: int) -> Any:
    return {
        "frames": [int(f) for f in frames],
        "iqm": p.tolist(),
        "ci_low": lo.tolist(),
        "ci_high": hi.tolist(),
        "n_runs": n,
    }


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _write_json(path: Path, data: dict[str, Any]) -> Path:
    path.write_text(json.dumps(_jsonable(data), indent=1, allow_nan=False))
    return path


def build_tables(report: Report) -> dict[str, tables.Table]:
    """Tables 1 and 2 of the report."""
    m = report.metrics
    estimates = {
        col: {
            a: {k: Estimate(v["point"], v["ci_low"], v["ci_high"])
                for k, v in cell.items() if isinstance(v, dict)}
            for a, cell in per_alg.items()
        }
        for col, per_alg in m["metrics"].items()
    }  # fmt: skip
    runs = report.results.runs
    flags = {
        a: (_flag(c["label"]), _flag(c["aggregate"]))
        for a, c in runs.groupby("algorithm").first().iterrows()
    }
    t1 = tables.table1(
        estimates,
        m["algorithms"],
        [*m["tasks"], COMBINED],
        normalisation=report.normalisation.mode,
        confidence=m["settings"]["confidence"],
    )
    t2 = tables.table2(
        estimates, flags, m["algorithms"], m["tasks"], confidence=m["settings"]["confidence"]
    )
    return {"table1": t1, "table2": t2}


def _flag(value: Any) -> bool | None:
    return (
        None if value is None or (isinstance(value, float) and math.isnan(value)) else bool(value)
    )


def _write_tables(report: Report) -> list[Path]:
    folder = report.out / "tables"
    folder.mkdir(parents=True, exist_ok=True)
    files = []
    for name, table in build_tables(report).items():
        for suffix, render in ((".md", tables.to_markdown), (".tex", tables.to_latex)):
            path = folder / f"{name}{suffix}"
            path.write_text(render(table))
            files.append(path)
    return files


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
    problems = report.problems
    lines.append(f"problems: {len(problems)}" + (" (listed in index.html)" if problems else ""))
    for p in problems[:10]:
        lines.append(f"  {'EXCLUDED' if p.excluded else 'note'}: {p.where}: {p.reason}")
    if len(problems) > 10:
        lines.append(f"  ... and {len(problems) - 10} more")
    lines.append(f"wrote {report.out / 'index.html'}, {report.out / 'metrics.json'}, "
                 f"{len(report.files)} files in all")  # fmt: skip
    return "\n".join(lines)
