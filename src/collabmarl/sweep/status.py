"""What a sweep folder records: one status file for the sweep, and a few files per run.

Layout of ``SWEEP_DIR``::

    grid.yaml                 the grid, as data
    driver.lock               held by the one live driver (see :class:`DriverLock`)
    status.json               every run: state, attempts, timings, frames, error (the driver's)
    runs/<run_id>/            the run's experiment.save_folder
        <benchmarl run>/      BenchMARL's own run folder (config.pkl, checkpoints/, csv, json)
        attempts.jsonl        one line per attempt, written by the worker when it starts
        progress.json         frames so far, rewritten by the worker after every batch
        result.json           written by the worker when the run ends: done or failed
        log.txt               the run's stdout and stderr

Paths in the records (a run's ``run_folder``, a preempted run's checkpoint) are relative to
``SWEEP_DIR``, so that a sweep folder that is moved, or committed and cloned elsewhere, still
names its own files (older sweeps recorded absolute paths: see :meth:`RunFiles.record_path`).

The per-run files are written by whichever process runs the run, so a driver that was killed
loses nothing: the next driver reads them back with :meth:`SweepStatus.sync`. Every JSON file
is replaced atomically, so a reader never sees half of one.
"""

from __future__ import annotations

import errno
import fcntl
import functools
import json
import os
import socket
import sys
import time
from collections.abc import Collection, Iterable
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from collabmarl.atomic import atomic_write_json, disk_full
from collabmarl.errors import CollabError
from collabmarl.runs import RUN_CONFIG, append_jsonl, checkpoints, read_jsonl
from collabmarl.sweep.grid import RunSpec

__all__ = [
    "STATES",
    "STATUS_FILE",
    "GRID_FILE",
    "RunStatus",
    "SweepStatus",
    "RunFiles",
    "DriverRecord",
    "DriverLock",
    "read_driver",
    "read_json",
    "proc_stat",
    "format_table",
]

STATES = ("pending", "running", "done", "failed")
DRIVER_LOCK = "driver.lock"
STATUS_FILE = "status.json"
GRID_FILE = "grid.yaml"
HEARTBEAT_STALE_S = 60.0
"""A driver record of another host whose heartbeat is older than this is taken as dead."""


def read_json(path: str | Path) -> Any:
    """A JSON file's content, or None when it does not exist."""
    path = Path(path)
    if not path.is_file():
        return None
    return json.loads(path.read_text())


@functools.lru_cache(maxsize=64)
def _resolved(sweep_dir: Path) -> Path:
    """An absolute sweep folder, resolved once a process: the records of every run are found
    through it, and resolving it again for each (a system call per part of the path) was a
    tenth of a second per pass over 10,000 runs (``benchmarks/sweep_scale.py``)."""
    return sweep_dir.resolve()


@dataclass(frozen=True)
class RunFiles:
    """Paths of one run's files inside a sweep folder."""

    folder: Path
    """``SWEEP_DIR/runs/<run_id>``, absolute."""

    @classmethod
    def of(cls, sweep_dir: str | Path, run_id: str) -> RunFiles:
        path = Path(sweep_dir)
        resolved = _resolved(path) if path.is_absolute() else path.resolve()
        return cls(resolved / "runs" / run_id)

    @property
    def sweep_dir(self) -> Path:
        return self.folder.parents[1]

    @property
    def attempts(self) -> Path:
        return self.folder / "attempts.jsonl"

    @property
    def progress(self) -> Path:
        return self.folder / "progress.json"

    @property
    def result(self) -> Path:
        return self.folder / "result.json"

    @property
    def log(self) -> Path:
        return self.folder / "log.txt"

    @property
    def lock(self) -> Path:
        return self.folder / ".lock"

    def record_path(self, path: str | Path | None) -> str | None:
        """``path`` as a record holds it: relative to the sweep folder.

        A relative path is kept. An absolute one inside the sweep folder (what the worker has)
        is made relative. An absolute one elsewhere is an older record of a sweep folder that
        was moved, or committed on another machine: it is taken for the entry of the same name
        in this run's folder (``runs/<run_id>/NAME``) when there is one, and otherwise kept as
        it is, for display: where the run was written.
        """
        if path is None or not Path(path).is_absolute():
            return None if path is None else str(path)
        inside = Path(path).resolve()
        if not inside.is_relative_to(self.sweep_dir):
            inside = self.folder / Path(path).name
            if not inside.exists():
                return str(path)
        return inside.relative_to(self.sweep_dir).as_posix()

    def read_attempts(self) -> list[dict[str, Any]]:
        """Every attempt's start record, oldest first (a torn last line, whose write was cut
        short, is left out: :func:`~collabmarl.runs.read_jsonl`)."""
        return read_jsonl(self.attempts)

    def current_result(self, attempts: list[dict[str, Any]]) -> dict[str, Any] | None:
        """``result.json`` if it records the latest of ``attempts`` (or there are none), with
        its ``run_folder`` as :meth:`record_path` gives it; an older attempt's result says
        nothing about the run now."""
        result = read_json(self.result)
        if result is None or (attempts and result["start"] < attempts[-1]["start"]):
            return None
        if "run_folder" in result:
            result["run_folder"] = self.record_path(result["run_folder"])
        return dict(result)

    def write_result(self, record: dict[str, Any]) -> None:
        """Write ``record``, which holds its attempt's ``start``, as ``result.json``, once it
        is stamped (in place) with ``finished`` and ``elapsed_s``."""
        record["finished"] = time.time()
        record["elapsed_s"] = record["finished"] - record["start"]
        atomic_write_json(self.result, record)

    def checkpoint_frames(self) -> int:
        """Frames of the newest checkpoint the run has on disk, 0 when it has none."""
        newest = [found[0] for run in self.folder.glob("*") if (found := checkpoints(run))]
        return max((int(p.stem.removeprefix("checkpoint_")) for p in newest), default=0)

    def append_attempt(self, record: dict[str, Any]) -> None:
        """Append ``record`` to ``attempts.jsonl`` as one whole line, on the disk when this
        returns (:func:`~collabmarl.runs.append_jsonl`; a full disk raises DiskFull)."""
        append_jsonl(self.attempts, record, "attempts.jsonl", fsync=True)


