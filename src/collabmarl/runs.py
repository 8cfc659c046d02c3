"""Reading what BenchMARL writes into a run folder (csv scalars, marl-eval json), and writing
JSON beside it atomically; the names of the files collab-marl adds."""

from __future__ import annotations

import argparse
import errno
import hashlib
import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from collabmarl.errors import CollabError

__all__ = [
    "COALITIONS_FILE",
    "EVAL_FILE",
    "RUN_CONFIG",
    "TRUST_ALIASES",
    "TRUST_FLAG",
    "VERSIONS_FILE",
    "add_trust_run",
    "append_jsonl",
    "atomic_write_json",
    "MarlEval",
    "check_writable",
    "checkpoint_fingerprint",
    "checkpoint_frames",
    "checkpoints",
    "describe_json_error",
    "disk_full",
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


EVAL_FILE = "collab_eval.json"
"""The final evaluation that ``collab evaluate`` writes beside a run's config: every episode's
return of the newest checkpoint, with that checkpoint's sha256."""


COALITIONS_FILE = "coalitions.jsonl"
"""The label history of a run with a dynamic layout (``coalition.layout=se``, ``shuffle``): one
JSON line per update, with its ``iteration``, ``frames`` and, per group, the labels and what
changed (:mod:`collabmarl.experiment.relabel`). Read it with
:func:`collabmarl.labeling.history.read_history`, which checks every value."""


def checkpoint_fingerprint(path: str | Path) -> str:
    """sha256 of a checkpoint file, so that a stored evaluation is reused only for that file."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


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
    """A run's ``checkpoints/checkpoint_<frames>.pt`` files, newest (most frames) first.

    >>> checkpoints("no/such/run")
    []
    """
    found = [(checkpoint_frames(p), p) for p in (Path(run) / "checkpoints").glob("checkpoint_*.pt")]
    return [path for frames, path in sorted(found, reverse=True) if frames >= 0]


def find_runs(folder: str | Path) -> list[Path]:
    """Run folders under ``folder``: those holding a BenchMARL ``config.pkl``, sorted."""
    return sorted(p.parent for p in Path(folder).rglob("config.pkl"))


def read_scalar(run: str | Path, name: str) -> tuple[np.ndarray, np.ndarray]:
    """``(iterations, values)`` of one csv scalar, e.g. ``collection_reward_episode_reward_mean``.

    BenchMARL's csv logger writes ``RUN/RUN_NAME/scalars/<name>.csv`` with rows ``step,value``.
    A file that exists but is still empty (a run that just started) gives empty arrays.
    """
    run = Path(run)
    path = run / run.name / "scalars" / f"{name}.csv"
    if not path.is_file():
        raise CollabError(f"run {run} has no scalar {name!r} (looked for {path}).")
    try:
        text = path.read_bytes().decode("utf-8").strip()
    except UnicodeDecodeError as err:
        raise CollabError(f"scalar file {path} is not UTF-8 text ({err}).") from None
    if not text:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    try:
        rows = np.loadtxt(text.splitlines(), delimiter=",", ndmin=2)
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


def atomic_write_json(path: str | Path, data: Any) -> None:
    """Write JSON to ``path`` through a temporary file and :func:`os.replace`, so that a reader
    sees the old file or the new one, whole.

    Raises:
        CollabError: when the disk is full (:func:`disk_full`); the old file is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    except OSError as err:
        raise disk_full(path, "a JSON file", err) or err from None
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=1)
        os.replace(tmp, path)
    except OSError as err:
        Path(tmp).unlink(missing_ok=True)
        raise disk_full(path, "a JSON file", err) or err from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def disk_full(path: str | Path, what: str, err: BaseException) -> CollabError | None:
    """The error to raise when writing ``what`` to ``path`` failed because its disk is full
    (``ENOSPC`` or ``EDQUOT``, or a C++ writer's stream error with no space left), naming the
    folder, its free space and what was being written; None for any other failure.

    >>> import errno
    >>> disk_full("/x/y.json", "a JSON file", OSError(errno.EACCES, "denied")) is None
    True
    """
    folder = Path(path).parent
    try:
        free = shutil.disk_usage(folder).free
    except OSError:
        free = None
    full = isinstance(err, OSError) and err.errno in (errno.ENOSPC, errno.EDQUOT)
    # torch.save reports a full disk as RuntimeError ("iostream error", "failed writing file").
    low = free is not None and free < LOW_SPACE_BYTES
    if not full and not (isinstance(err, RuntimeError) and low):
        return None
    left = "unknown" if free is None else f"{free:,} bytes"
    return CollabError(
        f"the disk is full: writing {what} to {path} failed ({type(err).__name__}: "
        f"{str(err).strip().splitlines()[0] if str(err).strip() else err!r}); {folder} has "
        f"{left} free. Nothing half-written was left under that name. Free some space, then "
        "rerun the same command: a run resumes from its last whole checkpoint."
    )


LOW_SPACE_BYTES = 1 << 20
"""Free space under which a writer's unspecific error (torch.save's stream error) is taken for a
full disk."""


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


def append_jsonl(path: str | Path, record: dict[str, Any]) -> None:
    """Append ``record`` to a JSON-lines file as one whole line.

    The line goes out in a single ``write`` on a file opened with ``O_APPEND``, so a writer
    killed part way (even by SIGKILL) leaves at most a torn last line, with no newline. Such a
    tail, left by an earlier writer, is cut off first, so that it never glues onto this line;
    :func:`read_jsonl` skips one it finds.
    """
    line = (json.dumps(record, separators=(",", ":")) + "\n").encode()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        size = os.fstat(fd).st_size
        if size and os.pread(fd, 1, size - 1) != b"\n":
            os.ftruncate(fd, os.pread(fd, size, 0).rfind(b"\n") + 1)
        os.write(fd, line)
    finally:
        os.close(fd)


def write_jsonl(path: str | Path, records: list[dict[str, Any]]) -> None:
    """Replace a JSON-lines file by ``records``, through a temporary file and :func:`os.replace`."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.writelines(json.dumps(r, separators=(",", ":")) + "\n" for r in records)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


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
    lines = text.split("\n")[:-1]  # the piece after the last newline is empty or torn
    records = []
    for number, line in enumerate(lines, start=1):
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
