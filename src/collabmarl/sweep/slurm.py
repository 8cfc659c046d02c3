"""Runs as Slurm batch jobs: one ``sbatch`` job per run, watched with ``squeue``. This module
holds the records and the Slurm commands (light enough for ``collab benchmark status``);
:mod:`collabmarl.sweep.slurm_executor` holds the executor and what a job runs.

**sbatch, not submitit.** submitit pickles the function it runs, and its result, into the job
folder, and unpickles them on the node and in the driver. This package never unpickles a file
from a run or sweep folder: on a shared file system that folder is anyone's who can write to it.
The worker is already a plain function of a run and a few settings, so a job is a two-line shell
script that runs it on a run folder, and everything it reads is JSON.

**One job per run, not a job array.** A run is requeued, cancelled, adopted and resubmitted on
its own. An array task can be requeued or cancelled alone too, but resubmitting only the runs
that failed needs a new array anyway, whose indices no longer map to the old ones. Arrays pay
off at thousands of runs (a cluster's ``MaxSubmitJobs``); grids here are tens to hundreds.

Files of a run (``SWEEP/runs/<run_id>/``)::

    slurm.sh            the batch script: <python> -m collabmarl.slurm_job <folder>
    slurm.json          the run and sitting settings the script runs, the job id, when it was
                        submitted and by which sitting, and the job state the driver saw last
    slurm-<jobid>.out   what Slurm itself printed for the job (the run's own log is log.txt)

A job's life:

- **submitted** with ``--requeue`` and ``--signal=B:USR1@WARN``, asking for the run's CPUs
  and GPUs and the partition, time limit, memory, account and QOS of :class:`SlurmOptions`;
- **SIGTERM** (``scancel``, preemption, ``scontrol requeue``): the run checkpoints at the end
  of its iteration and stops, recording itself as pending
  (:func:`~collabmarl.sweep.worker.execute_run`); Slurm requeues it if it was a requeue or a
  preemption, and the requeued job resumes from that checkpoint;
- **USR1**, Slurm's warning ``WARN`` seconds before the time limit: the same, and then the job
  requeues itself (``scontrol requeue``), so a run longer than the limit goes on in the next
  allocation;
- the **driver** polls ``squeue`` and yields each run whose job has ended: done or failed, from
  the run's own ``result.json``. A cancelled job is reported as such and left for the next
  driver. A job that ended without a record (killed, out of memory, a node failure) is
  resubmitted, at most ``max_retries`` times (a driver that adopts the job goes on counting
  from its record's ``tries``); the new job resumes from the checkpoint. So is a job its node
  could not start, which Slurm holds, pending, for an administrator (:data:`LAUNCH_FAILED`):
  the driver cancels it first, and a run whose every try failed to launch fails, naming the
  reason, instead of waiting for ever.
- a **new driver** adopts the jobs that are still queued or running (from ``slurm.json``), and
  submits only the runs that have none. A job found only by its name (a driver was killed
  between ``sbatch`` and writing ``slurm.json``) is cancelled and its run submitted again. With
  ``detach`` the driver exits once everything is submitted.
"""

from __future__ import annotations

import hashlib
import math
import re
import shlex
import shutil
import subprocess
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from collabmarl.atomic import atomic_write_json
from collabmarl.errors import CollabError, brief
from collabmarl.sweep.grid import RunSpec
from collabmarl.sweep.status import RunFiles, read_json

if TYPE_CHECKING:
    from collabmarl.sweep.worker import Job

__all__ = [
    "SlurmOptions",
    "SlurmRecord",
    "QueuedJob",
    "LAUNCH_FAILED",
    "ACTIVE_STATES",
    "parse_time",
    "job_name",
    "script_text",
    "seen",
    "job_result",
    "slurm",
    "queue",
    "measured_iteration_s",
    "job_states",
]

