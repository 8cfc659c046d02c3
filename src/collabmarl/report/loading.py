"""Read many BenchMARL run folders into one tidy table, listing every run that could not be used.

A run folder (BenchMARL's layout, also what ``collab train`` writes) holds ``config.pkl``, the
marl-eval json ``RUN/RUN.json``, the csv scalars ``RUN/RUN/scalars/*.csv`` and, after
``collab evaluate``, ``RUN/collab_eval.json``. Nothing here raises on a damaged run: each one is
listed as a :class:`Problem` that names the folder and the reason.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from collabmarl.errors import CollabError
from collabmarl.labeling.config import CoalitionConfig, coalition_groups
from collabmarl.report.evaluate import EVAL_FILE, checkpoint_fingerprint
from collabmarl.runs import RUN_CONFIG, checkpoints, find_runs, read_scalar

__all__ = [
    "FALLBACKS",
    "TIMERS",
    "Problem",
    "Results",
    "load_results",
    "split_algorithm",
]

FALLBACKS = ("last", "absolute")
"""Final score of a run without ``collab_eval.json``: ``last``, the mean return of its last
evaluation step (the final policy), or ``absolute``, BenchMARL's ``absolute_metrics`` (the best
single evaluation episode ever seen, an optimistic bias, ERRATA item 12)."""

TIMERS = ("collection_time", "training_time", "evaluation_time", "iteration_time")
"""BenchMARL's ``timers_*`` csv scalars, in seconds."""

VARIANT_ORDER = ("", "c", "a", "ca", "id", "ida")

MAX_NAME = 200
"""Longest task or algorithm name read from a marl-eval json, in characters."""


@dataclass(frozen=True)
class Problem:
    """A run (or a cell of runs) that the report could not use in full."""

    where: str
    """The run folder, or ``task/algorithm`` for a cell."""
    reason: str
    """What is wrong, and what was left out because of it."""
    excluded: bool
    """True: the run is left out of the report; False: kept, with the part named left out."""


@dataclass
class Results:
    """Everything read from the run folders.

    ``runs`` has one row per usable run: ``run, task, algorithm, base, variant, label,
    aggregate, seed, frames, return, return_source, n_episodes, last_eval_return,
    absolute_return, n_iterations`` and the mean seconds per iteration of each timer in
    :data:`TIMERS` (evaluation time is spread over all iterations, since BenchMARL evaluates
    only every ``evaluation_interval`` frames). ``curves`` has one row per run and evaluation
    step: ``run, task, algorithm, seed, frames, return, n_episodes``.
    """

    runs: pd.DataFrame
    curves: pd.DataFrame
    problems: list[Problem] = field(default_factory=list)

    @property
    def tasks(self) -> list[str]:
        return sorted(self.runs["task"].unique().tolist())

    @property
    def algorithms(self) -> list[str]:
        return algorithm_order(self.runs["algorithm"].unique().tolist())


def split_algorithm(name: str) -> tuple[str, str]:
    """``(base, variant)`` of an algorithm name as ``collab train`` writes it.

    >>> split_algorithm("c-mappo")
    ('mappo', 'c')
    >>> split_algorithm("qmix")
    ('qmix', '')
    """
    variant, sep, base = name.rpartition("-")
    return (base, variant) if sep else (name, "")


def algorithm_order(names: Iterable[str]) -> list[str]:
    """Each base algorithm followed by its variants, in the order none, c, a, ca, id, others.

    >>> algorithm_order(["c-mappo", "qmix", "mappo", "a-mappo"])
    ['mappo', 'c-mappo', 'a-mappo', 'qmix']
    """

    def key(name: str) -> tuple[str, int, str]:
        base, variant = split_algorithm(name)
        rank = VARIANT_ORDER.index(variant) if variant in VARIANT_ORDER else len(VARIANT_ORDER)
        return base, rank, variant

    return sorted(set(names), key=key)