@dataclass
class RunStatus:
    """One run as the status file records it."""

    run_id: str
    task: str
    algorithm: str
    variant: str
    seed: int
    state: str = "pending"
    """pending, running, done or failed."""
    attempts: int = 0
    """Attempts started so far, over every sitting of the sweep."""
    started: float | None = None
    """Unix time the latest attempt started."""
    finished: float | None = None
    """Unix time the run ended (done or failed)."""
    elapsed_s: float = 0.0
    """Wall time of the latest attempt (so far, while running)."""
    frames: int = 0
    """Frames collected, as of the latest batch or checkpoint."""
    max_frames: int | None = None
    """The run's frame budget."""
    resumed_from: int | None = None
    """Frames of the checkpoint the latest attempt resumed from; None when it started at zero."""
    run_folder: str | None = None
    """BenchMARL's run folder, relative to the sweep folder (:meth:`SweepStatus.run_folder`
    resolves it); absolute only when an older record's folder is not in the sweep folder."""
    error: str | None = None
    """The traceback of a failed run, or why a pending one stopped (a full disk)."""

    @classmethod
    def for_run(cls, run: RunSpec) -> RunStatus:
        return cls(
            run_id=run.run_id,
            task=run.task,
            algorithm=run.algorithm,
            variant=run.variant,
            seed=run.seed,
        )

    def update(self, values: dict[str, Any]) -> None:
        names = {f.name for f in fields(self)} - {"run_id"}
        for key, value in values.items():
            if key in names:
                setattr(self, key, value)


