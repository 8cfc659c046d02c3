"""Read many BenchMARL run folders into one tidy table, listing every run that could not be used.

A run folder (BenchMARL's layout, also what ``collab train`` writes) holds ``config.pkl``, the
marl-eval json ``RUN/RUN.json``, the csv scalars ``RUN/RUN/scalars/*.csv``, after
``collab evaluate`` ``RUN/collab_eval.json`` and, with a dynamic layout, the label history
``RUN/coalitions.jsonl``. Nothing here raises on a damaged run: each one is listed as a
:class:`Problem` that names the folder and the reason.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from collabmarl.errors import CollabError
from collabmarl.labeling.config import CoalitionConfig, coalition_groups
from collabmarl.labeling.history import LabelUpdate, read_history
from collabmarl.runs import (
    COALITIONS_FILE,
    EVAL_FILE,
    RUN_CONFIG,
    MarlEval,
    checkpoint_fingerprint,
    checkpoints,
    describe_json_error,
    find_runs,
    marl_eval_entries,
    read_marl_eval,
    read_scalar,
)
from collabmarl.versions import NOT_RECORDED, read_versions
from collabmarl.versions import describe as describe_versions

__all__ = [
    "COMBINED",
    "FALLBACKS",
    "TIMERS",
    "Problem",
    "Results",
    "RunLabels",
    "budget_tasks",
    "comparisons",
    "improvement_key",
    "from_relative",
    "load_results",
    "relative_name",
    "scores_at",
    "split_algorithm",
]

COMBINED = "COMBINED"
"""The report's all-task column, a name that no task or algorithm may have."""

FALLBACKS = ("last", "absolute")
"""Final score of a run without ``collab_eval.json``: ``last``, the mean return of its last
evaluation step (the final policy), or ``absolute``, the mean of its ``absolute_metrics``
returns, as marl-eval scores a run (BenchMARL writes one value there, the best single
evaluation episode ever seen, an optimistic bias, ``docs/paper-notes.md`` §12)."""

TIMERS = ("collection_time", "training_time", "evaluation_time", "iteration_time")
"""BenchMARL's ``timers_*`` csv scalars, in seconds."""

VARIANT_ORDER = (
    "",
    "c",
    "a",
    "ca",
    "id",
    "ida",
    "se",
    "shuffle",
    "sea",
    "shufflea",
    "ase",
    "ashuffle",
)
"""Variant prefixes (:attr:`~collabmarl.labeling.CoalitionConfig.variant`) in table order: the
static ones, then the dynamic layouts (``se``, its control ``shuffle``, with aggregation)."""

MAX_NAME = 200
"""Longest task or algorithm name read from a marl-eval json, in characters."""

MAX_LIST_DEPTH = 4
"""Deepest nesting of lists in a metric of a marl-eval json: a list per episode is one, a list
per episode of lists per agent two."""


@dataclass(frozen=True)
class Problem:
    """A run (or a cell of runs) that the report could not use in full."""

    where: str
    """The run folder, or ``task/algorithm`` for a cell."""
    reason: str
    """What is wrong, and what was left out because of it."""
    excluded: bool
    """True: the run is left out of the report; False: kept, with the part named left out."""


@dataclass(frozen=True)
class RunLabels:
    """The label history of one run (``coalitions.jsonl``, :func:`~collabmarl.labeling.history.
    read_history`), with the task it ran on."""

    task_name: str
    """``environment/task`` as the marl-eval json names them, e.g. ``vmas/balance``: the name
    of the task's default layout (``conf/task_coalitions.yaml``)."""
    updates: list[LabelUpdate]


@dataclass
class Results:
    """Everything read from the run folders.

    ``runs`` has one row per usable run: ``run, task, algorithm, base, variant, label,
    aggregate, seed, frames, return, return_source, n_episodes, last_eval_return,
    absolute_return, n_iterations`` and the mean seconds per iteration of each timer in
    :data:`TIMERS` (evaluation time is spread over all iterations, since BenchMARL evaluates
    only every ``evaluation_interval`` frames). ``curves`` has one row per run and evaluation
    step: ``run, task, algorithm, seed, frames, return, n_episodes``. ``ranges`` has one row
    per usable run: ``run, task, low, high``, the least and the greatest value of every
    episode it holds (every evaluation step's returns, the ``absolute_metrics`` returns, and
    the ``collab_eval.json`` returns that score it), which marl-eval's min-max spans.
    """

    runs: pd.DataFrame
    curves: pd.DataFrame
    problems: list[Problem] = field(default_factory=list)
    labels: dict[str, RunLabels] = field(default_factory=dict)
    """The label history of each usable run that has one, by its ``run`` folder."""
    stopped: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=_RUN_COLUMNS))
    """Runs stopped short of the frames their config asks for (a run that diverged, or one
    still training), with the columns of ``runs``: left out of the report's final scores, as
    ``problems`` says, but scored at each ``--budget`` they reached (:func:`scores_at`). One
    per task, algorithm and seed, and none that ``runs`` has."""
    ranges: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=_RANGE_COLUMNS))
    root: Path | None = None
    """The folder that runs are named from (:func:`relative_name`): the report's; None when
    they are named by their paths as given."""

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


