"""The Slurm executor (:class:`SlurmExecutor`) and what each of its jobs runs (:func:`run_job`,
through :mod:`collabmarl.slurm_job`); the design, the files and a job's life are in
:mod:`collabmarl.sweep.slurm`."""

from __future__ import annotations

import math
import os
import shutil
import signal
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import asdict
from pathlib import Path
from types import FrameType
from typing import IO, Any

from collabmarl.atomic import atomic_write_text, remove_dead_temporaries
from collabmarl.errors import CollabError, brief
from collabmarl.sweep.executors import Executor, crash_result
from collabmarl.sweep.grid import RunSpec
from collabmarl.sweep.slurm import (
    ACTIVE_STATES,
    LAUNCH_FAILED,
    RECORD,
    SCRIPT,
    QueuedJob,
    SlurmOptions,
    SlurmRecord,
    job_name,
    job_result,
    measured_iteration_s,
    parse_time,
    queue,
    script_text,
    seen,
    slurm,
)
from collabmarl.sweep.status import RunFiles
from collabmarl.sweep.worker import Job

__all__ = ["SlurmExecutor", "run_job"]


class SlurmExecutor(Executor):
    """Each run is one ``sbatch`` job (see the module's docstring for its life).

    Args:
        options: partition, time limit, memory, account, QOS, extra arguments.
        max_retries: resubmissions of a run whose job ended without a record, per sitting.
        detach: return once every run is submitted or adopted, without waiting for them.
        poll_s: seconds between ``squeue`` polls.
        python: the interpreter the jobs run (default: this one; on a cluster it must be on a
            file system every node sees, as the sweep folder must).
        stream: where notes go (stderr).
    """

    name = "slurm"

    def __init__(
        self,
        options: SlurmOptions | None = None,
        *,
        max_retries: int = 3,
        detach: bool = False,
        poll_s: float = 5.0,
        python: str | None = None,
        stream: IO[str] | None = None,
    ):
        if max_retries < 0:
            raise CollabError(f"--max-retries={max_retries} must be >= 0.")
        self.options = options or SlurmOptions()
        self.max_retries = max_retries
        self.detach = detach
        self.poll_s = poll_s
        self.python = python or sys.executable
        self.stream = stream
        self.submitted: list[str] = []
        """Job ids this executor submitted, in order."""
        self.adopted: dict[str, str] = {}
        """Jobs of earlier sittings it found queued or running and watches: job id -> the
        sitting that submitted it."""

    def check(self, runs: Sequence[RunSpec], sweep_dir: Path) -> None:
        """Refuse, before anything is submitted: no ``sbatch``, a controller that does not
        answer, an unknown partition, a time limit shorter than one iteration as measured in
        this sweep, or settings ``sbatch --test-only`` rejects."""
        for tool in ("sbatch", "squeue", "scontrol"):
            if shutil.which(tool) is None:
                raise CollabError(
                    f"--executor slurm needs Slurm's {tool}, which is not on PATH; run on a "
                    "login node of the cluster (or `module load slurm`), or use --executor "
                    "ray or local."
                )
        ping = slurm(["scontrol", "ping"], check=False)
        if ping.returncode != 0 or "UP" not in ping.stdout:
            said = (ping.stdout + ping.stderr).strip() or f"exit {ping.returncode}"
            raise CollabError(
                f"the Slurm controller does not answer (scontrol ping: {said}); nothing was "
                "submitted. Check SLURM_CONF and that slurmctld runs, then rerun."
            )
        if self.options.partition is not None:
            found = slurm(["scontrol", "show", "partition", self.options.partition], check=False)
            if found.returncode != 0:
                names = slurm(["sinfo", "-h", "-o", "%R"], check=False).stdout.split()
                raise CollabError(
                    f"--partition={self.options.partition!r} is not a partition of this "
                    f"cluster; it has {', '.join(sorted(set(names))) or 'none'}. Nothing was "
                    "submitted."
                )
        if self.options.time is not None:
            limit = parse_time(self.options.time)
            measured = measured_iteration_s(sweep_dir, runs)
            slow = [(s, run_id) for run_id, s in measured.items() if s >= limit]
            if slow:
                seconds, run_id = max(slow)
                raise CollabError(
                    f"--time={self.options.time} ({limit:.0f} s) is shorter than one iteration "
                    f"of run {run_id}, measured at {seconds:.0f} s in this sweep: its jobs "
                    "would never reach a checkpoint. Ask for more time; nothing was submitted."
                )
        if runs:
            folder = RunFiles.of(sweep_dir, runs[0].run_id).folder  # the script on stdin
            test = slurm(
                [*self._sbatch_args(runs[0], sweep_dir), "--test-only"],
                check=False, input_script=script_text(self.python, folder),
            )  # fmt: skip
            if test.returncode != 0:
                raise CollabError(
                    f"sbatch refuses the sweep's settings: {test.stderr.strip()}; nothing was "
                    "submitted. Fix --partition, --time, --mem, --account, --qos or --sbatch-arg."
                )

    def run(self, runs: Sequence[RunSpec], job: Job) -> Iterator[tuple[RunSpec, dict[str, Any]]]:
        sweep_dir = Path(job.sweep_dir)
        live = queue()
        watched: dict[str, SlurmRecord] = {}  # run id -> its job
        for run in runs:
            # What a driver killed while it wrote a job's record or script left: only drivers
            # write them, and this one holds the sweep's lock.
            folder = RunFiles.of(sweep_dir, run.run_id).folder
            remove_dead_temporaries(folder, only=(RECORD, SCRIPT))
            record = self._adopt(run, sweep_dir, live)
            if record is None:
                record = self._submit(run, job, tries=1)
            watched[run.run_id] = record
        if self.detach:
            return
        by_id = {run.run_id: run for run in runs}
        while watched:
            time.sleep(self.poll_s)
            try:
                live = queue()
            except CollabError as err:  # the controller is away for a while: jobs go on
                self._note(f"{err}; polling again in {self.poll_s:g} s")
                continue
            for run_id, record in list(watched.items()):
                queued = live.get(record.job_id)
                files = RunFiles.of(sweep_dir, run_id)
                held = queued is not None and queued.reason == LAUNCH_FAILED
                if queued is not None and queued.state in ACTIVE_STATES and not held:
                    if queued.state != record.state:
                        watched[run_id] = seen(record, files, queued.state)
                    continue
                ended = seen(record, files, queued.state if queued else record.state)
                how = f"failed to launch ({LAUNCH_FAILED})" if held else f"ended {ended.state}"
                result = job_result(ended, files)
                if ended.state == "CANCELLED":  # left for the next driver, as scancel meant
                    result = result or {"state": "pending", "start": ended.submitted}
                elif result is None or (
                    result["state"] == "pending" and not result.get("disk_full")
                ):
                    # Died without a record, never started, or stopped by a signal that was
                    # not a cancel and did not requeue it (a time limit, a preemption): again,
                    # from its checkpoint. A full disk is not retried: it stops the sitting
                    # (run_sweep). In case Slurm still holds the job (a requeue in flight, a
                    # launch failure): cancelled first, never two jobs.
                    slurm(["scancel", ended.job_id], check=False)
                    if ended.tries <= self.max_retries:
                        self._note(
                            f"job {ended.job_id} of run {run_id} {how} before the run ended; "
                            "resubmitting it"
                        )
                        watched[run_id] = self._submit(by_id[run_id], job, tries=ended.tries + 1)
                        continue
                    out = files.folder / f"slurm-{ended.job_id}.out"
                    result = result or crash_result(
                        f"Slurm job {ended.job_id} {how} without a record, {ended.tries} "
                        f"times; Slurm's output: {out}"
                        + ("; the slurmd log of its node says why" if held else "")
                    )
                del watched[run_id]
                yield by_id[run_id], result

    def adopted_sessions(self) -> set[str]:
        return set(self.adopted.values())

    def _adopt(
        self, run: RunSpec, sweep_dir: Path, live: dict[str, QueuedJob]
    ) -> SlurmRecord | None:
        """The run's job that is still queued or running, if any: from its record, or by its
        job name (a driver killed between ``sbatch`` and writing the record)."""
        files = RunFiles.of(sweep_dir, run.run_id)
        record = SlurmRecord.read(files.folder)
        queued = live.get(record.job_id) if record is not None else None
        if record is not None and queued is not None and queued.state in ACTIVE_STATES:
            self.adopted[record.job_id] = record.session
            return seen(record, files, queued.state)
        name = job_name(sweep_dir, run.run_id)
        orphans = [i for i, q in live.items() if q.name == name and q.state in ACTIVE_STATES]
        if not orphans:
            return None
        # Without its record the job's settings are unknown: cancel it and start afresh.
        slurm(["scancel", *orphans], check=False)
        self._note(
            f"cancelled job(s) {', '.join(orphans)} of run {run.run_id}, which had no record "
            "(a driver was killed while submitting); resubmitting the run"
        )
        return None

    def _submit(self, run: RunSpec, job: Job, *, tries: int) -> SlurmRecord:
        sweep_dir = Path(job.sweep_dir)
        files = RunFiles.of(sweep_dir, run.run_id)
        files.folder.mkdir(parents=True, exist_ok=True)
        script = files.folder / SCRIPT
        text = script_text(self.python, files.folder, trust_run=job.trust_run)
        atomic_write_text(script, text, "a Slurm batch script")
        submitted = time.time()
        out = slurm([*self._sbatch_args(run, sweep_dir), str(script)])
        job_id = out.stdout.strip().split(";")[0]
        if not job_id.isdigit():
            raise CollabError(f"sbatch answered {brief(out.stdout)}, not a job id.")
        record = SlurmRecord(
            job_id=job_id, submitted=submitted, session=job.session, run=asdict(run),
            job={k: v for k, v in asdict(job).items() if k != "trust_run"}, tries=tries,
        )  # fmt: skip
        record.write(files.folder)
        self.submitted.append(job_id)
        return record

    def _sbatch_args(self, run: RunSpec, sweep_dir: Path) -> list[str]:
        o = self.options
        folder = RunFiles.of(sweep_dir, run.run_id).folder
        args = [
            "sbatch", "--parsable", f"--job-name={job_name(sweep_dir, run.run_id)}",
            f"--output={folder}/slurm-%j.out", "--open-mode=append", "--requeue",
            f"--signal=B:USR1@{o.warn_s}", "--nodes=1", "--ntasks=1",
            f"--cpus-per-task={max(1, math.ceil(run.num_cpus))}", f"--chdir={folder}",
        ]  # fmt: skip
        if run.num_gpus:
            args.append(f"--gpus={math.ceil(run.num_gpus)}")
        for flag, value in (("partition", o.partition), ("time", o.time), ("mem", o.mem),
                            ("account", o.account), ("qos", o.qos)):  # fmt: skip
            if value is not None:
                args.append(f"--{flag}={value}")
        return [*args, *o.sbatch_args]

    def _note(self, text: str) -> None:
        print(f"note: {text}", file=self.stream or sys.stderr)