@dataclass
class SweepStatus:
    """The status file of a sweep folder: every run, keyed by run id."""

    sweep_dir: Path
    runs: dict[str, RunStatus] = field(default_factory=dict)
    updated: float | None = None
    """Unix time the file was last written; a live driver rewrites it every second or so
    (:func:`~collabmarl.sweep.runner.refresh_wait`)."""

    @property
    def path(self) -> Path:
        return self.sweep_dir / STATUS_FILE

    @classmethod
    def load(cls, sweep_dir: str | Path) -> SweepStatus:
        """The status of ``sweep_dir``; empty when the sweep has not started."""
        sweep_dir = Path(sweep_dir).resolve()
        data = read_json(sweep_dir / STATUS_FILE)
        status = cls(sweep_dir, updated=(data or {}).get("updated"))
        for item in (data or {}).get("runs", []):
            run = RunStatus(
                **{k: v for k, v in item.items() if k in RunStatus.__dataclass_fields__}
            )
            run.run_folder = RunFiles.of(sweep_dir, run.run_id).record_path(run.run_folder)
            status.runs[run.run_id] = run
        return status

    def run_folder(self, run_id: str) -> Path | None:
        """The BenchMARL run folder of ``run_id``, as a path; None while no record names one
        (the run has not ended yet, or failed before BenchMARL made it)."""
        stored = self.runs[run_id].run_folder
        return None if stored is None else self.sweep_dir / stored

    def save(self) -> None:
        self.updated = time.time()
        atomic_write_json(
            self.path,
            {
                "updated": self.updated,
                "counts": self.counts(),
                "runs": [asdict(r) for r in self.runs.values()],
            },
        )

    def add(self, runs: Iterable[RunSpec]) -> None:
        """Add runs that the status does not know yet, as pending."""
        for run in runs:
            self.runs.setdefault(run.run_id, RunStatus.for_run(run))

    def sync(self, run_ids: Iterable[str] | None = None, *, sessions: Collection[str] = ()) -> None:
        """Read the per-run files back into the status.

        A run with a ``result.json`` is done or failed. Without one, it is running when its
        latest attempt belongs to one of ``sessions`` (the current sitting, and those whose
        jobs it adopted), else pending: an attempt of an earlier sitting whose driver died is
        not running any more.
        """
        for run_id in list(self.runs if run_ids is None else run_ids):
            run = self.runs[run_id]
            files = RunFiles.of(self.sweep_dir, run_id)
            attempts = files.read_attempts()
            run.attempts = len(attempts)
            progress = read_json(files.progress) or {}
            result = files.current_result(attempts)
            if attempts:
                run.started = attempts[-1]["start"]
                run.resumed_from = attempts[-1].get("resumed_from")
            # no progress file: the run folder is gone (or never was), so nothing is done yet
            run.frames = int(progress.get("frames", 0))
            run.max_frames = progress.get("max_frames", run.max_frames)
            if result is not None:
                run.update(result)
            elif attempts and attempts[-1].get("session") in sessions:
                run.state = "running"
                run.elapsed_s = time.time() - attempts[-1]["start"]
                run.finished, run.error = None, None
            else:
                run.state = "pending"

    def counts(self, run_ids: Iterable[str] | None = None) -> dict[str, int]:
        """Runs per state, over ``run_ids`` (default: every run)."""
        runs = [self.runs[i] for i in (self.runs if run_ids is None else run_ids)]
        return {s: sum(r.state == s for r in runs) for s in STATES}

    def frames(self, run_ids: Iterable[str] | None = None) -> tuple[int, int]:
        """Frames done and frames budgeted over ``run_ids`` (default: every run). A done run
        counts its whole budget; the others their progress, capped at the budget."""
        runs = [self.runs[i] for i in (self.runs if run_ids is None else run_ids)]
        done = sum(r.max_frames or 0 for r in runs if r.state == "done") + sum(
            min(r.frames, r.max_frames or r.frames) for r in runs if r.state != "done"
        )
        return done, sum(r.max_frames or 0 for r in runs)


@dataclass(frozen=True)
class DriverRecord:
    """Who drives a sweep, as written into ``driver.lock``."""

    host: str
    pid: int
    started: float
    heartbeat: float
    """Unix time of the holder's last rewrite of the record (at each refresh while it runs)."""
    pid_start: int | None = None
    """Start time of the process (``/proc/PID/stat``), so that a reused pid is not taken as it."""

    @classmethod
    def mine(cls) -> DriverRecord:
        now = time.time()
        return cls(socket.gethostname(), os.getpid(), now, now, _start_time(os.getpid()))

    def alive(self) -> bool:
        """On this host: whether the process still runs. On another host, where that cannot be
        seen: whether its heartbeat is younger than :data:`HEARTBEAT_STALE_S`."""
        if self.host != socket.gethostname():
            return time.time() - self.heartbeat < HEARTBEAT_STALE_S
        if self.pid_start is not None and sys.platform == "linux":
            return _start_time(self.pid) == self.pid_start
        try:
            os.kill(self.pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            pass
        return True

    def describe(self) -> str:
        started = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(self.started))
        return f"pid {self.pid} on host {self.host} (started {started})"