def budget_tasks(metrics: Mapping[str, Any]) -> list[str]:
    """The tasks with a score at some budget of a report's ``metrics.json`` (``--budget``),
    sorted: those of its runs, and those where only stopped runs reached a budget."""
    budgets = metrics.get("budgets") or {}
    return sorted({t for b in budgets.values() for t in b["metrics"] if t != COMBINED})


def improvement_key(variant: str) -> str:
    """The report's name for ``P(variant > its baseline)``.

    >>> improvement_key("c-mappo")
    'c-mappo > mappo'
    """
    return _pair_key(variant, split_algorithm(variant)[0])


def _pair_key(first: str, second: str) -> str:
    return f"{first} > {second}"


def comparisons(
    algorithms: Sequence[str], versus: Iterable[Sequence[str]] = ()
) -> dict[str, tuple[str, str]]:
    """Every pair that a report compares, by its name: ``{"A > B": (A, B)}``. Each labeled
    variant against its baseline, where both are among ``algorithms``, then each ``versus``
    pair (``collab report --versus A:B``) whose two sides are.

    >>> comparisons(["mappo", "c-mappo", "c1h-mappo"], [("c1h-mappo", "c-mappo")])
    {'c-mappo > mappo': ('c-mappo', 'mappo'), 'c1h-mappo > mappo': ('c1h-mappo', 'mappo'), \
'c1h-mappo > c-mappo': ('c1h-mappo', 'c-mappo')}
    """
    present = set(algorithms)
    found: dict[str, tuple[str, str]] = {}
    for algorithm in algorithms:
        base, variant = split_algorithm(algorithm)
        if variant and base in present:
            found[improvement_key(algorithm)] = (algorithm, base)
    for first, second in versus:
        if first in present and second in present:
            found[_pair_key(first, second)] = (first, second)
    return found


def algorithm_order(names: Iterable[str]) -> list[str]:
    """Each base algorithm followed by its variants, in the order of :data:`VARIANT_ORDER`
    (none, c, a, ca, id, ..., se, shuffle, ...), then others.

    >>> algorithm_order(["c-mappo", "qmix", "mappo", "a-mappo"])
    ['mappo', 'c-mappo', 'a-mappo', 'qmix']
    """

    def key(name: str) -> tuple[str, int, str]:
        base, variant = split_algorithm(name)
        rank = VARIANT_ORDER.index(variant) if variant in VARIANT_ORDER else len(VARIANT_ORDER)
        return base, rank, variant

    return sorted(set(names), key=key)


def relative_name(path: str | Path, root: str | Path | None) -> str:
    """``path`` as a report in ``root`` names it: relative to ``root``, so that the name is the
    same whichever folder the report is drawn from, and in a copy of the folders; ``path`` as
    given when ``root`` is None. The report's recorded arguments are named so too.

    >>> relative_name("results/x/sweep/runs/a", "results/x/report")
    '../sweep/runs/a'
    """
    return str(path) if root is None else os.path.relpath(path, root)


def from_relative(root: str | Path | None, name: str) -> Path:
    """The path that ``name`` (:func:`relative_name` of it from ``root``) stands for, from the
    working folder, without ``..`` (so a link on the way is not followed back up).

    >>> str(from_relative("results/x/report", "../sweep/runs/a"))
    'results/x/sweep/runs/a'
    """
    return Path(name) if root is None else Path(os.path.normpath(Path(root) / name))