ACTIVE_STATES = frozenset(
    {
        "PENDING", "CONFIGURING", "RUNNING", "COMPLETING", "SUSPENDED", "REQUEUED",
        "REQUEUE_FED", "REQUEUE_HOLD", "RESIZING", "SIGNALING", "STAGE_OUT", "STOPPED",
        "RESV_DEL_HOLD", "SPECIAL_EXIT",
    }
)  # fmt: skip
"""Job states (``squeue %T``) of a job that is queued, running or about to run again; every
other state (COMPLETED, FAILED, CANCELLED, TIMEOUT, NODE_FAIL, OUT_OF_MEMORY, PREEMPTED, ...)
is an end."""
LAUNCH_FAILED = "launch failed requeued held"
"""The reason ``squeue %r`` gives for a job whose node could not start it (its slurmd log says
why, e.g. a socket path too long for its spool folder): Slurm requeues it held, PENDING with
priority 0, and it never runs unless someone releases it."""
SCRIPT = "slurm.sh"
RECORD = "slurm.json"
COMMAND_TIMEOUT_S = 60.0
"""How long a Slurm command may take before the controller counts as unreachable."""
_TIME = re.compile(r"(?:(\d+)-)?(\d+)(?::(\d+))?(?::(\d+))?")


@dataclass(frozen=True)
class SlurmOptions:
    """What a sweep asks of Slurm for each run, beside the run's own CPUs and GPUs."""

    partition: str | None = None
    """``--partition``; None: the cluster's default partition."""
    time: str | None = None
    """``--time``, in Slurm's forms (``MM``, ``HH:MM:SS``, ``D-HH:MM``, ...); None: the
    partition's default. A run longer than this requeues itself (see :attr:`warn_s`)."""
    mem: str | None = None
    """``--mem`` per run, e.g. ``8G``; None: the partition's default."""
    account: str | None = None
    """``--account``."""
    qos: str | None = None
    """``--qos``."""
    sbatch_args: tuple[str, ...] = ()
    """Further ``sbatch`` arguments, as given, e.g. ``("--constraint=avx2",)``."""
    warn_s: int = 120
    """Seconds before the time limit at which Slurm sends USR1: the run checkpoints at the end
    of its iteration and requeues itself. It must exceed one iteration's time."""

    def __post_init__(self) -> None:
        if self.warn_s < 1:
            raise CollabError(f"--time-warning={self.warn_s} must be at least 1 second.")
        if self.time is not None and parse_time(self.time) <= self.warn_s:
            raise CollabError(
                f"--time-warning={self.warn_s} s is not shorter than --time={self.time}: "
                "Slurm would warn the job before it started. Ask for a longer --time or a "
                "shorter --time-warning."
            )


def parse_time(text: str) -> float:
    """Seconds in a Slurm time limit: ``MM``, ``MM:SS``, ``HH:MM:SS``, ``D-HH``, ``D-HH:MM`` or
    ``D-HH:MM:SS``; ``UNLIMITED`` and ``INFINITE`` are ``inf`` (the forms of ``man sbatch``).

    >>> parse_time("90"), parse_time("1:30"), parse_time("2:00:00"), parse_time("1-12")
    (5400.0, 90.0, 7200.0, 129600.0)
    """
    if text.strip().upper() in ("UNLIMITED", "INFINITE"):
        return math.inf
    match = _TIME.fullmatch(text.strip())
    if match is None:
        raise CollabError(
            f"--time={brief(text)} is not a Slurm time limit; use MM, MM:SS, HH:MM:SS, "
            "D-HH, D-HH:MM or D-HH:MM:SS, e.g. 4:00:00."
        )
    days, a, b, c = (None if g is None else int(g) for g in match.groups())
    if days is not None:  # D-HH, D-HH:MM, D-HH:MM:SS
        return float(days * 86400 + (a or 0) * 3600 + (b or 0) * 60 + (c or 0))
    if c is not None:  # HH:MM:SS
        return float((a or 0) * 3600 + (b or 0) * 60 + c)
    return float((a or 0) * 60 + (b or 0))  # MM, MM:SS