def load_results(folders: Sequence[str | Path], *, fallback: str = "last") -> Results:
    """Read every run folder under ``folders`` (searched recursively) into :class:`Results`.

    Args:
        folders: run folders, or folders holding many runs (a sweep's output).
        fallback: final score of a run that has no valid ``collab_eval.json``; one of
            :data:`FALLBACKS`.

    Raises:
        CollabError: if a folder does not exist, ``fallback`` is unknown, or no run is found.
    """
    if fallback not in FALLBACKS:
        raise CollabError(f"fallback={fallback!r} is unknown; use one of {list(FALLBACKS)}.")
    runs: list[Path] = []
    for folder in folders:
        path = Path(folder)
        if not path.is_dir():
            raise CollabError(f"run folder {str(folder)!r} does not exist or is not a folder.")
        runs.extend(find_runs(path))
    if not runs:
        names = ", ".join(str(f) for f in folders)
        raise CollabError(
            f"no run folder (a folder holding config.pkl) under {names}; pass folders made by "
            "collab train, collab benchmark or BenchMARL."
        )
    problems: list[Problem] = []
    rows: list[dict[str, Any]] = []
    curves: list[pd.DataFrame] = []
    seen: dict[tuple[str, str, int], str] = {}
    for run in sorted(set(runs)):
        try:
            row, curve, notes = _read_run(run, fallback)
        except _RunError as err:
            problems.append(Problem(str(run), str(err), excluded=True))
            continue
        ident = (row["task"], row["algorithm"], row["seed"])
        if ident in seen:
            problems.append(
                Problem(str(run), f"duplicate of {seen[ident]} (same task, algorithm, seed)", True)
            )
            continue
        seen[ident] = str(run)
        problems.extend(Problem(str(run), note, excluded=False) for note in notes)
        rows.append(row)
        curves.append(curve)
    if not rows:
        table = pd.DataFrame(columns=_RUN_COLUMNS)
        curve_table = pd.DataFrame(columns=_CURVE_COLUMNS)
    else:
        table = pd.DataFrame(rows, columns=_RUN_COLUMNS)
        curve_table = pd.concat(curves, ignore_index=True)
        problems.extend(_missing_seeds(table))
    return Results(table, curve_table, problems)


_RUN_COLUMNS = [
    "run", "task", "algorithm", "base", "variant", "label", "aggregate", "seed", "frames",
    "return", "return_source", "n_episodes", "last_eval_return", "absolute_return",
    "n_iterations", *TIMERS,
]  # fmt: skip
_CURVE_COLUMNS = ["run", "task", "algorithm", "seed", "frames", "return", "n_episodes"]


class _RunError(Exception):
    """A run that cannot be used; the message is the reason."""


def _read_run(run: Path, fallback: str) -> tuple[dict[str, Any], pd.DataFrame, list[str]]:
    task, algorithm, seed, steps, absolute, notes = _read_marl_eval(run)
    base, variant = split_algorithm(algorithm)
    label, aggregate = _coalition_flags(run, variant)

    frames = np.array([s["step_count"] for s in steps], dtype=np.int64)
    returns = [np.asarray(s["return"], dtype=float) for s in steps]
    curve = pd.DataFrame(
        {
            "run": str(run),
            "task": task,
            "algorithm": algorithm,
            "seed": seed,
            "frames": frames,
            "return": [float(r.mean()) for r in returns],
            "n_episodes": [len(r) for r in returns],
        }
    )
    expected = _expected_last_eval(run, base)
    if expected is None:
        notes.append(
            f"no readable {RUN_CONFIG} (not made by collab train?): whether the run is complete "
            "was not checked"
        )
    elif frames[-1] < expected:
        raise _RunError(
            f"partial: its last evaluation is at {frames[-1]} frames of the {expected} its config "
            "asks for (still running, or stopped early)"
        )

    last = float(returns[-1].mean())
    row: dict[str, Any] = {
        "run": str(run), "task": task, "algorithm": algorithm, "base": base,
        "variant": variant, "label": label, "aggregate": aggregate, "seed": seed,
        "frames": int(frames[-1]), "last_eval_return": last, "absolute_return": absolute,
    }  # fmt: skip
    evaluation, note = _read_collab_eval(run)
    if note:
        notes.append(note)
    if evaluation is not None:
        row.update(
            {
                "return": float(np.mean(evaluation["returns"])),
                "return_source": EVAL_FILE,
                "n_episodes": len(evaluation["returns"]),
            }
        )
    elif fallback == "absolute":
        if absolute is None:
            raise _RunError("its marl-eval json has no absolute_metrics.return (fallback=absolute)")
        row.update({"return": absolute, "return_source": "absolute_metrics", "n_episodes": 1})
    else:
        row.update({"return": last, "return_source": "last_eval", "n_episodes": len(returns[-1])})
    timers, timer_notes = _read_timers(run)
    notes.extend(timer_notes)
    row.update(timers)
    return row, curve, notes