def load_results(
    folders: Sequence[str | Path],
    *,
    fallback: str = "last",
    pairs: Mapping[str, str] | None = None,
    names_from: str | Path | None = None,
) -> Results:
    """Read every run under ``folders`` into :class:`Results`.

    Each item of ``folders`` is a run folder, a folder of run folders (a sweep's output,
    searched recursively), a marl-eval json file, or a folder of such files (searched
    recursively for ``*.json`` when it holds no run folder): the format that BenchMARL, Mava and
    marl-eval write. A run key gives the seed (``seed_N``, ``run_N`` or a bare ``N``), or else
    names the run, which then gets a seed of its own (one per name). A marl-eval json alone has
    no config, timers or ``collab_eval.json``: its runs are scored by ``fallback`` and whether
    they are complete is not checked (one note per file says so).

    Args:
        folders: run folders, sweep folders, marl-eval json files or folders of them.
        fallback: final score of a run that has no valid ``collab_eval.json``; one of
            :data:`FALLBACKS`.
        pairs: ``{C: BASE}``: algorithm ``C`` is a labeled variant of ``BASE`` whatever its
            name, shown as ``C-BASE`` (variant ``C``) and compared with ``BASE``; for names
            that do not follow the ``c-``, ``a-``, ``ca-``, ``id-`` prefixes.
        names_from: the folder each run is named from (the report's, :func:`relative_name`),
            in the order of those names; None: named and ordered by its path as given.

    Raises:
        CollabError: if a folder does not exist, ``fallback`` is unknown, a pair is malformed
            or names an algorithm that no run has, or no run is found.
    """
    if fallback not in FALLBACKS:
        raise CollabError(f"fallback={fallback!r} is unknown; use one of {list(FALLBACKS)}.")
    names = _check_pairs(pairs or {})
    runs: list[Path] = []
    files: list[Path] = []
    for folder in folders:
        path = Path(folder)
        if path.is_file() and path.suffix == ".json":
            files.append(path)
            continue
        if not path.is_dir():
            raise CollabError(
                f"{str(folder)!r} does not exist or is neither a folder nor a marl-eval .json file."
            )
        found = find_runs(path)
        runs.extend(found)
        files.extend([] if found else sorted(path.rglob("*.json")))
    if not runs and not files:
        listed = ", ".join(str(f) for f in folders)
        raise CollabError(
            f"no run folder (a folder holding config.pkl) and no marl-eval json under {listed}; "
            "pass folders made by collab train, collab benchmark or BenchMARL, or marl-eval json "
            "files."
        )
    problems: list[Problem] = []
    read: list[tuple[str, tuple[dict[str, Any], dict[str, Any], list[str], RunLabels | None]]] = []
    stopped: list[dict[str, Any]] = []
    named = {path: relative_name(path, names_from) for path in {*runs, *files}}
    for run in sorted(set(runs), key=lambda p: Path(named[p])):
        name = named[run]
        try:
            read.append((name, _read_run(run, name, fallback, names)))
        except _Partial as err:
            problems.append(Problem(name, str(err), excluded=True))
            stopped.append(err.row)
        except _RunError as err:
            problems.append(Problem(name, str(err), excluded=True))
    for file in sorted(set(files), key=lambda p: Path(named[p])):
        try:
            entries = marl_eval_entries(file)
        except CollabError as err:
            problems.append(Problem(named[file], str(err), excluded=True))
            continue
        problems.append(Problem(named[file], _PLAIN_NOTE, excluded=False))
        for entry in entries:
            where = (f"{named[file]}:{entry.environment}/{entry.task}/{entry.algorithm}/"
                     f"{entry.seed_key}")  # fmt: skip
            try:
                read.append((where, _read_entry(where, entry, fallback, names)))
            except _RunError as err:
                problems.append(Problem(where, str(err), excluded=True))
    _check_paired(pairs or {}, {row["algorithm"] for _, (row, *_) in read}, names)
    problems.extend(_seed_named_runs([(row, curve) for _, (row, curve, *_) in read]))
    rows: list[dict[str, Any]] = []
    curves: list[dict[str, Any]] = []
    labels: dict[str, RunLabels] = {}
    seen: dict[tuple[str, str, int], str] = {}
    for where, (row, curve, notes, history) in read:
        ident = (row["task"], row["algorithm"], row["seed"])
        if ident in seen:
            problems.append(
                Problem(where, f"duplicate of {seen[ident]} (same task, algorithm, seed)", True)
            )
            continue
        seen[ident] = where
        problems.extend(Problem(where, note, excluded=False) for note in notes)
        rows.append(row)
        curves.append(curve)
        if history is not None:
            labels[where] = history
    if not rows:
        table = pd.DataFrame(columns=_RUN_COLUMNS)
        curve_table = pd.DataFrame(columns=_CURVE_COLUMNS)
    else:
        table = pd.DataFrame(rows, columns=_RUN_COLUMNS)
        curve_table = _curve_table(curves)
        problems.extend(_missing_seeds(table))
    ranges = pd.DataFrame(rows, columns=_RANGE_COLUMNS)
    stopped_table = _stopped(stopped, rows)
    root = None if names_from is None else Path(names_from)
    return Results(table, curve_table, problems, labels, stopped_table, ranges, root)


def _stopped(stopped: list[dict[str, Any]], complete: list[dict[str, Any]]) -> pd.DataFrame:
    """The rows of :attr:`Results.stopped`: the first stopped run of each task, algorithm and
    seed that no complete run has."""
    seen = {(r["task"], r["algorithm"], r["seed"]) for r in complete}
    rows = []
    for row in stopped:
        ident = (row["task"], row["algorithm"], row["seed"])
        if ident not in seen:
            seen.add(ident)
            rows.append(row)
    return pd.DataFrame(rows, columns=_RUN_COLUMNS)