class DriverLock:
    """The one driver of a sweep folder: an exclusive ``flock`` on ``SWEEP/driver.lock``, held
    for the sitting's lifetime, with a :class:`DriverRecord` of the holder in the file.

    A second driver is refused with a :class:`~collabmarl.errors.CollabError` naming the
    holder's host and pid. The OS releases a flock when its holder dies, however it dies, so a
    killed driver never blocks the next one: its record stays in the file, but the lock is free;
    the next driver takes over and keeps the old record in :attr:`stale`.

    On a network filesystem, flock may not reach across hosts (NFS mounted with ``nolock`` or
    ``local_lock=flock``) or may not work at all (``ENOLCK``). The record is therefore checked
    too, even when the flock was granted: a record of this host whose process is gone is stale;
    one of another host counts as live while its heartbeat is younger than
    :data:`HEARTBEAT_STALE_S` seconds. A clean exit empties the record.
    """

    def __init__(self, sweep_dir: str | Path):
        self.path = Path(sweep_dir).resolve() / DRIVER_LOCK
        self.stale: DriverRecord | None = None
        self._fd: int | None = None
        self._record: DriverRecord | None = None

    @classmethod
    def check(cls, sweep_dir: str | Path) -> None:
        """Raise if a live driver holds ``sweep_dir``; takes nothing (for an early refusal)."""
        path = Path(sweep_dir).resolve() / DRIVER_LOCK
        if not path.is_file():
            return
        fd = os.open(path, os.O_RDONLY)
        try:
            got = _flock(fd, fcntl.LOCK_SH)
            record = _read_record(fd)
            if got:
                fcntl.flock(fd, fcntl.LOCK_UN)
            _refuse_if_live(path, record, held=got is False)
        finally:
            os.close(fd)

    def acquire(self) -> DriverLock:
        """Take the lock and write this process's record.

        Raises:
            CollabError: if another live driver holds it.
        """
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            got = _flock(fd, fcntl.LOCK_EX)
            previous = _read_record(fd)
            _refuse_if_live(self.path, previous, held=got is False, mine_ok=True)
            self._fd, self.stale = fd, previous
            self._record = DriverRecord.mine()
            self._write(self._record)
        except BaseException as err:
            self._fd = None
            os.close(fd)  # closing releases a granted flock
            full = disk_full(self.path, "the driver's record", err)
            if full is not None:
                raise full from None
            raise
        return self

    def beat(self) -> None:
        """Rewrite the record's heartbeat (the runner calls it at each refresh of the status)."""
        if self._fd is not None and self._record is not None:
            self._record = replace(self._record, heartbeat=time.time())
            self._write(self._record, sync=False)

    def release(self) -> None:
        """Empty the record and let go of the lock."""
        if self._fd is None:
            return
        try:
            os.ftruncate(self._fd, 0)
        finally:
            os.close(self._fd)  # releases the flock
            self._fd = None

    def _write(self, record: DriverRecord, *, sync: bool = True) -> None:
        assert self._fd is not None
        # Fixed width, written in place: a reader never sees the file empty or half-written.
        os.pwrite(self._fd, json.dumps(asdict(record)).ljust(511).encode() + b"\n", 0)
        if sync:
            os.fsync(self._fd)

    def __enter__(self) -> DriverLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def read_driver(sweep_dir: str | Path) -> DriverRecord | None:
    """The record in ``SWEEP/driver.lock``: the live driver's, or a dead one's left behind
    (tell them apart with :meth:`DriverRecord.alive`); None when the file holds none."""
    path = Path(sweep_dir) / DRIVER_LOCK
    if not path.is_file():
        return None
    fd = os.open(path, os.O_RDONLY)
    try:
        return _read_record(fd)
    finally:
        os.close(fd)


def _flock(fd: int, mode: int, wait_s: float = 1.0) -> bool | None:
    """True when granted, False when another holds it (after ``wait_s``: a status probe may
    hold a shared lock for an instant), None when the filesystem does not support flock."""
    deadline = time.monotonic() + wait_s
    while True:
        try:
            fcntl.flock(fd, mode | fcntl.LOCK_NB)
            return True
        except BlockingIOError:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.1)
        except OSError as err:
            if err.errno in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL):
                return None
            raise


def _read_record(fd: int) -> DriverRecord | None:
    try:
        data = json.loads(os.pread(fd, 4096, 0).decode() or "null")
        return None if data is None else DriverRecord(**data)
    except (ValueError, TypeError):
        return None


def _refuse_if_live(
    path: Path, record: DriverRecord | None, *, held: bool, mine_ok: bool = False
) -> None:
    """Raise if the lock is held, or if the record names a live driver (``mine_ok``: other
    than this process, whose lock was just granted)."""
    sweep = path.parent
    if held:
        who = "a driver whose record is not written yet" if record is None else record.describe()
        gone = record is not None and record.host == socket.gethostname() and not record.alive()
        hint = " (that process is gone: a child it forked may hold the lock)" if gone else ""
        raise CollabError(
            f"sweep folder {sweep} is in use by another driver: {who} holds the lock "
            f"{path}{hint}. Two drivers would run the same runs twice; wait for it to finish "
            f"(collab benchmark status {sweep}), or stop it and rerun this command, which "
            "resumes the sweep."
        )
    mine = record is not None and (record.host, record.pid) == (socket.gethostname(), os.getpid())
    if record is not None and record.alive() and not (mine and mine_ok):
        raise CollabError(
            f"sweep folder {sweep} is in use by another driver: {record.describe()}, last "
            f"heartbeat {time.time() - record.heartbeat:.0f} s ago, is recorded in {path}, and "
            "this filesystem's flock does not show it (flock may not reach across hosts). "
            "Stop that driver and rerun; if it is already gone, delete the lock file or wait "
            f"until its heartbeat is {HEARTBEAT_STALE_S:.0f} s old."
        )


