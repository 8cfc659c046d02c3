"""Reading what BenchMARL writes into a run folder (csv scalars, marl-eval json), and writing
JSON lines beside it whole (:mod:`collabmarl.atomic` holds every such write); the names of the
files collab-marl adds; each checkpoint's record (its size and sha256) and the check of a
checkpoint against it."""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from collabmarl.atomic import append_line, atomic_write_json, atomic_write_text, whole_lines
from collabmarl.errors import CollabError, brief

__all__ = [
    "COALITIONS_FILE",
    "DAMAGED_SUFFIX",
    "EVAL_FILE",
    "PARTIAL_SUFFIX",
    "RUN_CONFIG",
    "TRUST_ALIASES",
    "TRUST_FLAG",
    "VERSIONS_FILE",
    "DamagedCheckpoint",
    "UncheckedCheckpoint",
    "add_trust_run",
    "append_jsonl",
    "MarlEval",
    "check_writable",
    "checkpoint_fingerprint",
    "checkpoint_frames",
    "checkpoint_record",
    "checkpoints",
    "record_checkpoint",
    "remove_checkpoint",
    "set_aside",
    "set_aside_checkpoints",
    "verify_checkpoint",
    "describe_json_error",
    "evaluated_returns",
    "find_runs",
    "marl_eval_entries",
    "read_jsonl",
    "read_marl_eval",
    "read_scalar",
    "write_jsonl",
]

RUN_CONFIG = "collab_config.yaml"
"""The composed config that ``collab train`` writes into every run folder: plain YAML, read with
``yaml.safe_load``, from which a run is rebuilt without reading BenchMARL's pickles."""


TRUST_FLAG = "--trust-run"
"""The one opt-in, for runs from someone you trust: the classes their stored config names and
their pickles (:mod:`collabmarl.experiment.trust`)."""
TRUST_ALIASES = ("--trust-pickles",)
"""Older names of :data:`TRUST_FLAG`, still accepted."""


VERSIONS_FILE = "collab_versions.json"
"""What a run ran on, written when it starts (:mod:`collabmarl.versions`)."""


PARTIAL_SUFFIX = ".partial"
"""A checkpoint being written is ``.checkpoint_<frames>.pt.partial`` beside its final name,
renamed into place once whole and recorded (:meth:`~collabmarl.experiment.collab.
CollabExperiment._save_experiment`)."""
EVAL_FILE = "collab_eval.json"
"""The final evaluation that ``collab evaluate`` writes beside a run's config: every episode's
return of the newest checkpoint, with that checkpoint's sha256."""


COALITIONS_FILE = "coalitions.jsonl"
"""The label history of a run with a dynamic layout (``coalition.layout=se``, ``shuffle``): one
JSON line per update, with its ``iteration``, ``frames`` and, per group, the labels and what
changed (:mod:`collabmarl.experiment.relabel`). Read it with
:func:`collabmarl.labeling.history.read_history`, which checks every value."""


def add_trust_run(parser: argparse.ArgumentParser) -> None:
    """The ``--trust-run`` flag (alias ``--trust-pickles``) of every command that loads a run
    from its folder (:mod:`collabmarl.experiment.trust`)."""
    parser.add_argument(
        TRUST_FLAG,
        *TRUST_ALIASES,
        dest="trust_run",
        action="store_true",
        help="load runs as their author wrote them: the classes their collab_config.yaml "
        "names, BenchMARL's config.pkl and checkpoints as full pickles. Only for runs from "
        "someone you trust, since each of these can run any code",
    )


def checkpoint_frames(path: str | Path) -> int:
    """The frames in a ``checkpoint_<frames>.pt`` name; -1 for any other name.

    >>> checkpoint_frames("runs/r/checkpoints/checkpoint_180000.pt"), checkpoint_frames("x.pt")
    (180000, -1)
    """
    frames = Path(path).stem.removeprefix("checkpoint_")
    return int(frames) if frames.isdigit() and Path(path).suffix == ".pt" else -1


def checkpoints(run: str | Path) -> list[Path]:
    """A run's ``checkpoints/checkpoint_<frames>.pt`` files, newest (most frames) first: a
    listing, which reads none of them (:func:`verify_checkpoint` checks one before it is
    loaded).

    >>> checkpoints("no/such/run")
    []
    """
    found = [(checkpoint_frames(p), p) for p in (Path(run) / "checkpoints").glob("checkpoint_*.pt")]
    return [path for frames, path in sorted(found, reverse=True) if frames >= 0]