def _seed_named_runs(read: list[tuple[dict[str, Any], dict[str, Any]]]) -> list[Problem]:
    """Give each marl-eval run keyed by a name (not ``seed_N``, ``run_N`` or ``N``) a seed,
    after the largest numbered one, one per distinct name in name order: marl-eval pairs runs
    across algorithms by their key, and so does a shared seed. A note says which is which."""
    named = sorted({row["run_key"] for row, _ in read if row["seed"] is None})
    if not named:
        return []
    first = max((row["seed"] for row, _ in read if row["seed"] is not None), default=-1) + 1
    given = {name: first + i for i, name in enumerate(named)}
    for row, curve in read:
        if row["seed"] is None:
            row["seed"] = given[row["run_key"]]
            curve["seed"] = row["seed"]
    shown = ", ".join(f"{_short(n)}={s}" for n, s in list(given.items())[:NAMES_IN_NOTE])
    more = f", ... {len(given) - NAMES_IN_NOTE} more" if len(given) > NAMES_IN_NOTE else ""
    return [
        Problem(
            "marl-eval run keys",
            f"{len(named)} run key(s) are names, not seeds: each name is one seed across "
            f"algorithms, as marl-eval pairs them ({shown}{more})",
            excluded=False,
        )
    ]


NAMES_IN_NOTE = 5
"""How many named run keys the note on their seeds lists."""

_PLAIN_NOTE = (
    "marl-eval json without a run folder: scored by the fallback, with no timers, and whether "
    "its runs are complete is not checked"
)


def _check_pairs(pairs: Mapping[str, str]) -> dict[str, str]:
    """``{C: C-BASE}``, the report's name of each paired algorithm, after checking the pairs."""
    names: dict[str, str] = {}
    for variant, base in pairs.items():
        for kind, name in (("C", variant), ("BASE", base)):
            if not isinstance(name, str) or not name.strip() or len(name) > MAX_NAME:
                raise CollabError(
                    f"--pair {variant}={base}: {kind} must be an algorithm name of 1 to "
                    f"{MAX_NAME} characters"
                )
        if "-" in base or variant == base or base in pairs:
            raise CollabError(
                f"--pair {variant}={base}: BASE must be a plain algorithm (no '-', not itself "
                "paired) other than C, e.g. --pair ours=mappo"
            )
        names[variant] = f"{variant}-{base}"
    return names


def _check_paired(pairs: Mapping[str, str], found: set[str], names: dict[str, str]) -> None:
    """Both sides of every pair must be among the algorithms read."""
    for variant, base in pairs.items():
        for name, shown in ((variant, names[variant]), (base, base)):
            if shown not in found:
                listed = ", ".join(algorithm_order(found)) or "none"
                raise CollabError(
                    f"--pair {variant}={base}: no run of algorithm {name!r}; the runs have: "
                    f"{listed}"
                )


_RUN_COLUMNS: list[str] = [
    "run", "task", "algorithm", "base", "variant", "label", "aggregate", "seed", "frames",
    "return", "return_source", "n_episodes", "last_eval_return", "absolute_return",
    "n_iterations", *TIMERS, "versions",
]  # fmt: skip
_CURVE_COLUMNS = ["run", "task", "algorithm", "seed", "frames", "return", "n_episodes"]
_RANGE_COLUMNS: list[str] = ["run", "task", "low", "high"]


class _RunError(Exception):
    """A run that cannot be used; the message is the reason."""


class _Partial(_RunError):
    """A run stopped short of its config's frames, with the row it would have had."""

    def __init__(self, reason: str, row: dict[str, Any]):
        super().__init__(reason)
        self.row = row


def _read_run(
    run: Path, name: str, fallback: str, names: dict[str, str]
) -> tuple[dict[str, Any], dict[str, Any], list[str], RunLabels | None]:
    """One row of :attr:`Results.runs`, the run's learning curve, its notes and its label
    history; the run named ``name`` in them."""
    try:
        found = read_marl_eval(run)
    except CollabError as err:
        raise _RunError(str(err)) from None
    if found is None:
        raise _RunError(f"missing marl-eval json {run.name}.json")
    read = _read_evaluations(found, names)
    notes = read.notes
    base, variant = split_algorithm(read.algorithm)
    config = _read_config(run)
    label, aggregate = _coalition_flags(config, variant)
    curve = _curve(name, read)
    complete, partial = _completeness(config, base, read.steps[-1]["step_count"])
    notes.extend(complete)
    row = _row(name, read, label, aggregate)
    row["run_key"] = found.seed_key
    score, scored, note = _final_score(run, fallback, read)
    notes.extend([note] if note else [])
    row.update(score)
    row.update(zip(("low", "high"), _extremes(read, scored), strict=True))
    timers, timer_notes = _read_timers(run)
    notes.extend(timer_notes)
    row.update(timers)
    row["versions"] = describe_versions(read_versions(run))
    history, history_notes = _read_labels(run, name, f"{read.environment}/{read.task}")
    notes.extend(history_notes)
    if partial is not None:
        raise _Partial(partial, row)
    return row, curve, notes, history