def _read_marl_eval(
    run: Path,
) -> tuple[str, str, int, list[dict[str, Any]], float | None, list[str]]:
    """``task, algorithm, seed, steps (by frames), best return, notes`` from ``RUN/RUN.json``.

    Every value is checked before use: a damaged file raises :class:`_RunError` naming it.
    """
    path = run / f"{run.name}.json"
    if not path.is_file():
        others = [p for p in run.glob("*.json") if p.name != EVAL_FILE and p.is_file()]
        if len(others) != 1:
            raise _RunError(f"missing marl-eval json {path.name}")
        path = others[0]
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as err:
        raise _RunError(f"corrupt marl-eval json {path.name}: not UTF-8 text ({err})") from None
    except (OSError, ValueError, RecursionError) as err:  # ValueError: JSONDecodeError, digits
        reason = "nested too deeply" if isinstance(err, RecursionError) else str(err)
        raise _RunError(f"corrupt marl-eval json {path.name} (truncated?): {reason}") from None
    where = f"marl-eval json {path.name}"
    try:
        ((_env, tasks),) = data.items()
        ((task, algorithms),) = tasks.items()
        ((algorithm, seeds),) = algorithms.items()
        ((seed_key, run_data),) = seeds.items()
        items = list(run_data.items())
    except (AttributeError, TypeError, ValueError) as err:
        raise _RunError(f"{where} is not one env/task/algorithm/seed_N run ({err})") from None
    match = re.fullmatch(r"seed_(-?[0-9]{1,18})", seed_key)
    if match is None:
        raise _RunError(f"{where}: seed key {_short(seed_key)} is not seed_N with N an integer")
    for kind, name in (("task", task), ("algorithm", algorithm)):
        if not name.strip() or len(name) > MAX_NAME or name == "COMBINED":
            raise _RunError(
                f"{where}: {kind} name {_short(name)} must be 1 to {MAX_NAME} characters and "
                "not COMBINED (the report's all-task column)"
            )
    steps: list[dict[str, Any]] = []
    seen: dict[int, str] = {}
    for key, value in items:
        if not key.startswith("step_"):
            continue
        if not isinstance(value, dict):
            raise _RunError(f"{where}: {_short(key)} is a {type(value).__name__}, not a mapping")
        returns = value.get("return")
        if returns is None or returns == []:
            continue  # a step that logged no episode
        frames = value.get("step_count")
        if isinstance(frames, bool) or not isinstance(frames, int) or not 0 <= frames < 2**62:
            raise _RunError(
                f"{where}: {_short(key)} has step_count={_short(frames)}; it must be a whole "
                "number of frames >= 0"
            )
        if frames in seen:
            raise _RunError(
                f"{where}: {_short(key)} and {_short(seen[frames])} are both at {frames} frames"
            )
        seen[frames] = key
        if not _finite_numbers(returns):
            raise _RunError(
                f"{where}: {_short(key)} has return={_short(returns)}; it must be a list of "
                "finite numbers, one per episode"
            )
        steps.append({"step_count": frames, "return": [float(r) for r in returns]})
    if not steps:
        raise _RunError(f"{where} holds no evaluation step yet")
    steps.sort(key=lambda s: s["step_count"])
    notes: list[str] = []
    absolute = run_data.get("absolute_metrics")
    best_list = absolute.get("return") if isinstance(absolute, dict) else None
    best = None
    if best_list is not None and best_list != []:
        if _finite_numbers(best_list):
            best = float(best_list[0])
        else:
            notes.append(
                f"{where}: absolute_metrics.return={_short(best_list)} is not a list of finite "
                "numbers; left out (absolute_return)"
            )
    return task, algorithm, int(match.group(1)), steps, best, notes


def _finite_numbers(values: Any) -> bool:
    """Whether ``values`` is a non-empty list of finite numbers (not bools) with a finite mean."""
    if not isinstance(values, list) or not values:
        return False
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return False
    try:
        array = np.asarray(values, dtype=float)
    except OverflowError:
        return False
    with np.errstate(over="ignore"):
        return bool(np.isfinite(array).all() and np.isfinite(array.mean()))