@dataclass(frozen=True)
class SlurmRecord:
    """``runs/<run_id>/slurm.json``: what a job runs, and what the driver knows of it."""

    job_id: str
    submitted: float
    """Unix time of the submission, on the driver's clock."""
    session: str
    """The sitting that submitted it (its attempts carry this session)."""
    run: dict[str, Any]
    """The :class:`~collabmarl.sweep.grid.RunSpec`, as data."""
    job: dict[str, Any]
    """The sitting's :class:`~collabmarl.sweep.worker.Job`, as data, without ``trust_run``:
    that opt-in travels in the job's script (:func:`script_text`), which sbatch copies when it
    submits, never in this file, which anyone who can write to the sweep folder can edit."""
    state: str = "PENDING"
    """The job state the driver saw last."""
    tries: int = 1
    """Jobs submitted for the run, this one included, since a sitting first submitted it
    (a driver that adopts the job goes on counting from here)."""

    @classmethod
    def read(cls, folder: Path) -> SlurmRecord | None:
        """The record in ``folder``, None when there is none or it does not parse."""
        try:
            data = read_json(folder / RECORD)
            return None if data is None else cls(**data)
        except (ValueError, TypeError):
            return None

    def write(self, folder: Path) -> None:
        atomic_write_json(folder / RECORD, asdict(self))

    def run_spec(self) -> RunSpec:
        values = dict(self.run)
        for key in ("overrides", "execution"):
            values[key] = tuple(values[key])
        return RunSpec(**values)

    def job_settings(self, *, trust_run: bool) -> Job:
        """The sitting's Job, with ``trust_run`` as the job's script says (a ``trust_run`` in
        the file is ignored)."""
        from collabmarl.sweep.worker import Job

        values = {k: v for k, v in self.job.items() if k != "trust_run"}
        if isinstance(values.get("keep_checkpoints"), list):
            values["keep_checkpoints"] = tuple(values["keep_checkpoints"])
        return Job(**values, trust_run=trust_run)


def job_name(sweep_dir: str | Path, run_id: str) -> str:
    """A run's Slurm job name: ``collab-<8 hex of the sweep folder>-<run id>``, so that two
    sweep folders of the same grid do not adopt each other's jobs."""
    digest = hashlib.sha256(str(Path(sweep_dir).resolve()).encode()).hexdigest()[:8]
    return f"collab-{digest}-{run_id}"


TRUST_FLAG = "--trust-run"
"""The job's flag for ``collab benchmark run --trust-run`` (:mod:`collabmarl.slurm_job`)."""


def script_text(python: str, folder: Path, *, trust_run: bool = False) -> str:
    """A run's batch script: ``python -m collabmarl.slurm_job [--trust-run] FOLDER``."""
    flag = f"{TRUST_FLAG} " if trust_run else ""
    return (
        "#!/bin/bash\n"
        "# Written by collab benchmark run --executor slurm: one run of a sweep.\n"
        f"exec {shlex.quote(python)} -m collabmarl.slurm_job {flag}"
        f"{shlex.quote(str(folder))}\n"
    )


def seen(record: SlurmRecord, files: RunFiles, state: str) -> SlurmRecord:
    """``record`` with the job state the driver saw, written back when it changed."""
    if state == record.state:
        return record
    record = replace(record, state=state)
    record.write(files.folder)
    return record


def job_result(record: SlurmRecord, files: RunFiles) -> dict[str, Any] | None:
    """The result the run recorded in this job (done, failed, or pending after a SIGTERM), or
    None when no attempt of this job wrote one. An attempt names its job (``slurm_job``, from
    ``SLURM_JOB_ID``), so no clock of the node is compared with the driver's."""
    attempts = files.read_attempts()
    if not attempts or attempts[-1].get("slurm_job") != record.job_id:
        return None
    return files.current_result(attempts)