def _read_entry(
    where: str, entry: MarlEval, fallback: str, names: dict[str, str]
) -> tuple[dict[str, Any], dict[str, Any], list[str], None]:
    """One run of a marl-eval json file as :func:`_read_run` reads a run folder: no config,
    ``collab_eval.json``, timers or label history."""
    read = _read_evaluations(entry, names)
    label, aggregate = _coalition_flags(None, split_algorithm(read.algorithm)[1])
    row = _row(where, read, label, aggregate)
    score, scored = _fallback_score(fallback, read)
    row.update(score)
    row.update(zip(("low", "high"), _extremes(read, scored), strict=True))
    row.update(dict.fromkeys(TIMERS, np.nan), n_iterations=np.nan, versions=NOT_RECORDED)
    row["run_key"] = entry.seed_key
    return row, _curve(where, read), read.notes, None


def _row(
    where: str, read: _Evaluations, label: bool | None, aggregate: bool | None
) -> dict[str, Any]:
    """The columns of a row of :attr:`Results.runs` that every run has."""
    base, variant = split_algorithm(read.algorithm)
    last, absolute = read.steps[-1], read.absolute
    return {
        "run": where, "task": read.task, "algorithm": read.algorithm, "base": base,
        "variant": variant, "label": label, "aggregate": aggregate, "seed": read.seed,
        "frames": last["step_count"], "last_eval_return": float(last["return"].mean()),
        "absolute_return": None if absolute is None else float(absolute.mean()),
    }  # fmt: skip


def _extremes(read: _Evaluations, scored: np.ndarray) -> tuple[float, float]:
    """The least and the greatest value of every episode of the run: its evaluation steps'
    returns, its ``absolute_metrics`` returns (when they can be read) and those of its final
    score (``scored``)."""
    arrays = [s["return"] for s in read.steps] + [scored]
    arrays += [] if read.absolute is None else [read.absolute]
    return min(float(a.min()) for a in arrays), max(float(a.max()) for a in arrays)


def _read_labels(run: Path, name: str, task_name: str) -> tuple[RunLabels | None, list[str]]:
    """The run's label history, if it has one with an update; a note if it is damaged, which
    names the file from the run's ``name`` (as the report names the run), not from here."""
    if not (run / COALITIONS_FILE).is_file():
        return None, []
    try:
        updates = read_history(run)
    except CollabError as err:
        message = str(err).replace(str(run / COALITIONS_FILE), str(Path(name) / COALITIONS_FILE))
        return None, [f"{message}: left out of the label history"]
    return (RunLabels(task_name, updates) if updates else None), []


def _curve(where: str, read: _Evaluations) -> dict[str, Any]:
    """The run's rows of :attr:`Results.curves`, mean return per evaluation step: the run's
    columns (:data:`_CURVE_COLUMNS`), ``seed`` one value for all rows (set later for a run
    keyed by a name), the others a list per step; :func:`_curve_table` joins the runs'."""
    steps = read.steps
    return {
        "run": where,
        "task": read.task,
        "algorithm": read.algorithm,
        "seed": read.seed,
        "frames": [s["step_count"] for s in steps],
        "return": [float(s["return"].mean()) for s in steps],
        "n_episodes": [len(s["return"]) for s in steps],
    }


def _curve_table(curves: list[dict[str, Any]]) -> pd.DataFrame:
    """:attr:`Results.curves` from each run's :func:`_curve`, built once (one frame per run
    and a concat of them costs a millisecond a run)."""
    lengths = [len(c["frames"]) for c in curves]
    table: dict[str, Any] = {
        key: [c[key] for c, n in zip(curves, lengths, strict=True) for _ in range(n)]
        for key in ("run", "task", "algorithm", "seed")
    }
    for key, dtype in (("frames", np.int64), ("return", float), ("n_episodes", np.int64)):
        table[key] = np.array([v for c in curves for v in c[key]], dtype=dtype)
    return pd.DataFrame(table, columns=_CURVE_COLUMNS)


def _completeness(
    config: dict[str, Any] | None, base: str, last_frames: int
) -> tuple[list[str], str | None]:
    """A note when whether the run is complete cannot be checked, and why it is partial (None
    when it is not)."""
    expected = _expected_last_eval(config, base)
    if expected is None:
        note = (f"no readable {RUN_CONFIG} (not made by collab train?): whether the run is "
                "complete was not checked")  # fmt: skip
        return [note], None
    if last_frames < expected:
        return [], (
            f"partial: its last evaluation is at {last_frames} frames of the {expected} its "
            "config asks for (still running, or stopped early)"
        )
    return [], None


def _final_score(
    run: Path, fallback: str, read: _Evaluations
) -> tuple[dict[str, Any], np.ndarray, str | None]:
    """``return, return_source, n_episodes`` of the run (``collab_eval.json`` first, else
    ``fallback``), the episode values behind it, and a note on its ``collab_eval.json`` if
    there is one to make."""
    evaluation, note = _read_collab_eval(run)
    if evaluation is None:
        return *_fallback_score(fallback, read), note
    returns = np.asarray(evaluation["returns"], dtype=float)
    score = {"return": float(returns.mean()), "return_source": EVAL_FILE,
             "n_episodes": len(returns)}  # fmt: skip
    return score, returns, note