def _short(value: Any) -> str:
    """``repr(value)``, cut to 60 characters for messages."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _coalition_flags(run: Path, variant: str) -> tuple[bool | None, bool | None]:
    """Whether the run appended the label and the coalition mean (Table 2's Lbl. and Aggr.)."""
    config = run / RUN_CONFIG
    if config.is_file():
        try:
            loaded = yaml.safe_load(config.read_bytes().decode("utf-8"))
        except (OSError, ValueError, RecursionError, yaml.YAMLError):  # ValueError: not UTF-8
            loaded = None
        coalition = (loaded.get("coalition") or {}) if isinstance(loaded, dict) else None
        if isinstance(coalition, dict):
            layout = str(coalition.get("layout", "auto"))
            on = layout != "none"
            return on and bool(coalition.get("label")), on and bool(coalition.get("aggregate"))
    group = variant or "none"  # without the file: the group the name prefix stands for
    if group not in coalition_groups():
        return None, None
    coalition = CoalitionConfig.from_group(group)
    return coalition.enabled and coalition.label, coalition.enabled and coalition.aggregate


def _expected_last_eval(run: Path, base: str) -> int | None:
    """Frames of the last evaluation the run's config asks for, read from its
    ``collab_config.yaml`` (never from ``config.pkl``: a report runs no pickle); None when the
    run has no readable one."""
    from benchmarl.algorithms import algorithm_config_registry
    from benchmarl.experiment import ExperimentConfig

    try:
        data = yaml.safe_load((run / RUN_CONFIG).read_text())
        experiment = ExperimentConfig(**data["experiment"])
        algorithm = str((data.get("choices") or {}).get("algorithm", base))
        on_policy = bool(algorithm_config_registry[algorithm].on_policy())
        total = experiment.get_max_n_iters(on_policy) * experiment.collected_frames_per_batch(
            on_policy
        )
        interval = int(experiment.evaluation_interval)
        return int(total // interval * interval)
    except Exception:  # noqa: BLE001 - any unreadable config only disables the partial check
        return None


def _read_collab_eval(run: Path) -> tuple[dict[str, Any] | None, str | None]:
    """The run's ``collab_eval.json`` if it is valid and of the newest checkpoint."""
    path = run / EVAL_FILE
    if not path.is_file():
        return None, None
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
        if not isinstance(data.get("checkpoint"), str):
            raise TypeError(f"checkpoint={_short(data.get('checkpoint'))} is not a path")
        checkpoint = run / data["checkpoint"]
        if not _finite_numbers(data.get("returns")):
            raise ValueError(f"returns={_short(data.get('returns'))} is not a list of numbers")
    except (OSError, AttributeError, TypeError, ValueError, RecursionError) as err:
        reason = "nested too deeply" if isinstance(err, RecursionError) else err
        return None, f"{EVAL_FILE} is unreadable ({reason}); used the json's evaluation instead"
    newest = next(iter(checkpoints(run)), None)
    if newest is None and not checkpoint.is_file():
        # A copy of the run without its checkpoints (e.g. results committed as data): nothing
        # to check the evaluation against, so it is taken as recorded, and the report says so.
        return data, (
            f"{EVAL_FILE} taken as recorded: this copy of the run has no checkpoints to check "
            f"it against ({data['checkpoint']})"
        )
    if newest is None or newest != checkpoint or not checkpoint.is_file():
        return None, (
            f"{EVAL_FILE} evaluated {data['checkpoint']}, not the newest checkpoint; rerun "
            "collab evaluate (used the json's evaluation instead)"
        )
    if data.get("checkpoint_sha256") != checkpoint_fingerprint(checkpoint):
        return None, (
            f"{EVAL_FILE} was made from another file named {data['checkpoint']}; rerun "
            "collab evaluate (used the json's evaluation instead)"
        )
    return data, None


def _read_timers(run: Path) -> tuple[dict[str, float], list[str]]:
    values: dict[str, float] = dict.fromkeys(TIMERS, float("nan"))
    values["n_iterations"] = float("nan")
    notes: list[str] = []
    series: dict[str, np.ndarray] = {}
    for name in TIMERS:
        if not (run / run.name / "scalars" / f"timers_{name}.csv").is_file():
            notes.append(f"missing scalars/timers_{name}.csv: left out of the time statistics")
            continue
        try:
            _, series[name] = read_scalar(run, f"timers_{name}")
        except CollabError as err:
            notes.append(f"corrupt scalars/timers_{name}.csv ({err}): left out of the time stats")
            continue
        if not (np.isfinite(series[name]).all() and (series[name] >= 0).all()):
            notes.append(
                f"corrupt scalars/timers_{name}.csv (a time that is negative or not finite): "
                "left out of the time stats"
            )
    if notes:
        return values, notes
    n_iter = len(series["iteration_time"])
    if n_iter == 0:
        return values, ["timers_iteration_time.csv is empty: left out of the time statistics"]
    empty = [n for n in ("collection_time", "training_time") if len(series[n]) == 0]
    if empty:
        return values, [f"timers_{empty[0]}.csv is empty: left out of the time statistics"]
    values["n_iterations"] = float(n_iter)
    for name in ("collection_time", "training_time", "iteration_time"):
        values[name] = float(np.mean(series[name]))
    values["evaluation_time"] = float(np.sum(series["evaluation_time"]) / n_iter)
    return values, notes


def _missing_seeds(table: pd.DataFrame) -> list[Problem]:
    """Cells (task, algorithm) that lack a seed present elsewhere in the report."""
    every = set(table["seed"].tolist())
    problems = []
    for (task, algorithm), cell in table.groupby(["task", "algorithm"], sort=True):
        missing = sorted(every - set(cell["seed"].tolist()))
        if missing:
            problems.append(
                Problem(
                    f"{task}/{algorithm}",
                    f"seed {', '.join(map(str, missing))} missing (present in other cells); "
                    f"this cell has {len(cell)} run(s)",
                    excluded=False,
                )
            )
    return problems
