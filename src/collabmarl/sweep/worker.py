"""Run one run of a sweep, wherever it is sent: resume from its last checkpoint, record it.

:func:`execute_run` is what every executor calls, in-process or in a Ray worker. It never
raises for a run that fails: it records the traceback in ``result.json`` and returns it, so that
one bad run cannot stop the others. Only the death of its process (a crash, SIGKILL) stops it
without a record; the executor then retries it, and the retry resumes from the checkpoint. A
SIGTERM checkpoints the iteration in progress and raises
:class:`~collabmarl.experiment.preemption.Preempted`, also without a record: the run is not
failed, and its next attempt resumes from that checkpoint. A full disk is not a failure
either: the run is recorded ``pending``, with the disk-full message, and resumes from its last
whole checkpoint once space is freed.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import logging
import os
import shutil
import socket
import time
import traceback
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from benchmarl.experiment.callback import Callback

from collabmarl.atomic import (
    DiskFull,
    atomic_write_json,
    find_disk_full,
    remove_dead_temporaries,
)
from collabmarl.errors import CollabError
from collabmarl.experiment.build import build_experiment, compose_config
from collabmarl.experiment.collab import Diverged
from collabmarl.experiment.evaluate import evaluate_run
from collabmarl.experiment.preemption import Preempted, preemptible
from collabmarl.experiment.resume import checkpoint_counters
from collabmarl.runs import (
    EVAL_FILE,
    PARTIAL_SUFFIX,
    DamagedCheckpoint,
    checkpoint_frames,
    checkpoints,
    find_runs,
    remove_checkpoint,
    set_aside,
    set_aside_checkpoints,
)
from collabmarl.sweep.grid import RunSpec
from collabmarl.sweep.status import RunFiles

__all__ = [
    "Job",
    "ResumePoint",
    "execute_run",
    "is_locked",
    "resume_point",
    "scored_without_checkpoint",
]


@dataclass(frozen=True)
class Job:
    """What every run of one sitting of a sweep shares."""

    sweep_dir: str
    """Absolute path of the sweep folder (on a cluster: the same shared path on every node)."""
    session: str
    """Id of this sitting, so that a run's attempts can be told apart from earlier sittings'."""
    lock_timeout_s: float = 120.0
    """How long an attempt waits for a previous attempt of the same run to let go of it."""
    evaluate_episodes: int | None = None
    """The grid's ``evaluate_episodes``: evaluate each run once it is trained (None: don't)."""
    keep_checkpoints: str | tuple[int, ...] = "all"
    """The grid's ``keep_checkpoints``: ``all``, ``final``, ``none`` or the frames to keep
    beside the final checkpoint, applied once a run is trained (and evaluated); a list is
    kept to as it trains too
    (:attr:`~collabmarl.experiment.collab.CollabExperiment.keep_frames`)."""
    trust_run: bool = False
    """Load each run's stored config as it is (``--trust-run``), not only what the package
    ships (:mod:`collabmarl.experiment.trust`)."""


def execute_run(run: RunSpec, job: Job) -> dict[str, Any]:
    """Train ``run`` into ``SWEEP_DIR/runs/<run_id>``, resuming from its newest checkpoint.

    Returns the ``result.json`` record: ``state`` is ``done`` or ``failed`` (with ``error``,
    the traceback), plus timings, frames and the BenchMARL run folder (relative to the sweep
    folder), and with the grid's ``evaluate_episodes`` the evaluation's mean return and seconds
    (``eval_return``, ``eval_s``). A resume that passed checkpoints failing their check records
    them under ``damaged_checkpoints`` (:meth:`ResumePoint.damage`). The grid's
    ``keep_checkpoints`` is applied after that. A run
    that diverged (:class:`~collabmarl.experiment.collab.Diverged`) is ``failed``, with its
    message under ``diverged``, and is evaluated and pruned the same way at the checkpoints it
    reached, so that it still has a score at each of the grid's frames before it diverged. A
    run stopped by a full disk is ``pending``, with the :class:`~collabmarl.atomic.DiskFull`
    message under ``error`` and ``disk_full``; when even ``result.json`` cannot be written, the
    record is only returned (the run's files then read as pending too).

    Raises:
        Preempted: after a SIGTERM, once the iteration in progress is checkpointed; the record
            then says ``pending``, with the checkpoint under ``preempted``.
    """
    files = RunFiles.of(job.sweep_dir, run.run_id)
    files.folder.mkdir(parents=True, exist_ok=True)
    start = time.time()
    record: dict[str, Any] = {"start": start, "run_folder": None}
    with _exclusive(files.lock, job.lock_timeout_s), _output_to(files.log):
        try:
            _remove_dead_writes(files)
            trained, folder = _train(run, job, files, record)
            record.update(trained)
            record.update(_evaluate_and_prune(folder, job))
            record["state"] = "done"
            record["error"] = None
        except Preempted as stop:
            # Not failed: pending, so that the next sitting (or Ray's retry) resumes from it.
            record.update(state="pending", error=None, preempted=_preempted(stop, files))
            files.write_result(record)
            raise
        except Diverged as err:
            record.update(state="failed", error=traceback.format_exc(), diverged=str(err))
            try:
                record.update(_evaluate_reached(files.folder, job))
            except Exception as failed:  # noqa: BLE001 - failed either way; say why it has no score
                record["evaluation_error"] = traceback.format_exception_only(failed)[-1].strip()
            with contextlib.suppress(OSError):  # the log is on the same disk
                print(record["error"])
        except Exception as err:
            full = find_disk_full(err, files.folder)
            if full is None:
                record["state"] = "failed"
                record["error"] = traceback.format_exc()
            else:  # not failed: resumable from the last whole checkpoint once space is freed
                record.update(state="pending", error=str(full), disk_full=str(full))
            with contextlib.suppress(OSError):  # the log is on the same disk
                print(record["error"])
        try:
            files.write_result(record)
        except DiskFull as full:  # the first full-disk message is the one that says why
            message = record.get("disk_full") or str(full)
            record.update(state="pending", error=message, disk_full=message)
    return record


def _remove_dead_writes(files: RunFiles) -> None:
    """Remove what an earlier attempt killed part way through a write left in the run's folder
    (SIGKILL, a lost node, a crash): the temporary siblings of atomic writes (progress, result,
    csvs, marl-eval json, evaluation, checkpoint records) and a checkpoint's ``.partial``.
    The attempt holds the run's lock, so no other attempt writes there; the driver's own files
    in it (a Slurm job's script and record) are left alone, as the driver may be writing them."""
    from collabmarl.sweep.slurm import RECORD, SCRIPT

    removed = remove_dead_temporaries(
        files.folder, skip=(RECORD, SCRIPT), suffixes=(PARTIAL_SUFFIX,), recursive=True
    )
    for path in removed:
        print(f"removed {files.record_path(path)}, left by a write that was cut off")


def _preempted(stop: Preempted, files: RunFiles) -> dict[str, Any]:
    return {"checkpoint": files.record_path(stop.checkpoint), "frames": stop.frames}


class ResumePoint(NamedTuple):
    """Where a run goes on from (:func:`resume_point`)."""

    checkpoint: Path
    """The newest checkpoint that passes its check and loads."""
    counters: dict[str, int]
    """Its ``total_frames`` and ``n_iters_performed``."""
    set_aside: tuple[tuple[DamagedCheckpoint, Path], ...] = ()
    """The newer checkpoints that failed, newest first, each with where it was renamed to
    (:func:`~collabmarl.runs.set_aside`); the error names the file and why."""

    def damage(self, files: RunFiles) -> dict[str, Any] | None:
        """What the failed checkpoints cost, for the run's records; None when none failed:
        each file (relative to the sweep folder), where it went, why it failed, and the frames
        trained again."""
        if not self.set_aside:
            return None
        newest = checkpoint_frames(self.set_aside[0][0].path)
        return {
            "set_aside": [
                {
                    "checkpoint": files.record_path(bad.path),
                    "moved_to": files.record_path(moved),
                    "why": bad.why,
                }
                for bad, moved in self.set_aside
            ],
            "resumed_from": self.counters["total_frames"],
            "frames_trained_again": max(newest - self.counters["total_frames"], 0),
        }


def resume_point(save_folder: str | Path, *, trust_run: bool = False) -> ResumePoint | None:
    """The newest checkpoint of the one BenchMARL run in ``save_folder`` that passes its check
    and loads (:func:`~collabmarl.experiment.resume.checkpoint_counters`), with its
    ``total_frames`` and ``n_iters_performed``; None when there is none.

    Each newer checkpoint that fails (a changed byte, cut short, empty, its record missing;
    :class:`~collabmarl.runs.DamagedCheckpoint`) is renamed aside, not deleted
    (:func:`~collabmarl.runs.set_aside`), and listed in :attr:`ResumePoint.set_aside`. A run
    folder without any checkpoint is a start that got nowhere: it is removed, so that the fresh
    start does not leave two runs in one folder. ``trust_run``: load the checkpoints as full
    pickles (``--trust-run``).

    Raises:
        CollabError: if a run folder has checkpoints and none passes: nothing is moved or
            deleted, and the run does not start again from frame 0 (the error names the files,
            why each failed, and the opt-in: moving the run's folder aside); if a run folder
            without a checkpoint holds scores (:func:`scored_without_checkpoint`): that is a
            run that got somewhere, such as one that diverged and was copied without its
            checkpoints; nothing is removed then.
    """
    runs = find_runs(save_folder)
    newest = {run: _newest_that_passes(run, trust_run=trust_run) for run in runs}
    for run, (found, failed) in newest.items():
        if found is None and (failed or set_aside_checkpoints(run)):
            raise CollabError(_none_passes(run, failed, Path(save_folder)))
    resumable = [run for run in runs if newest[run][0] is not None]
    stale = [run for run in runs if newest[run][0] is None]
    for run in stale:
        if (run / EVAL_FILE).exists():
            raise CollabError(
                f"{run} holds scores ({EVAL_FILE}) but no checkpoint to resume from, and a "
                "fresh start would delete it; move that folder aside to train the run again."
            )
    for run in stale:
        shutil.rmtree(run)
    if not resumable:
        return None
    if len(resumable) > 1:
        names = ", ".join(r.name for r in resumable)
        raise CollabError(
            f"{save_folder} holds {len(resumable)} runs with checkpoints ({names}); "
            "keep the one to resume and delete the others."
        )
    found, failed = newest[resumable[0]]
    assert found is not None
    return ResumePoint(*found, tuple((bad, set_aside(bad.path)) for bad in failed))


def scored_without_checkpoint(save_folder: str | Path) -> Path | None:
    """The BenchMARL run in ``save_folder`` that holds scores (``collab_eval.json``) but no
    checkpoint that passes its check and loads, or None; nothing is moved.

    It cannot resume, and starting afresh would mean deleting it (:func:`resume_point`): a run
    that diverged is evaluated at the checkpoints it reached, and a copy of it without its
    checkpoints (a committed study) is all that is left of it.
    """
    for run in find_runs(save_folder):
        if not (run / EVAL_FILE).exists():
            continue
        try:
            if _newest_that_passes(run)[0] is None:
                return run
        except CollabError:  # a whole checkpoint that needs --trust-run: its resume says so
            continue
    return None


def _newest_that_passes(
    run: Path, *, trust_run: bool = False
) -> tuple[tuple[Path, dict[str, int]] | None, list[DamagedCheckpoint]]:
    """The newest checkpoint of ``run`` that passes its check and loads, with its counters
    (None: none does), and the newer ones that failed, newest first."""
    failed: list[DamagedCheckpoint] = []
    for checkpoint in checkpoints(run):
        try:
            return (checkpoint, checkpoint_counters(checkpoint, trust_run=trust_run)), failed
        except DamagedCheckpoint as err:
            failed.append(err)
    return None, failed


def _none_passes(run: Path, failed: list[DamagedCheckpoint], save_folder: Path) -> str:
    """The error of a run none of whose checkpoints passes its check."""
    listed = "; ".join(f"{bad.path.name}: {bad.why}" for bad in failed) or "none is left"
    aside = [p.name for p in set_aside_checkpoints(run)]
    earlier = f" (set aside earlier: {', '.join(aside)})" if aside else ""
    return (
        f"no checkpoint of run {run} passes its check, so it cannot resume: {listed}"
        f"{earlier}. Nothing was moved or deleted, and the run does not start again from "
        f"frame 0 by itself: to train it again from the start, move {run} out of "
        f"{save_folder} (the folder it would resume from) and rerun."
    )


def _train(
    run: RunSpec, job: Job, files: RunFiles, record: dict[str, Any]
) -> tuple[dict[str, Any], Path]:
    """Train ``run`` to its end: its record (folder, frames, iterations) and its BenchMARL run
    folder. Checkpoints that failed their check on the way to the resume point go into
    ``record`` (and the attempt's line) under ``damaged_checkpoints`` at once, and into the
    run's log (:meth:`ResumePoint.damage`)."""
    overrides = run.train_overrides(files.folder)
    resume = resume_point(files.folder, trust_run=job.trust_run)
    damage = None if resume is None else resume.damage(files)
    if resume is not None:
        overrides.append(f"experiment.restore_file={resume.checkpoint}")
    if resume is not None and damage is not None:
        record["damaged_checkpoints"] = damage
        for bad, moved in resume.set_aside:
            print(f"checkpoint {bad.path} fails its check: {bad.why}; moved aside to {moved.name}")
        print(
            f"resuming from {resume.checkpoint.name}, {resume.counters['total_frames']:,} "
            f"frames: {damage['frames_trained_again']:,} frames are trained again"
        )
    files.append_attempt(
        {
            "session": job.session,
            "start": record["start"],
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "resumed_from": None if resume is None else resume.counters["total_frames"],
            "start_iter": 0 if resume is None else resume.counters["n_iters_performed"],
            **({"damaged_checkpoints": damage} if damage else {}),
            **({"slurm_job": job_id} if (job_id := os.environ.get("SLURM_JOB_ID")) else {}),
        }
    )
    experiment = build_experiment(compose_config(overrides), trust_run=job.trust_run)
    max_frames = experiment.config.get_max_n_frames(experiment.on_policy)
    progress = _Progress(files.progress, max_frames)
    progress.experiment = experiment
    experiment.callbacks.append(progress)
    if isinstance(job.keep_checkpoints, tuple):
        experiment.keep_frames = frozenset(job.keep_checkpoints)
    start_iter = experiment.n_iters_performed
    progress.write()
    with preemptible(experiment):
        experiment.run()
    progress.write()
    trained = {
        "run_folder": files.record_path(experiment.folder_name),
        "frames": int(experiment.total_frames),
        "max_frames": int(max_frames),
        "start_iter": int(start_iter),
        "iters": int(experiment.n_iters_performed),
    }
    return trained, Path(experiment.folder_name)


def _evaluate_reached(save_folder: Path, job: Job) -> dict[str, Any]:
    """:func:`_evaluate_and_prune` of a run that diverged, at the grid's frames that its last
    checkpoint reached (none: no evaluation)."""
    (folder,) = find_runs(save_folder)
    saved = checkpoints(folder)
    if not saved or job.evaluate_episodes is None:
        return {}
    reached = checkpoint_frames(saved[0])
    kept = job.keep_checkpoints
    if isinstance(kept, tuple):
        kept = tuple(f for f in kept if f <= reached)
    return _evaluate_and_prune(folder, dataclasses.replace(job, keep_checkpoints=kept))


def _evaluate_and_prune(folder: Path, job: Job) -> dict[str, Any]:
    """The grid's ``evaluate_episodes`` and ``keep_checkpoints`` on a trained run: evaluate
    its newest checkpoint (and, with a list of frames, each checkpoint at those frames), then
    delete the checkpoints it is not to keep, so that nothing is deleted before the evaluation
    is written. Returns the evaluation's mean return and seconds for the run's record (nothing
    when the grid does not evaluate)."""
    recorded = {}
    kept = job.keep_checkpoints if isinstance(job.keep_checkpoints, tuple) else ()
    if job.evaluate_episodes is not None:
        begin = time.perf_counter()
        evaluation, _ = evaluate_run(
            folder, episodes=job.evaluate_episodes, trust_run=job.trust_run
        )
        for frames in kept:
            evaluate_run(
                folder, episodes=job.evaluate_episodes, trust_run=job.trust_run, frames=frames
            )
        recorded = {
            "eval_return": evaluation["mean_return"],
            "eval_s": round(time.perf_counter() - begin, 3),
        }
    found = checkpoints(folder)
    if kept:
        missing = sorted(set(kept) - {checkpoint_frames(p) for p in found})
        if missing:
            raise CollabError(
                f"run {folder} has no checkpoint at {missing} frames, which the grid's "
                "keep_checkpoints lists; nothing was deleted."
            )
        for path in found[1:]:
            if checkpoint_frames(path) not in kept:
                remove_checkpoint(path, missing_ok=False)
    elif job.keep_checkpoints != "all":
        for path in found[1:] if job.keep_checkpoints == "final" else found:
            remove_checkpoint(path, missing_ok=False)
    return recorded


class _Progress(Callback):  # type: ignore[misc]
    """Rewrites ``progress.json`` after every collected batch, for the driver's display."""

    def __init__(self, path: Path, max_frames: int):
        super().__init__()
        self.path = path
        self.max_frames = max_frames

    def on_batch_collected(self, batch: Any) -> None:
        self.write()

    def write(self) -> None:
        experiment = self.experiment
        atomic_write_json(
            self.path,
            {
                "frames": int(experiment.total_frames),
                "iters": int(experiment.n_iters_performed),
                "max_frames": int(self.max_frames),
                "pid": os.getpid(),
                "time": time.time(),
            },
        )


def is_locked(path: Path) -> bool:
    """Whether a live process holds the advisory lock on ``path`` (see :func:`_exclusive`)."""
    if not path.is_file():
        return False
    with open(path) as f:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(f.fileno(), fcntl.LOCK_UN)
    return False


@contextlib.contextmanager
def _exclusive(path: Path, timeout_s: float) -> Iterator[None]:
    """Hold an advisory lock on ``path``; the OS lets go of it when the holder dies, so an
    attempt that follows a killed one waits only until that process is gone."""
    deadline = time.monotonic() + timeout_s
    with open(path, "a") as f:
        while True:
            try:
                fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    raise CollabError(
                        f"run folder {path.parent} is locked by another process after "
                        f"{timeout_s:.0f} s; is another sweep running it?"
                    ) from None
                time.sleep(0.2)
        try:
            yield
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


@contextlib.contextmanager
def _output_to(path: Path) -> Iterator[None]:
    """Send stdout and stderr (BenchMARL's tqdm bar and prints, torchrl's log handler) to the
    run's log file."""
    handlers = [
        h
        for h in logging.getLogger("torchrl").handlers
        if isinstance(h, logging.StreamHandler) and not isinstance(h, logging.FileHandler)
    ]
    log = open(path, "a", buffering=1)  # noqa: SIM115 (closed below, whatever it holds)
    try:
        with contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
            streams = [h.setStream(log) for h in handlers]
            try:
                yield
            finally:
                for handler, stream in zip(handlers, streams, strict=True):
                    if stream is not None:
                        try:
                            handler.setStream(stream)
                        except OSError:  # its flush of the log, on a full disk
                            handler.stream = stream
    finally:
        with contextlib.suppress(OSError):  # on a full disk, the last lines are lost
            log.close()