def _fallback_score(fallback: str, read: _Evaluations) -> tuple[dict[str, Any], np.ndarray]:
    """``return, return_source, n_episodes`` of a run without ``collab_eval.json``, and the
    episode values behind it: the mean of the whole list, as marl-eval scores a run."""
    if fallback == "absolute":
        if read.absolute is None:
            raise _RunError(read.absolute_problem or "its marl-eval json has no "
                            "absolute_metrics.return (fallback=absolute)")  # fmt: skip
        values, source = read.absolute, "absolute_metrics"
    else:
        values, source = read.steps[-1]["return"], "last_eval"
    score = {"return": float(values.mean()), "return_source": source, "n_episodes": len(values)}
    return score, values


@dataclass(frozen=True)
class _Evaluations:
    """What the report reads of one marl-eval run, every value checked."""

    environment: str
    task: str
    algorithm: str
    """Renamed by ``--pair``."""
    seed: int | None
    """None for a run key that names a run (:func:`_seed_named_runs` gives it one)."""
    steps: list[dict[str, Any]]
    """``{step_count, return}`` by frames; ``return`` is the step's episode values as an
    array of floats (:func:`_episode_values`)."""
    absolute: np.ndarray | None
    """The ``absolute_metrics`` returns; None when absent or damaged."""
    absolute_problem: str | None
    """Why ``absolute`` is None when the block is there but damaged."""
    notes: list[str]


def _read_evaluations(found: MarlEval, names: dict[str, str]) -> _Evaluations:
    """The evaluations of one marl-eval run, the algorithm renamed by ``names`` (``--pair``).
    Every value is checked before use: a damaged entry raises :class:`_RunError` naming it."""
    where = f"marl-eval json {found.path.name}"
    seed = seed_of(found.seed_key)
    if seed is None and (not found.seed_key.strip() or len(found.seed_key) > MAX_NAME):
        raise _RunError(
            f"{where}: run key {_short(found.seed_key)} must be a seed (seed_N, run_N or N) or "
            f"a name of 1 to {MAX_NAME} characters"
        )
    for kind, name in (("task", found.task), ("algorithm", found.algorithm)):
        if not name.strip() or len(name) > MAX_NAME or name == COMBINED:
            raise _RunError(
                f"{where}: {kind} name {_short(name)} must be 1 to {MAX_NAME} characters and "
                f"not {COMBINED} (the report's all-task column)"
            )
    entry = _lower_keys(found.entry)  # marl-eval lowercases every key: STEP_1, ABSOLUTE_METRICS
    steps = _steps(where, entry)
    absolute, problem = _absolute_returns(where, entry)
    notes = [] if problem is None else [f"{problem}; left out (absolute_return)"]
    algorithm = names.get(found.algorithm, found.algorithm)
    return _Evaluations(found.environment, found.task, algorithm, seed, steps, absolute,
                        problem, notes)  # fmt: skip


def seed_of(run_key: str) -> int | None:
    """The seed in a marl-eval run key: ``seed_N`` (BenchMARL), ``run_N`` (marl-eval's README)
    or a bare ``N`` (marl-eval's own test data); None for any other key, which names a run.

    >>> [seed_of(k) for k in ("seed_3", "run_1", "43289", "-2", "seed_x", "alpha")]
    [3, 1, 43289, -2, None, None]
    """
    match = re.fullmatch(r"(?:(?:seed|run)_)?(-?[0-9]{1,18})", run_key.strip().lower())
    return None if match is None else int(match.group(1))


def _lower_keys(value: Any, depth: int = 0) -> Any:
    """``value`` with every mapping key lowercased, two levels deep (steps and metrics), as
    marl-eval reads its files."""
    if not isinstance(value, dict) or depth > 1:
        return value
    return {str(k).lower(): _lower_keys(v, depth + 1) for k, v in value.items()}


def _steps(where: str, entry: dict[str, Any]) -> list[dict[str, Any]]:
    """The evaluations that logged episodes, checked, sorted by frames. As marl-eval reads a
    run, every key but the absolute block (a key containing ``absolute``) is a step, whatever
    its name (``step_K`` in BenchMARL's files)."""
    steps: list[dict[str, Any]] = []
    seen: dict[int, str] = {}
    for key, value in entry.items():
        if "absolute" in key:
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
        steps.append({"step_count": frames, "return": _episode_values(where, key, returns)})
    if not steps:
        raise _RunError(f"{where} holds no evaluation step yet")
    return sorted(steps, key=lambda s: s["step_count"])