def slurm(
    command: list[str], *, check: bool = True, input_script: str | None = None
) -> subprocess.CompletedProcess[str]:
    """Run a Slurm command; with ``check``, a failure is a CollabError quoting its stderr."""
    try:
        done = subprocess.run(
            command, capture_output=True, text=True, timeout=COMMAND_TIMEOUT_S,
            input=input_script,
        )  # fmt: skip
    except subprocess.TimeoutExpired:
        raise CollabError(
            f"{command[0]} took over {COMMAND_TIMEOUT_S:.0f} s: the Slurm controller does not "
            "answer."
        ) from None
    if check and done.returncode != 0:
        raise CollabError(f"{' '.join(command[:2])} failed: {done.stderr.strip()}")
    return done


class QueuedJob(NamedTuple):
    """A job as ``squeue`` lists it."""

    state: str
    """``%T``: PENDING, RUNNING, COMPLETED, ..."""
    name: str
    """``%j``."""
    reason: str = ""
    """``%r``: why it waits or how it ended (``None`` when nothing holds it)."""


def queue() -> dict[str, QueuedJob]:
    """The user's jobs that the controller knows, queued, running or recently ended, by id.
    ``--me``: on a shared cluster the whole queue is other people's too, and a job of theirs
    must never be taken for one of this sweep's."""
    out = slurm(["squeue", "--me", "-h", "-t", "all", "-o", "%i|%T|%r|%j"]).stdout
    jobs = {}
    for line in out.splitlines():
        job_id, state, reason, name = line.split("|", 3)
        jobs[job_id.strip()] = QueuedJob(state.strip(), name.strip(), reason.strip())
    return jobs


def measured_iteration_s(sweep_dir: str | Path, runs: Sequence[RunSpec]) -> dict[str, float]:
    """Each run's seconds per iteration as its latest attempt measured them, start-up included
    (``progress.json`` against ``attempts.jsonl``); a run not measured takes the slowest of the
    measured runs of its task and algorithm. Runs with neither are left out."""
    own: dict[str, float] = {}
    for run in runs:
        files = RunFiles.of(sweep_dir, run.run_id)
        attempts, progress = files.read_attempts(), read_json(files.progress)
        if not attempts or not progress:
            continue
        done = int(progress.get("iters", 0)) - int(attempts[-1].get("start_iter", 0))
        if done > 0 and progress.get("time", 0) > attempts[-1]["start"]:
            own[run.run_id] = (progress["time"] - attempts[-1]["start"]) / done
    slowest: dict[tuple[str, str], float] = {}
    for run in runs:
        if run.run_id in own:
            key = (run.task, run.algorithm)
            slowest[key] = max(slowest.get(key, 0.0), own[run.run_id])
    return {
        run.run_id: own.get(run.run_id, slowest.get((run.task, run.algorithm), 0.0))
        for run in runs
        if run.run_id in own or (run.task, run.algorithm) in slowest
    }


def job_states(sweep_dir: str | Path, run_ids: Sequence[str]) -> dict[str, str]:
    """Each run's Slurm job as ``collab benchmark status`` shows it: ``JOBID STATE``, live from
    ``squeue`` when it answers and still lists the job (with Slurm's reason when its launch
    failed), else the state the driver saw last, marked ``(last seen)`` (Slurm forgets an ended
    job after its ``MinJobAge``). Runs never submitted to Slurm are left out."""
    records = {
        run_id: record
        for run_id in run_ids
        if (record := SlurmRecord.read(RunFiles.of(sweep_dir, run_id).folder)) is not None
    }
    if not records:
        return {}
    try:
        live = queue() if shutil.which("squeue") else None
    except CollabError:
        live = None
    shown = {}
    for run_id, record in records.items():
        if live is None or record.job_id not in live:
            shown[run_id] = f"{record.job_id} {record.state} (last seen)"
        else:
            job = live[record.job_id]
            held = f" ({job.reason})" if job.reason == LAUNCH_FAILED else ""
            shown[run_id] = f"{record.job_id} {job.state}{held}"
    return shown