def run_job(
    run_folder: str | Path, warned: threading.Event | None = None, *, trust_run: bool = False
) -> int:
    """What a job runs (:mod:`collabmarl.slurm_job`): the run in ``run_folder``, as its
    ``slurm.json`` says, trusting its stored config only when the job's script says so
    (``trust_run``, from ``collab benchmark run --trust-run``; never from the file).

    USR1 (Slurm's warning before the time limit) checkpoints the iteration in progress, as
    SIGTERM does, and then requeues this job. Slurm may send it up to a minute early, even
    before training has started: it then waits until training takes SIGTERM. ``warned`` is set
    when USR1 came even earlier, while the job was still importing this module.

    Returns the exit status: 0 done, 1 failed,
    :data:`~collabmarl.experiment.preemption.PREEMPTED_EXIT_CODE` stopped by a signal.
    """
    from collabmarl.experiment.preemption import PREEMPTED_EXIT_CODE, Preempted
    from collabmarl.sweep.worker import execute_run

    folder = Path(run_folder).resolve()
    record = SlurmRecord.read(folder)
    if record is None:
        raise CollabError(f"{folder} has no readable {RECORD}; resubmit the sweep.")
    run = record.run_spec()
    if run.run_id != folder.name:
        raise CollabError(f"{folder / RECORD} describes run {run.run_id}, not {folder.name}.")
    warned = warned or threading.Event()
    stopping = threading.Event()

    def stop_once() -> None:
        if not stopping.is_set():
            stopping.set()
            threading.Thread(target=_stop_when_training, daemon=True).start()

    def on_warning(signum: int, frame: FrameType | None) -> None:
        warned.set()
        stop_once()

    signal.signal(signal.SIGUSR1, on_warning)
    if warned.is_set():
        stop_once()
    try:
        result = execute_run(run, record.job_settings(trust_run=trust_run))
    except Preempted:
        job_id = os.environ.get("SLURM_JOB_ID")
        if warned.is_set() and job_id:
            done = slurm(["scontrol", "requeue", job_id], check=False)
            if done.returncode != 0:  # the job's output file says why its run stopped here
                why = done.stderr.strip()
                note = f"collab: scontrol requeue {job_id} failed: {why}; the run is checkpointed"
                print(f"{note} and the next driver resubmits it.", file=sys.stderr)
        return PREEMPTED_EXIT_CODE
    return 0 if result["state"] == "done" else 1


def _stop_when_training(poll_s: float = 0.5) -> None:
    """Send this process SIGTERM once training handles it
    (:func:`~collabmarl.experiment.preemption.preemptible` installs a handler; before that,
    SIGTERM would kill the run without a checkpoint)."""
    while not callable(signal.getsignal(signal.SIGTERM)):
        time.sleep(poll_s)
    os.kill(os.getpid(), signal.SIGTERM)