def _absolute_returns(where: str, entry: dict[str, Any]) -> tuple[np.ndarray | None, str | None]:
    """The ``absolute_metrics`` returns (None if absent), or None and why they cannot be
    averaged. As marl-eval does, the block is the first key that contains ``absolute``."""
    key, absolute = next(((k, v) for k, v in entry.items() if "absolute" in k), ("", None))
    best = absolute.get("return") if isinstance(absolute, dict) else None
    if best is None or best == []:
        return None, None
    try:
        return _episode_values(where, key, best), None
    except _RunError as err:
        return None, str(err)


def _episode_values(where: str, key: str, values: Any) -> np.ndarray:
    """The ``return`` list of the block ``key`` of a marl-eval run as an array of floats, in
    the list's shape. marl-eval scores a block by ``np.mean`` over every value of the list, so
    the list must be one that a mean is defined on: finite numbers or true/false flags, one per
    episode, or lists of them all of one length.

    Raises:
        _RunError: naming the run (``where``), the block and the metric, and why not.
    """
    why = _not_averageable(values)
    if why is not None:
        raise _RunError(
            f"{where}: {_short(key)} has return={_short(values)}, which {why}; it must be a "
            "list of finite numbers (or true/false flags), one per episode, or lists of them "
            "all of one length, for marl-eval's mean over every value"
        )
    return np.asarray(values, dtype=float)


def _not_averageable(values: Any) -> str | None:
    """Why the mean over every value of ``values`` is not defined, in words; None if it is.

    >>> [_not_averageable(v) for v in ([1, 2.5], [True, False], [[1, 2], [3, 4]])]
    [None, None, None]
    >>> _not_averageable([[1, 2], [3]]), _not_averageable(["1", None])
    ('is ragged (its lists are not all of one length)', 'holds NoneType, str, not numbers')
    """
    if not isinstance(values, list):
        return f"is a {type(values).__name__}, not a list"
    shape = _list_shape(values, 0)
    if isinstance(shape, str):
        return shape
    if 0 in shape:
        return "holds no value"
    with np.errstate(over="ignore", invalid="ignore"):
        try:
            array = np.asarray(values, dtype=float)
        except OverflowError:
            return "holds a number too large for a float"
        if not (np.isfinite(array).all() and np.isfinite(array.mean())):
            return "holds a value that is not finite, or a sum that is not"
    return None


def _list_shape(values: list[Any], depth: int) -> tuple[int, ...] | str:
    """The shape of nested lists of numbers (bools count as 0 and 1), or why they have none."""
    if depth == MAX_LIST_DEPTH:
        return f"is nested deeper than {MAX_LIST_DEPTH} lists"
    nested = [isinstance(v, list) for v in values]
    if not any(nested):
        bad = sorted({type(v).__name__ for v in values if not isinstance(v, int | float)})
        return f"holds {', '.join(bad)}, not numbers" if bad else (len(values),)
    if not all(nested):
        return "is ragged (it holds both lists and single values)"
    shapes = [_list_shape(v, depth + 1) for v in values]
    why = next((s for s in shapes if isinstance(s, str)), None)
    if why is not None:
        return why
    if len(set(shapes)) > 1:
        return "is ragged (its lists are not all of one length)"
    return (len(values), *shapes[0])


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


_SAFE_LOADER: Any = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
"""``yaml.safe_load``'s loader, parsed by libyaml when PyYAML has it: the same safe
constructor and resolver (so the same values), with the parser in C."""


def _read_config(run: Path) -> dict[str, Any] | None:
    """The run's ``collab_config.yaml``; None when it is absent, unreadable or not a mapping."""
    path = run / RUN_CONFIG
    if not path.is_file():
        return None
    try:
        loaded = yaml.load(path.read_bytes().decode("utf-8"), Loader=_SAFE_LOADER)
    except (OSError, ValueError, RecursionError, yaml.YAMLError):  # ValueError: not UTF-8
        return None
    return loaded if isinstance(loaded, dict) else None


def _coalition_flags(
    config: dict[str, Any] | None, variant: str
) -> tuple[bool | None, bool | None]:
    """Whether the run appended the label and the coalition mean (Table 2's Lbl. and Aggr.)."""
    coalition = (config.get("coalition") or {}) if config is not None else None
    if isinstance(coalition, dict):
        layout = str(coalition.get("layout", "auto"))
        on = layout != "none"
        return on and bool(coalition.get("label")), on and bool(coalition.get("aggregate"))
    group = variant or "none"  # without the file: the group the name prefix stands for
    if group not in coalition_groups():
        return None, None
    coalition = CoalitionConfig.from_group(group)
    return coalition.enabled and coalition.label, coalition.enabled and coalition.aggregate


ON_POLICY_ALGORITHMS = frozenset({"ippo", "mappo"})
"""The algorithms of BenchMARL's registry that collect on-policy batches (``on_policy()``);
``tests/report/test_schedule.py`` checks the set against the registry."""