DAMAGED_SUFFIX = ".damaged"
"""What a checkpoint that fails its check is renamed to, beside the others:
``checkpoint_<frames>.pt.damaged`` (``.damaged-2``, ... if taken), which ``checkpoint_*.pt``
does not match (:func:`set_aside`)."""


class DamagedCheckpoint(CollabError):
    """A checkpoint that is not the file training wrote: it fails its check against its record
    (:func:`verify_checkpoint`), or does not load. Nothing was loaded from it."""

    def __init__(self, path: str | Path, why: str):
        self.path = Path(path)
        self.why = why
        """What is wrong with it, e.g. ``it is cut short: 1,000 bytes, where its record says
        4,096``."""
        super().__init__(
            f"checkpoint {path} fails its check: {why}. It is not the file training wrote, so "
            "nothing was loaded from it; use an earlier checkpoint_<frames>.pt of the run "
            "(resuming a sweep's run does so by itself, and moves this one aside)."
        )


class UncheckedCheckpoint(UserWarning):
    """A checkpoint used unchecked: its run was written before checkpoints had records."""


def checkpoint_fingerprint(path: str | Path) -> str:
    """sha256 of a checkpoint file: what its record holds (:func:`record_checkpoint`), what
    :func:`verify_checkpoint` compares with it, and what an evaluation stores, so that it is
    reused only for that file."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def checkpoint_record(path: str | Path) -> Path:
    """The record of checkpoint ``path``, beside it: its name and ``.json``, holding the
    ``file`` name, its size in ``bytes`` and its ``sha256``.

    >>> checkpoint_record("run/checkpoints/checkpoint_400.pt").name
    'checkpoint_400.pt.json'
    """
    path = Path(path)
    return path.with_name(path.name + ".json")


def record_checkpoint(written: str | Path, path: str | Path) -> None:
    """Write the record of checkpoint ``path`` (:func:`checkpoint_record`) from the whole file
    ``written``, atomically. The checkpoint's writer calls it before it renames ``written`` to
    ``path``, so that no checkpoint is ever in place without its record; a writer killed
    between the two leaves a record of no file, which the next checkpoint at those frames
    replaces.

    Raises:
        DiskFull: when the disk is full; no record is written.
    """
    written, path = Path(written), Path(path)
    record = {
        "file": path.name,
        "bytes": written.stat().st_size,
        "sha256": checkpoint_fingerprint(written),
    }
    atomic_write_json(checkpoint_record(path), record, "a checkpoint's record")


def verify_checkpoint(path: str | Path) -> str:
    """The sha256 of checkpoint ``path`` (:func:`checkpoint_fingerprint`), once the file has
    been checked against its record: its size first, then its sha256.

    A checkpoint without a record is one whose record is missing when its run recorded an
    earlier checkpoint; otherwise it was written before collab-marl recorded checkpoints, and
    is used unchecked, with an :class:`UncheckedCheckpoint` warning (once per run).

    Raises:
        DamagedCheckpoint: naming the file and what is wrong: it cannot be read, it is empty,
            cut short or longer than recorded, its sha256 differs from its record's (a changed
            byte), or its record is missing or unreadable.
    """
    path = Path(path)
    record_path = checkpoint_record(path)
    try:
        size = path.stat().st_size
        record = _read_record(record_path)
    except OSError as err:
        raise DamagedCheckpoint(path, f"it cannot be read ({err.strerror or err})") from None
    if record is None:
        frames = checkpoint_frames(path)
        earlier = [
            checkpoint_frames(p.with_suffix(""))
            for p in path.parent.glob("checkpoint_*.pt.json")
            if p != record_path
        ]
        if any(0 <= f < frames for f in earlier):
            raise DamagedCheckpoint(path, f"its record {record_path.name} is missing")
        warnings.warn(
            f"run {path.resolve().parent.parent} has checkpoints without records "
            "(checkpoint_<frames>.pt.json: it was written before collab-marl recorded each "
            "checkpoint's size and sha256), so they could not be checked; they are used as "
            "they load.",
            UncheckedCheckpoint,
            stacklevel=1,  # one place, so that Python shows it once per run
        )
    elif isinstance(record, str):
        raise DamagedCheckpoint(path, f"its record {record_path.name} is unreadable ({record})")
    elif size != record["bytes"]:
        expected = record["bytes"]
        why = "empty" if size == 0 else "cut short" if size < expected else "longer"
        raise DamagedCheckpoint(
            path, f"it is {why}: {size:,} bytes, where its record says {expected:,}"
        )
    try:
        sha256 = checkpoint_fingerprint(path)
    except OSError as err:
        raise DamagedCheckpoint(path, f"it cannot be read ({err.strerror or err})") from None
    if record is not None and sha256 != record["sha256"]:
        raise DamagedCheckpoint(
            path, "its sha256 differs from its record's: a byte changed after it was written"
        )
    return sha256


_SHA256 = re.compile(r"[0-9a-f]{64}")


def _read_record(path: Path) -> dict[str, Any] | str | None:
    """A checkpoint's record, checked; None when there is none, and what is wrong with it
    when it is unreadable. An OSError other than a missing file goes to the caller."""
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        return None
    except (UnicodeDecodeError, ValueError, RecursionError) as err:
        return describe_json_error(err)
    if not isinstance(data, dict):
        return f"a {type(data).__name__}, not a mapping"
    size, sha256 = data.get("bytes"), data.get("sha256")
    if isinstance(size, bool) or not isinstance(size, int) or size < 0:
        return f"bytes={brief(size)} is not a size"
    if not isinstance(sha256, str) or not _SHA256.fullmatch(sha256):
        return f"sha256={brief(sha256)} is not a sha256"
    return data


def set_aside(path: str | Path) -> Path:
    """Move a checkpoint that failed its check, and its record, aside: renamed to
    ``checkpoint_<frames>.pt.damaged`` (:data:`DAMAGED_SUFFIX`; ``.damaged-2``, ... when taken)
    beside it, so that no command takes it for a checkpoint and nothing is deleted. Returns the
    new path."""
    path = Path(path)
    target, n = path.with_name(path.name + DAMAGED_SUFFIX), 2
    while target.exists() or checkpoint_record(target).exists():
        target, n = path.with_name(f"{path.name}{DAMAGED_SUFFIX}-{n}"), n + 1
    os.replace(path, target)
    if checkpoint_record(path).exists():
        os.replace(checkpoint_record(path), checkpoint_record(target))
    return target


def set_aside_checkpoints(run: str | Path) -> list[Path]:
    """A run's checkpoints moved aside by :func:`set_aside`, by name.

    >>> set_aside_checkpoints("no/such/run")
    []
    """
    folder = Path(run) / "checkpoints"
    found = folder.glob(f"checkpoint_*.pt{DAMAGED_SUFFIX}*")
    return sorted(p for p in found if not p.name.endswith(".json"))


def remove_checkpoint(path: str | Path, *, missing_ok: bool = True) -> None:
    """Delete a checkpoint, then its record (a record left by a process killed in between
    names no file, and is replaced when a checkpoint at its frames is written again)."""
    Path(path).unlink(missing_ok=missing_ok)
    checkpoint_record(path).unlink(missing_ok=True)


def evaluated_returns(run: str | Path) -> dict[int, list[float]]:
    """Every evaluation that the run's ``collab_eval.json`` (:data:`EVAL_FILE`) holds, as its
    episodes' returns by the frames of the checkpoint evaluated: the newest checkpoint's
    (``collab evaluate RUN``) and those of ``--frames`` or a grid's ``keep_checkpoints``.

    >>> evaluated_returns("no/such/run")
    {}

    Raises:
        CollabError: if the file is there but not an evaluation that ``collab evaluate`` wrote.
    """
    path = Path(run) / EVAL_FILE
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
        entries = [data, *(data.get("checkpoints") or {}).values()]
        found = {int(e["frames"]): [float(r) for r in e["returns"]] for e in entries}
    except (UnicodeDecodeError, ValueError, RecursionError, AttributeError, KeyError,
            TypeError) as err:  # fmt: skip
        raise CollabError(
            f"{path} is not an evaluation that collab evaluate wrote ({type(err).__name__}: "
            f"{err}); evaluate the run again with collab evaluate {Path(run)} --force."
        ) from None
    return found


def find_runs(folder: str | Path) -> list[Path]:
    """Run folders under ``folder``: those holding a BenchMARL ``config.pkl``, sorted."""
    return sorted(p.parent for p in Path(folder).rglob("config.pkl"))


def read_scalar(run: str | Path, name: str) -> tuple[np.ndarray, np.ndarray]:
    """``(iterations, values)`` of one csv scalar, e.g. ``collection_reward_episode_reward_mean``.

    BenchMARL's csv logger writes ``RUN/RUN_NAME/scalars/<name>.csv`` with rows ``step,value``.
    A file that exists but is still empty (a run that just started) gives empty arrays. A last
    row without its newline is a write cut short (a full disk, a killed writer), whose value
    may be cut too (``0.93`` of ``0.9371``): it is left out (:func:`~collabmarl.atomic.
    whole_lines`).
    """
    run = Path(run)
    path = run / run.name / "scalars" / f"{name}.csv"
    if not path.is_file():
        raise CollabError(f"run {run} has no scalar {name!r} (looked for {path}).")
    try:
        lines = [line for line in whole_lines(path.read_bytes().decode("utf-8")) if line.strip()]
    except UnicodeDecodeError as err:
        raise CollabError(f"scalar file {path} is not UTF-8 text ({err}).") from None
    if not lines:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    try:
        rows = np.loadtxt(lines, delimiter=",", ndmin=2)
    except ValueError as err:
        raise CollabError(
            f"scalar file {path} is not rows of step,value numbers ({err})."
        ) from None
    if rows.shape[1] != 2:
        raise CollabError(
            f"scalar file {path} has {rows.shape[1]} column(s) per row; it needs step,value."
        )
    steps = rows[:, 0]
    bad = ~(np.isfinite(steps) & (steps >= 0) & (steps < 2**53) & (steps == np.round(steps)))
    if bad.any():
        raise CollabError(
            f"scalar file {path}: step {steps[bad][0]!r} in row {int(np.argmax(bad)) + 1} is "
            "not a whole number >= 0."
        )
    return steps.astype(np.int64), rows[:, 1]


def check_writable(path: str | Path, what: str) -> Path:
    """Check, before any work starts, that folder ``path`` can be written or created.

    Creates nothing: it probes the nearest existing folder with an unnamed temporary file.
    Raises CollabError naming ``what`` (e.g. ``--out``) and the folder; returns ``Path(path)``.
    """
    path = Path(path)
    probe = path
    try:
        if "\0" in str(path):
            raise ValueError("embedded null byte")
        while not probe.exists() and probe.parent != probe:
            probe = probe.parent
    except (OSError, ValueError) as err:
        raise CollabError(f"{what} {str(path)!r} is not a usable path ({err}).") from None
    if not probe.is_dir():
        raise CollabError(
            f"{what} {path} cannot be written: {probe} is a file, not a folder; choose another "
            "folder."
        )
    try:
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as err:
        raise CollabError(
            f"{what} {path} cannot be written ({err.strerror or err} in {probe}); choose a "
            "folder you can write to."
        ) from None
    return path


def describe_json_error(err: BaseException) -> str:
    """What a failed JSON read reports: ``nested too deeply`` for a RecursionError (whose own
    message names Python's recursion limit, not the file), else the error's message."""
    return "nested too deeply" if isinstance(err, RecursionError) else str(err)


@dataclass(frozen=True)
class MarlEval:
    """A run's marl-eval json, unwrapped: ``environment / task / algorithm / seed_N``."""

    path: Path
    environment: str
    task: str
    algorithm: str
    seed_key: str
    """The run's key as written (``seed_N``; marl-eval's own examples write ``run_N``); not
    checked here."""
    entry: dict[str, Any]
    """The seed's ``step_K`` evaluations and ``absolute_metrics``, as written."""


def read_marl_eval(run: str | Path) -> MarlEval | None:
    """The marl-eval json of the run folder ``run``: ``RUN/RUN.json``, or the folder's one other
    json file (besides ``collab_eval.json`` and ``collab_versions.json``) when the folder was
    renamed; None if it has neither.

    Raises:
        CollabError: if the file does not read as UTF-8 JSON (truncated, not text, nested too
            deeply, a number too long) or is not one ``env/task/algorithm/seed_N`` run's.
    """
    run = Path(run)
    path = run / f"{run.name}.json"
    if not path.is_file():
        ours = (EVAL_FILE, VERSIONS_FILE)
        others = [p for p in run.glob("*.json") if p.name not in ours and p.is_file()]
        if len(others) != 1:
            return None
        path = others[0]
    try:
        entries = _runs_of(_json_file(path))
        if len(entries) != 1:
            raise ValueError(f"it holds {len(entries)} runs")
    except ValueError as err:
        raise CollabError(
            f"marl-eval json {path.name} is not one env/task/algorithm/seed_N run ({err})"
        ) from None
    return MarlEval(path, *entries[0])


def marl_eval_entries(path: str | Path) -> list[MarlEval]:
    """Every run of a marl-eval json file, in file order: the format that BenchMARL, Mava and
    marl-eval itself write, ``{environment: {task: {algorithm: {run: {step_K: {...},
    absolute_metrics: {...}}}}}}``. The run keys and the entries are not checked here.

    >>> import tempfile
    >>> f = Path(tempfile.mkdtemp()) / "mava.json"
    >>> _ = f.write_text('{"lbf": {"tiny": {"ippo": {"seed_0": {}, "seed_1": {}}}}}')
    >>> [(e.task, e.algorithm, e.seed_key) for e in marl_eval_entries(f)]
    [('tiny', 'ippo', 'seed_0'), ('tiny', 'ippo', 'seed_1')]

    Raises:
        CollabError: if the file does not read as UTF-8 JSON (truncated, not text, nested too
            deeply, a number too long), a level is not a mapping, or it holds no run.
    """
    path = Path(path)
    try:
        entries = _runs_of(_json_file(path))
        if not entries:
            raise ValueError("it holds no run")
    except ValueError as err:
        raise CollabError(
            f"marl-eval json {path.name} is not env/task/algorithm/run mappings ({err})"
        ) from None
    return [MarlEval(path, *entry) for entry in entries]


def _json_file(path: Path) -> Any:
    try:
        return json.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as err:
        raise CollabError(f"corrupt marl-eval json {path.name}: not UTF-8 text ({err})") from None
    except (OSError, ValueError, RecursionError) as err:  # ValueError: JSONDecodeError, digits
        raise CollabError(
            f"corrupt marl-eval json {path.name} (truncated?): {describe_json_error(err)}"
        ) from None


def _runs_of(data: Any) -> list[tuple[str, str, str, str, dict[str, Any]]]:
    """``(environment, task, algorithm, run key, entry)`` of each run in marl-eval data; a
    ValueError names the first level that is not a mapping."""
    levels = ("the top level", "an environment", "a task", "an algorithm", "a run")
    found: list[tuple[str, str, str, str, dict[str, Any]]] = []

    def walk(node: Any, names: tuple[str, ...]) -> None:
        if not isinstance(node, dict):
            where = levels[len(names)] + (f" ({'/'.join(names)})" if names else "")
            raise ValueError(f"{where} is a {type(node).__name__}, not a mapping")
        if len(names) == 4:
            found.append((*names, node))  # type: ignore[arg-type]
            return
        for key, value in node.items():
            walk(value, (*names, key))

    walk(data, ())
    return found


def append_jsonl(
    path: str | Path, record: dict[str, Any], what: str = "a JSON line", *, fsync: bool = False
) -> None:
    """Append ``record`` to a JSON-lines file as one whole line (:func:`~collabmarl.atomic.
    append_line`): a full disk or a killed writer leaves the file as it was, or with at most a
    torn last line without its newline, which :func:`read_jsonl` skips.

    Raises:
        DiskFull: when the disk is full; the file is as it was before the call.
    """
    append_line(path, json.dumps(record, separators=(",", ":")) + "\n", what, fsync=fsync)


def write_jsonl(
    path: str | Path, records: list[dict[str, Any]], what: str = "a JSON-lines file"
) -> None:
    """Replace a JSON-lines file by ``records``, atomically
    (:func:`~collabmarl.atomic.atomic_write_bytes`)."""
    text = "".join(json.dumps(r, separators=(",", ":")) + "\n" for r in records)
    atomic_write_text(path, text, what)


def read_jsonl(path: str | Path) -> list[dict[str, Any]]:
    """The objects of a JSON-lines file written by :func:`append_jsonl`; [] when it is missing.

    A last line without its newline is a write cut short (its writer was killed) and is
    skipped, whether or not it parses.

    Raises:
        CollabError: for a file that is not UTF-8, or a complete line that is not a JSON object.
    """
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        return []
    except UnicodeDecodeError as err:
        raise CollabError(f"{path} is not UTF-8 text ({err}).") from None
    records = []
    for number, line in enumerate(whole_lines(text), start=1):
        try:
            record = json.loads(line)
        except (ValueError, RecursionError) as err:
            raise CollabError(
                f"{path} line {number} is not JSON ({describe_json_error(err)}); the file is "
                "damaged."
            ) from None
        if not isinstance(record, dict):
            raise CollabError(f"{path} line {number} is not a JSON object.")
        records.append(record)
    return records