def proc_stat(pid: int) -> list[str] | None:
    """The fields of ``/proc/PID/stat`` after the command name (which may hold spaces and
    parentheses): ``[0]`` the state, ``[1]`` the parent pid, ``[19]`` the start time in clock
    ticks since boot. None when the process is gone, or on a system without ``/proc``."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return text[text.rindex(")") + 2 :].split()


def _start_time(pid: int) -> int | None:
    """Start time of a process in clock ticks since boot, or None (gone, or not Linux)."""
    fields = proc_stat(pid)
    return None if fields is None else int(fields[19])


def format_table(status: SweepStatus, jobs: dict[str, str] | None = None) -> str:
    """A plain-text table of every run, then the counts per state; with ``jobs`` (run id ->
    its scheduler job, e.g. ``12345 RUNNING``), a column of them."""
    if not status.runs:
        raise CollabError(
            f"{status.sweep_dir} has no status.json; is it a sweep folder made by "
            "collab benchmark run?"
        )
    header: tuple[str, ...] = ("run", "state", "tries", "frames", "elapsed", "resumed from")
    if jobs:
        header += ("slurm job",)
    rows = [header]
    for r in status.runs.values():
        frames = f"{r.frames}/{r.max_frames}" if r.max_frames else str(r.frames)
        resumed = "" if r.resumed_from is None else str(r.resumed_from)
        row = (r.run_id, r.state, str(r.attempts), frames, _duration(r.elapsed_s), resumed)
        rows.append(row + ((jobs.get(r.run_id, ""),) if jobs else ()))
    widths = [max(len(row[i]) for row in rows) for i in range(len(header))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)) for row in rows]
    counts = status.counts()
    lines.append("")
    lines.append(", ".join(f"{n} {s}" for s, n in counts.items()) + f" of {len(status.runs)} runs")
    if status.updated is not None and counts["running"]:
        age = time.time() - status.updated
        note = "" if age < 30 else "; if no driver is running, rerun the sweep to resume"
        lines.append(f"status written {_duration(age)} ago{note}")
    driver = read_driver(status.sweep_dir)
    if driver is not None:
        beat = f", heartbeat {_duration(time.time() - driver.heartbeat)} ago"
        state = "running" if driver.alive() else "gone; its lock is free, the next run takes over"
        lines.append(f"driver: {driver.describe()}{beat}, {state}")
    for r in status.runs.values():
        if r.state == "failed" and r.error:
            last = r.error.strip().splitlines()[-1]
            lines.append(f"failed {r.run_id}: {last}  (full traceback in status.json)")
        elif r.state == "pending" and r.error:
            lines.append(f"stopped {r.run_id} (pending, resumes when rerun): {r.error.strip()}")
    lines += _versions_lines(status)
    return "\n".join(line.rstrip() for line in lines)


def _versions_lines(status: SweepStatus) -> list[str]:
    """What the started runs ran on (:func:`collabmarl.versions.version_sets`): one line, or,
    when the sets are more than one, a line per version set naming its runs."""
    from collabmarl.versions import describe, describe_set, differ, read_versions, version_sets

    sets = version_sets(
        (run_id, describe(read_versions(folder.parent)))
        for run_id in status.runs
        for folder in sorted(RunFiles.of(status.sweep_dir, run_id).folder.glob(f"*/{RUN_CONFIG}"))
    )
    if len(sets) <= 1:
        return [f"versions: {describe_set(s)}" for s in sets]
    lines = [f"versions differ among the started runs: {differ(sets)}"]
    for found in sets:
        ids = found["runs"]
        shown = ", ".join(ids[:3]) + (f", ... {len(ids) - 3} more" if len(ids) > 3 else "")
        lines.append(f"  {len(ids)} run(s) ({shown}): {describe_set(found)}")
    return lines


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    hours, rest = divmod(seconds, 3600)
    minutes, secs = divmod(rest, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"