def _expected_last_eval(config: dict[str, Any] | None, base: str) -> int | None:
    """Frames of the last evaluation the run's ``collab_config.yaml`` asks for (never read
    from ``config.pkl``: a report runs no pickle); None when it has no usable one.

    BenchMARL's schedule, without importing it (and torch): ``n_iters = ceil(F / b)`` for
    ``F = get_max_n_frames`` (``min(max_n_frames, max_n_iters * b)`` of those set) and
    ``b`` the on- or off-policy frames per batch; the last evaluation falls at the last
    multiple of ``evaluation_interval`` within ``n_iters * b`` frames."""
    if config is None:
        return None
    experiment = config.get("experiment")
    if not isinstance(experiment, dict):
        return None
    algorithm = str((config.get("choices") or {}).get("algorithm", base))
    policy = "on" if algorithm in ON_POLICY_ALGORITHMS else "off"
    batch = experiment.get(f"{policy}_policy_collected_frames_per_batch")
    interval = experiment.get("evaluation_interval")
    frames, iters = experiment.get("max_n_frames"), experiment.get("max_n_iters")
    if not (_positive(batch) and _positive(interval)) or (frames is None and iters is None):
        return None
    limits = [f for f in (frames, None if iters is None else iters * batch) if f is not None]
    if not all(map(_positive, limits)):
        return None
    n_iters = -(-min(limits) // batch)
    return int(n_iters * batch // interval * interval)


def _positive(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value > 0


def scores_at(
    runs: pd.DataFrame, frames: int, *, root: Path | None = None
) -> tuple[pd.DataFrame, list[Problem]]:
    """Each run's score at ``frames``: the mean return of its ``collab_eval.json`` evaluation
    of the checkpoint at those frames (``collab evaluate RUN --frames F``, or a grid's
    ``keep_checkpoints`` list), or of the final checkpoint when it is at those frames. A run
    without one is left out and named, with how to score it. ``root`` is the folder the runs
    are named from (:attr:`Results.root`).

    Returns:
        The rows of ``runs`` that have a score, with ``return``, ``n_episodes``,
        ``return_source`` and ``frames`` of that evaluation; and a Problem per run left out.
    """
    rows, problems = [], []
    for row in runs.to_dict(orient="records"):
        found, why = _evaluation_at(from_relative(root, str(row["run"])), frames)
        if found is None:
            problems.append(Problem(str(row["run"]), f"no score at {frames} frames: {why}", True))
            continue
        returns = found["returns"]
        rows.append({**row, "return": float(np.mean(returns)), "n_episodes": len(returns),
                     "return_source": f"{EVAL_FILE} at {frames}", "frames": frames})  # fmt: skip
    return pd.DataFrame(rows, columns=runs.columns), problems


def _evaluation_at(run: Path, frames: int) -> tuple[dict[str, Any] | None, str]:
    """The run's stored evaluation of its checkpoint at ``frames``, checked as
    :func:`_read_collab_eval` checks the final one; else None and the reason."""
    how = f"evaluate it with collab evaluate {run.name} --frames {frames}"
    path = run / EVAL_FILE
    if not path.is_file():
        return None, f"no {EVAL_FILE} ({how})"
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
        earlier = data.get("checkpoints") or {}
        entry = earlier.get(str(frames)) if isinstance(earlier, dict) else None
        if entry is None and data.get("frames") == frames:
            entry = data
        trained = data.get("frames")
        if entry is None and isinstance(trained, int) and trained < frames:
            return None, f"the run was trained to {trained} frames, short of this budget"
        if entry is None:
            return None, f"{EVAL_FILE} holds no evaluation at {frames} frames ({how})"
        _check_evaluation(entry)
    except (OSError, AttributeError, TypeError, ValueError, RecursionError) as err:
        return None, f"{EVAL_FILE} is unreadable ({describe_json_error(err)})"
    checkpoint = run / entry["checkpoint"]
    if checkpoint.is_file() and entry.get("checkpoint_sha256") != checkpoint_fingerprint(
        checkpoint
    ):
        return None, f"{EVAL_FILE} was made from another file named {entry['checkpoint']} ({how})"
    return entry, ""


def _check_evaluation(entry: Any) -> None:
    """One evaluation of ``collab_eval.json`` names its checkpoint and holds finite returns;
    a TypeError or ValueError names the value otherwise."""
    if not isinstance(entry.get("checkpoint"), str):
        raise TypeError(f"checkpoint={_short(entry.get('checkpoint'))} is not a path")
    if not _finite_numbers(entry.get("returns")):
        raise ValueError(f"returns={_short(entry.get('returns'))} is not a list of numbers")


def _read_collab_eval(run: Path) -> tuple[dict[str, Any] | None, str | None]:
    """The run's ``collab_eval.json`` if it is valid and of the newest checkpoint."""
    path = run / EVAL_FILE
    if not path.is_file():
        return None, None
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
        _check_evaluation(data)
        checkpoint = run / data["checkpoint"]
    except (OSError, AttributeError, TypeError, ValueError, RecursionError) as err:
        why = describe_json_error(err)
        return None, f"{EVAL_FILE} is unreadable ({why}); used the json's evaluation instead"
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
