"""A storm of faults on a sweep, then checks that nothing was lost or done twice (issue 38 §1).

A grid of short runs (by default 12: MAPPO on balance, variants none, c and a, seeds 0-3;
three iterations each, a checkpoint every iteration, BenchMARL's evaluation every iteration
and one ``collab evaluate`` of the final policy) is run by ``collab benchmark run`` on an
executor (``--executor``: local, ray, slurm, or all three one after another), while a seeded
schedule of faults hits it at random points of its progress. On every executor:

- ``driver SIGKILL``: the driver's process group is killed, however far it got;
- ``driver SIGTERM``: the driver checkpoints its iteration and exits (143); it gets
  :data:`TERM_GRACE_S` seconds, then SIGKILL (one that goes on and ends the sweep, exit 0,
  swallowed the signal: a problem);
- ``second driver``: the same command again while the driver runs: it must be refused
  (exit 2, naming the driver), or, if the first died meanwhile, it takes over;
- ``disk full`` (as root only, where the sweep folder is a tmpfs of its own): a filler leaves
  a few bytes to a few hundred KiB free for one to five seconds; the driver stops with exit 2
  and the harness restarts it once the space is back, as a user would.

With the local executor the runs train in the driver's own process, so a fault to the driver
is a fault to the worker too. On Ray (a head and a second node on 127.0.0.1, one CPU each,
:class:`RayTarget`; the drivers join it with ``--address``) the runs train in ``ray::`` worker
processes, and the storm adds:

- ``worker SIGKILL`` / ``worker SIGTERM``: to the worker that trains a run (Ray retries a dead
  one; one stopped by SIGTERM checkpoints and is pending for the next driver);
- ``node lost``: the second node's raylet is SIGKILLed, its workers die with it, and a new node
  joins, so that the cluster keeps two.

On Slurm (the single-node cluster in its network namespace, :class:`SlurmTarget`; drivers and
Slurm commands run in that namespace) each run is a batch job, and the storm adds:

- ``step SIGKILL`` / ``step SIGTERM``: to a job step's process (``collabmarl.slurm_job``);
- ``requeue``: ``scontrol requeue`` of a running job (SIGTERM, then it runs again); the harness
  lets a requeued job start at once, where Slurm would hold it back for minutes;
- ``slurmd SIGKILL``: ``slurmd`` is killed and started again :attr:`Fault.hold` seconds later.

A fault to a worker, a job step or a running job waits up to :data:`VICTIM_WAIT_S` for one to
be there (else it is counted as missed). The Ray and Slurm drivers get ``--max-retries``
:data:`MAX_RETRIES`. Whenever the driver is gone the harness starts it again with the
same command. A sweep that collects no new frame for :data:`STALL_S` is given up, a problem that
quotes what the target knows of its jobs (on Slurm, their states, reasons and slurmd's log: so
it was found that every job of a cluster in a deep folder failed to launch). The seed and the
whole schedule are printed first, so that a failure replays.

Each fault is due once the sweep's progress (the frames its runs have collected at least once,
over all the frames of the grid: :meth:`Storm.progress`) has reached the fault's
:attr:`Fault.at` and :attr:`Fault.gap` seconds have passed since the fault before, or at once
when the fault is late (the sweep had passed its point before the step it is at now). So the
faults that fall on one step of the progress (several in one iteration, or a driver killed again
before its run got past its checkpoint) are a gap apart, and as every ``at`` is below 1, none is
left when the sweep is done, however fast the machine; a replay on a slower machine hits the
same points of the runs.

At the end it checks, and prints as a table:

- every run done (``collab benchmark status``'s records);
- each training iteration's row present exactly once in every csv (steps 0..n-1, frames
  increasing by one batch), each evaluation once in the marl-eval json (one ``step_k`` per
  evaluation frame, each once) and once in the eval csvs, ``collab_eval.json`` of the final
  checkpoint;
- checkpoint frames increasing with no gap, ending at the budget, each passing its record;
- no temporary or partial file left (``.name.XXXXXXXX``, ``*.partial``), none set aside
  (``*.damaged``: nothing here damages a file, so one would be a torn write);
- no run trained twice at once: no attempt's process wrote the run's progress once the next
  attempt's line was there (:class:`Watcher`); with the local executor, moreover, each
  attempt's process (a driver this harness started, and recorded the exit of) is gone before
  the run's next attempt starts;
- ``collab report`` over the sweep succeeds;

and, beside it, the faults injected per kind, the frames collected again because of them (what
each killed attempt had collected past the checkpoint its successor resumed from), and the wall
time against a fault-free sweep of the same grid in the same sitting.

Usage: .venv/bin/python benchmarks/chaos_sweep.py [--executor local|ray|slurm|all ...]
       [--seed 0] [--faults 50] [--mean-gap 5] [--seeds 4] [--iters 3] [--no-baseline]
       [--keep DIR]

(Slurm and the full disk need root.)
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

DRIVER_KINDS = ("driver SIGKILL", "driver SIGTERM", "second driver")
DISK_FULL = "disk full"
KINDS = (*DRIVER_KINDS, DISK_FULL)
"""The local executor's faults (its runs train in the driver)."""
RAY_KINDS = ("worker SIGKILL", "worker SIGTERM", "node lost")
"""Faults of the Ray executor beside the driver's: a signal to a ``ray::`` trainer process, and
the second node's raylet SIGKILLed (a node is started again, so the cluster keeps two)."""
SLURM_KINDS = ("step SIGKILL", "step SIGTERM", "requeue", "slurmd SIGKILL")
"""Faults of the Slurm executor beside the driver's: a signal to a job step's process,
``scontrol requeue`` of a running job, and ``slurmd`` SIGKILLed (started again after
:attr:`Fault.hold` seconds)."""
EXECUTORS = ("local", "ray", "slurm")
TERM_GRACE_S = 300.0
"""How long a driver gets to checkpoint its iteration after SIGTERM (a loaded machine is slow)."""
EXPECTED_EXITS = (0, 2, -signal.SIGKILL, 128 + signal.SIGTERM, -signal.SIGTERM)
"""Done; stopped (a full disk, or refused beside another driver); killed; SIGTERM in training
(checkpointed, 143); SIGTERM outside training (start-up, evaluation: its default action, as
nothing there is half-written; the Slurm driver, whose jobs go on without it)."""
TMPFS = "256m"
BATCH = 200
"""Frames per iteration of the smoke preset, and the checkpoint and evaluation interval."""
TEMPORARY = re.compile(r"^\..+\.[A-Za-z0-9_]{8}$|\.partial$")
"""Names of files written atomically before their rename (:mod:`collabmarl.atomic`)."""
LAST_AT = 0.9
"""The latest progress point a seeded schedule draws (:func:`schedule`)."""
MAX_RETRIES = 1000
"""``--max-retries`` of the Ray and Slurm drivers: a storm kills one run's worker more often
than any cluster would, and a run that used up its retries would be recorded failed."""
VICTIM_WAIT_S = 600.0
"""How long a fault to a worker, a job step or a running job waits for one to be there (a
run's process writes its attempt only once it has imported torch and BenchMARL: minutes on
a loaded machine)."""
STALL_S = 900.0
"""How long the sweep may go without collecting a frame for the first time before the storm
gives up on it (a problem, with what the target can tell of its jobs): longer than a victim is
waited for, far shorter than a test's timeout, which would say nothing of why."""
RAY_START_TRIES = 3
"""Starts of a Ray node before the storm gives up (:meth:`RayTarget._add_node`)."""
SAMPLE_S = 0.2
"""Seconds between the watcher's looks at every run's attempts and progress."""
CLI = (sys.executable, "-m", "collabmarl.cli")


def grid_of(seeds: int, iters: int, variants: tuple[str, ...] = ("none", "c", "a")) -> dict:
    """The storm's grid as YAML data: ``len(variants) * seeds`` runs of ``iters`` iterations."""
    return {
        "name": "chaos",
        "experiment": "smoke",
        "tasks": ["vmas/balance"],
        "algorithms": ["mappo"],
        "variants": list(variants),
        "seeds": list(range(seeds)),
        "overrides": [f"experiment.max_n_iters={iters}"],
        "checkpoint_interval": BATCH,
        "evaluate_episodes": 2,
    }


def schedule(seed: int, faults: int, mean_gap: float, kinds: tuple[str, ...]) -> list[Fault]:
    """``faults`` faults of ``kinds`` from ``seed`` alone, at progress points drawn
    ``uniform(0,`` :data:`LAST_AT` ``)`` and sorted, each with a gap of ``uniform(0, 2 *
    mean_gap)`` seconds after the fault before (unless it is late: :func:`_due`).

    >>> [(f.kind, round(f.at, 2), round(f.gap, 1))
    ...  for f in schedule(0, 2, 10.0, ("driver SIGKILL",))]
    [('driver SIGKILL', 0.32, 16.9), ('driver SIGKILL', 0.8, 10.2)]
    """
    rng = random.Random(seed)
    drawn = []
    for _ in range(faults):
        gap = rng.uniform(0, 2 * mean_gap)
        kind = rng.choice(kinds)
        drawn.append((kind, gap, rng.choice((0, 4096, 65536, 524288)), rng.uniform(1, 5)))
    ats = sorted(rng.uniform(0, LAST_AT) for _ in range(faults))
    return [Fault(kind, gap, leave=leave, hold=hold, at=at)
            for (kind, gap, leave, hold), at in zip(drawn, ats, strict=True)]  # fmt: skip


@dataclass(frozen=True)
class Fault:
    kind: str
    gap: float
    """Seconds after the previous fault (or the first start), unless the fault is late
    (:func:`_due`)."""
    leave: int = 0
    """``disk full``: bytes left free."""
    hold: float = 0.0
    """``disk full``: seconds the disk stays full; ``slurmd SIGKILL``: seconds it stays down.
    Its fraction also picks the victim of a fault to a worker or a job (:func:`_pick`)."""
    at: float = 0.0
    """The sweep's progress (:meth:`Storm.progress`, in [0, 1)) at or after which it comes."""

    def describe(self) -> str:
        if self.kind == DISK_FULL:
            return f"{self.kind}: {self.leave:,} B left for {self.hold:.1f} s"
        if self.kind == "slurmd SIGKILL":
            return f"{self.kind}: down for {self.hold:.1f} s"
        return self.kind

    def __post_init__(self) -> None:
        if not 0 <= self.at < 1:
            raise ValueError(f"a fault's progress point must be in [0, 1), not {self.at}: at 1 "
                             "the sweep is done")  # fmt: skip


@dataclass
class Driver:
    """One ``collab benchmark run`` this harness started."""

    proc: subprocess.Popen  # type: ignore[type-arg]
    started: float
    err: Path
    ended: float | None = None

    @property
    def pid(self) -> int:
        return self.proc.pid


@dataclass
class Storm:
    """What happened: the drivers, the faults delivered and what each found, and what the
    watcher (:class:`Watcher`) saw of every run's attempts."""

    executor: str = "local"
    drivers: list[Driver] = field(default_factory=list)
    delivered: Counter[str] = field(default_factory=Counter)
    missed: Counter[str] = field(default_factory=Counter)
    """Faults to a worker, a job step or a running job that found none for
    :data:`VICTIM_WAIT_S` seconds, or before the sweep ended."""
    undelivered: int = 0
    """Faults of the schedule still to come when the sweep ended."""
    exits: Counter[str] = field(default_factory=Counter)
    problems: list[str] = field(default_factory=list)
    """Faults that did not go as they should (a second driver let in, an odd exit)."""
    attempt_seen: dict[tuple[str, int], float] = field(default_factory=dict)
    """(run id, attempt index) -> when the watcher first saw the attempt's line (after the
    attempt took the run's lock and wrote it)."""
    wrote: dict[tuple[str, int], tuple[float, int]] = field(default_factory=dict)
    """(run id, pid) -> the latest time that process wrote the run's progress, and the most
    frames it had collected then."""
    runs: int = 0
    """Runs in the grid."""
    budget: int = 0
    """Frames of each run (from the first progress seen)."""
    wall_s: float = 0.0

    def progress(self) -> float:
        """The frames the runs have collected at least once (the most any attempt of each
        reached), over all the frames of the grid; 0 before any run has written progress."""
        if not self.runs or not self.budget:
            return 0.0
        reached: dict[str, int] = {}
        for (run_id, _), (_, frames) in list(self.wrote.items()):
            reached[run_id] = max(reached.get(run_id, 0), frames)
        return sum(reached.values()) / (self.runs * self.budget)


class Watcher(threading.Thread):
    """Every :data:`SAMPLE_S` seconds, each run's attempt lines (when each first appeared) and
    its ``progress.json`` (which process wrote it, when, at how many frames): what the checks
    of no run trained twice at once and of the frames collected again are made of, whichever
    process (a driver, a Ray worker, a Slurm job) trains the run."""

    def __init__(self, sweep: Path, storm: Storm):
        super().__init__(name="chaos-watcher", daemon=True)
        self.sweep = sweep
        self.storm = storm
        self.halt = threading.Event()

    def run(self) -> None:
        while not self.halt.wait(SAMPLE_S):
            self.look()

    def stop(self) -> None:
        self.halt.set()
        self.join()
        self.look()

    def look(self) -> None:
        from collabmarl.errors import CollabError
        from collabmarl.runs import read_jsonl
        from collabmarl.sweep.status import read_json

        runs = self.sweep / "runs"
        for folder in sorted(runs.iterdir()) if runs.is_dir() else []:
            try:
                attempts = read_jsonl(folder / "attempts.jsonl")
                progress = read_json(folder / "progress.json")
            except (OSError, ValueError, CollabError):
                continue
            now = time.time()  # after the read: never before the line was written
            for k in range(len(attempts)):
                self.storm.attempt_seen.setdefault((folder.name, k), now)
            if progress:
                self.storm.budget = self.storm.budget or int(progress["max_frames"])
                key = (folder.name, int(progress["pid"]))
                t, frames = self.storm.wrote.get(key, (0.0, 0))
                self.storm.wrote[key] = (max(t, progress["time"]), max(frames, progress["frames"]))


class Target:
    """Where the storm's drivers send the runs (here: the local executor), and the faults
    only it has."""

    name = "local"
    kinds: tuple[str, ...] = DRIVER_KINDS

    def command(self, grid: Path, sweep: Path) -> list[str]:
        """The driver's command: the same every time."""
        return [*CLI, "benchmark", "run", str(grid), "--out", str(sweep), "--executor",
                self.name, "--no-progress", *self.options()]  # fmt: skip

    def options(self) -> list[str]:
        return []

    def env(self) -> dict[str, str] | None:
        return None

    def deliver(self, fault: Fault, sweep: Path, later: list[tuple[float, Any]]) -> bool:
        """Deliver a fault of this executor's own; False: nothing to hit yet (try again).
        ``later`` takes ``(monotonic time, action)`` pairs to run then (a daemon's restart)."""
        raise ValueError(f"the {self.name} executor has no fault {fault.kind!r}")

    def tick(self, sweep: Path) -> None:
        """Called on every turn of the storm's loop."""

    def describe(self, sweep: Path) -> str:
        """What the target can tell of the sweep's runs when it has stalled."""
        return ""


class RayTarget(Target):
    """A head and a second node on 127.0.0.1 (:class:`~collabmarl.sweep.local_cluster.
    LoopbackCluster`), each with one CPU; the drivers join it with ``--address``."""

    name = "ray"
    kinds = (*DRIVER_KINDS, *RAY_KINDS)

    def __init__(self, cluster: Any):
        self.cluster = cluster
        self.second = self._add_node()

    def options(self) -> list[str]:
        return ["--address", self.cluster.address, "--max-retries", str(MAX_RETRIES)]

    def env(self) -> dict[str, str] | None:
        return dict(self.cluster.driver_env())

    def deliver(self, fault: Fault, sweep: Path, later: list[tuple[float, Any]]) -> bool:
        if fault.kind == "node lost":  # and a new one joins, so that the cluster keeps two
            self.cluster.kill_node(self.second)
            self.second = self._add_node()
            return True
        if fault.kind in ("worker SIGKILL", "worker SIGTERM"):
            sig = signal.SIGKILL if fault.kind == "worker SIGKILL" else signal.SIGTERM
            return _signal_trainer(sweep, fault, sig, _is_ray_trainer)
        return super().deliver(fault, sweep, later)

    def _add_node(self) -> Any:
        """A second node of one CPU, joined; tried :data:`RAY_START_TRIES` times (on a loaded
        machine a raylet may miss Ray's 30 s to register)."""
        return _tries(lambda: self.cluster.add_node(num_cpus=1), "a Ray node")


def _tries(start: Any, what: str) -> Any:
    """``start()``, again after an error, :data:`RAY_START_TRIES` times in all."""
    for attempt in range(1, RAY_START_TRIES + 1):
        try:
            return start()
        except Exception as err:  # noqa: BLE001 - Ray's timeout is a bare Exception
            if attempt == RAY_START_TRIES:
                raise
            print(f"note: {what} did not start ({err}); trying again", file=sys.stderr)
    raise AssertionError("unreachable")


class SlurmTarget(Target):
    """The single-node Slurm in its network namespace (:class:`~collabmarl.sweep.local_slurm.
    NamespacedSlurm`, two CPUs); the drivers and every Slurm command run in that namespace.

    Slurm holds a requeued job back for minutes (its begin time); :meth:`tick` lets each go at
    once, as an administrator would, or the storm would mostly wait."""

    name = "slurm"
    kinds = (*DRIVER_KINDS, *SLURM_KINDS)

    def __init__(self, cluster: Any):
        self.cluster = cluster
        self._looked = 0.0

    def command(self, grid: Path, sweep: Path) -> list[str]:
        return list(self.cluster.command(super().command(grid, sweep)))

    def options(self) -> list[str]:
        return ["--max-retries", str(MAX_RETRIES)]

    def env(self) -> dict[str, str] | None:
        return dict(self.cluster.env())

    def deliver(self, fault: Fault, sweep: Path, later: list[tuple[float, Any]]) -> bool:
        if fault.kind == "slurmd SIGKILL":
            pid = self.cluster.daemon_pids().get("slurmd")
            if pid is None:  # still down from the last one
                return False
            os.kill(pid, signal.SIGKILL)
            while Path(f"/proc/{pid}").exists():
                time.sleep(0.05)
            later.append((time.monotonic() + fault.hold, self.start_slurmd))
            return True
        if fault.kind == "requeue":
            running = [i for i, (state, name) in self._jobs(sweep).items() if state == "RUNNING"]
            if not running:
                return False
            job_id = _pick(sorted(running), fault)
            return self.cluster.run(["scontrol", "requeue", job_id]).returncode == 0
        if fault.kind in ("step SIGKILL", "step SIGTERM"):
            sig = signal.SIGKILL if fault.kind == "step SIGKILL" else signal.SIGTERM
            return _signal_trainer(sweep, fault, sig, lambda cmd: "collabmarl.slurm_job" in cmd)
        return super().deliver(fault, sweep, later)

    def start_slurmd(self) -> None:
        done = subprocess.run(self.cluster.command(["slurmd"]), env=self.cluster.env(),
                              capture_output=True, text=True, timeout=60)  # fmt: skip
        if done.returncode != 0:
            raise RuntimeError(f"slurmd did not start again: {done.stderr.strip()}")

    def tick(self, sweep: Path) -> None:
        if time.monotonic() - self._looked < 2.0:
            return
        self._looked = time.monotonic()
        for job_id, (state, reason) in self._jobs(sweep, "%r").items():
            if state == "PENDING" and reason == "BeginTime":
                self.cluster.run(["scontrol", "update", f"JobId={job_id}", "StartTime=now"])

    def describe(self, sweep: Path) -> str:
        jobs = self._jobs(sweep, "%r")
        log = self.cluster.folder / "log" / "slurmd.log"
        tail = log.read_text().splitlines()[-5:] if log.is_file() else []
        shown = ", ".join(f"job {i} {state} ({reason})" for i, (state, reason) in jobs.items())
        return f"jobs: {shown or 'none'}; {log}: " + " | ".join(tail)

    def _jobs(self, sweep: Path, field: str = "%j") -> dict[str, tuple[str, str]]:
        """This sweep's jobs that Slurm knows: id -> (state, ``field``)."""
        from collabmarl.sweep.slurm import job_name

        prefix = job_name(sweep, "")
        out = self.cluster.run(["squeue", "-h", "-t", "all", "-o", f"%i|%T|%j|{field}"]).stdout
        jobs = {}
        for line in out.splitlines():
            job_id, state, name, value = line.split("|", 3)
            if name.startswith(prefix):
                jobs[job_id] = (state, value)
        return jobs


@contextlib.contextmanager
def target_of(executor: str, scratch: Path):  # type: ignore[no-untyped-def]
    """The :class:`Target` of ``executor``, with its cluster started (``scratch``: where a
    Slurm cluster keeps its files) and stopped after."""
    if executor == "local":
        yield Target()
    elif executor == "ray":
        from collabmarl.sweep.local_cluster import LoopbackCluster

        cluster = _tries(LoopbackCluster(head_cpus=1).start, "the Ray head")
        try:
            yield RayTarget(cluster)
        finally:
            cluster.shutdown()
    elif executor == "slurm":
        from collabmarl.sweep.local_slurm import NamespacedSlurm

        with NamespacedSlurm(scratch / "slurm", cpus=2) as cluster:
            yield SlurmTarget(cluster)
    else:
        raise ValueError(f"executor {executor!r} is not one of {', '.join(EXECUTORS)}")


def _is_ray_trainer(cmdline: str) -> bool:
    """A Ray worker process running a task (an idle one's title is ``ray::IDLE``)."""
    return cmdline.startswith("ray::") and not cmdline.startswith("ray::IDLE")


def _cmdline(pid: int) -> str:
    try:
        raw = Path(f"/proc/{pid}/cmdline").read_bytes()
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return ""
    return "" if state == "Z" else raw.replace(b"\0", b" ").decode(errors="replace")


def _pick(items: list[Any], fault: Fault) -> Any:
    """One of ``items``, chosen by the fault's own draw (so that a replay picks alike)."""
    return items[int(fault.hold * 1_000_003) % len(items)]


def _signal_trainer(sweep: Path, fault: Fault, sig: int, is_trainer: Any) -> bool:
    """Send ``sig`` to the process of a run's latest attempt that has not ended, when it still
    runs and its command line passes ``is_trainer``; False when there is none."""
    from collabmarl.errors import CollabError
    from collabmarl.sweep.status import RunFiles

    found = []
    runs = sweep / "runs"
    for folder in sorted(runs.iterdir()) if runs.is_dir() else []:
        files = RunFiles(folder)
        try:
            attempts = files.read_attempts()
            if not attempts or files.current_result(attempts) is not None:
                continue
        except (OSError, ValueError, CollabError):
            continue
        pid = int(attempts[-1]["pid"])
        if is_trainer(_cmdline(pid)):
            found.append(pid)
    if not found:
        return False
    with contextlib.suppress(ProcessLookupError):
        os.kill(_pick(found, fault), sig)
    return True


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--executor", nargs="+", choices=(*EXECUTORS, "all"), default=["local"],
                        help="the executors to storm, one after another (local)")  # fmt: skip
    parser.add_argument("--seed", type=int, default=0, help="the schedule's seed (0)")
    parser.add_argument("--faults", type=int, default=50, help="faults to inject (50)")
    parser.add_argument("--mean-gap", type=float, default=5.0,
                        help="mean s between faults at one progress step (5)")  # fmt: skip
    parser.add_argument("--seeds", type=int, default=4, help="seeds: 3 runs each (4)")
    parser.add_argument("--iters", type=int, default=3, help="iterations a run (3)")
    parser.add_argument("--no-baseline", action="store_true", help="skip the fault-free sweep")
    parser.add_argument("--keep", type=Path, help="work in this folder and keep it")
    args = parser.parse_args()
    executors = EXECUTORS if "all" in args.executor else tuple(dict.fromkeys(args.executor))
    # Stopped by SIGTERM itself: unwind, so that drivers and clusters stop and the tmpfs goes.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))
    failed = False
    tables = []
    with contextlib.ExitStack() as stack:
        scratch = args.keep or Path(stack.enter_context(tempfile.TemporaryDirectory()))
        scratch.mkdir(parents=True, exist_ok=True)
        disk = stack.enter_context(_tmpfs(scratch / "disk"))
        extra = (DISK_FULL,) if disk is not None else ()
        plans = {}
        for executor in executors:
            kinds = (*TARGETS[executor].kinds, *extra)
            plans[executor] = schedule(args.seed, args.faults, args.mean_gap, kinds)
            print(f"chaos sweep, {executor} executor: seed {args.seed}, {args.faults} faults of "
                  f"{', '.join(kinds)}" + ("" if disk else " (no disk full: needs root and a "
                  "tmpfs)"))  # fmt: skip
            for i, fault in enumerate(plans[executor]):
                print(f"  {i:3d}  at {fault.at:4.0%}, +{fault.gap:5.1f} s  {fault.describe()}")
        sys.stdout.flush()
        grid = scratch / "grid.yaml"
        grid.write_text(json.dumps(grid_of(args.seeds, args.iters)))
        root = disk or scratch
        for executor in executors:
            with target_of(executor, scratch / executor) as target:
                baseline = None
                if not args.no_baseline:
                    logs = scratch / executor / "logs-baseline"
                    clean = run_storm(grid, root / f"{executor}-baseline", [], logs, target=target)
                    if clean.problems:
                        print(f"the fault-free {executor} sweep did not run cleanly:",
                              *clean.problems, sep="\n  ")  # fmt: skip
                        failed = True
                        continue
                    baseline = clean.wall_s
                    shutil.rmtree(root / f"{executor}-baseline")
                sweep = root / f"{executor}-sweep"
                storm = run_storm(grid, sweep, plans[executor], scratch / executor / "logs",
                                  disk=disk, target=target)  # fmt: skip
            checks = check_sweep(sweep, storm, scratch / executor / "report")
            again = frames_again(sweep, storm)
            if args.keep and disk is not None:  # the tmpfs goes with the sitting
                shutil.copytree(sweep, scratch / executor / "sweep")
            tables.append((storm, checks, baseline, again))
            failed |= not all(ok for _, ok, _ in checks) or bool(storm.problems)
            if disk is not None:  # the next executor's room on the tmpfs
                shutil.rmtree(sweep, ignore_errors=True)
    for storm, checks, baseline, again in tables:
        print_table(storm.executor, storm, checks, baseline, again)
    return 1 if failed else 0


TARGETS: dict[str, type[Target]] = {"local": Target, "ray": RayTarget, "slurm": SlurmTarget}


def run_storm(
    grid: Path, sweep: Path, plan: list[Fault], logs: Path, *, disk: Path | None = None,
    target: Target | None = None, max_drivers: int = 500,
) -> Storm:  # fmt: skip
    """Run the sweep of ``grid`` into ``sweep`` on ``target`` (None: the local executor)
    through the faults of ``plan``, restarting the driver whenever it is gone, until a driver
    ends with every run done."""
    from collabmarl.sweep.grid import expand, load_grid

    target = target or Target()
    logs.mkdir(parents=True, exist_ok=True)
    command = target.command(grid, sweep)
    storm = Storm(executor=target.name, runs=len(expand(load_grid(grid))))
    begin = time.perf_counter()

    def start() -> Driver:
        err = logs / f"driver-{len(storm.drivers):03d}.err"
        with open(err, "w") as f:
            proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=f,
                                    start_new_session=True, env=target.env())  # fmt: skip
        storm.drivers.append(Driver(proc, time.time(), err))
        return storm.drivers[-1]

    def ended(driver: Driver) -> bool:
        if driver.ended is not None:
            return True
        if driver.proc.poll() is None:
            return False
        driver.ended = time.time()
        return True

    watcher = Watcher(sweep, storm)
    watcher.start()
    driver = start()
    try:
        _storm(storm, target, driver, start, ended, plan, sweep, disk, max_drivers)
    finally:
        for left in storm.drivers:  # the harness stopped early: no driver outlives it
            if left.proc.poll() is None:
                os.killpg(left.pid, signal.SIGKILL)
                left.proc.wait()
        watcher.stop()
    storm.wall_s = time.perf_counter() - begin
    return storm


def _storm(
    storm: Storm, target: Target, driver: Driver, start: Any, ended: Any, plan: list[Fault],
    sweep: Path, disk: Path | None, max_drivers: int,
) -> None:  # fmt: skip
    """The loop of :func:`run_storm`: deliver the faults, restart the driver when it is gone."""
    pending = list(plan)
    next_at = time.monotonic() + (pending[0].gap if pending else 0)
    level, before = 0.0, -1.0  # the sweep's progress now, and the progress it had before
    armed: tuple[Fault, float] | None = None  # a fault waiting for something to hit
    filler: tuple[Path, float] | None = None
    later: list[tuple[float, Any]] = []  # (when, action): a daemon's restart
    odd = 0
    moved = time.monotonic()  # when the sweep last collected a frame for the first time
    while True:
        now = time.monotonic()
        if filler is not None and now >= filler[1]:
            filler[0].unlink()
            filler = None
        for due in [d for d in later if now >= d[0]]:
            later.remove(due)
            due[1]()
        target.tick(sweep)
        if (progress := storm.progress()) > level:
            level, before, moved = progress, level, now
        elif now - moved > STALL_S:
            storm.problems.append(f"the sweep collected no new frame for {STALL_S:.0f} s, at "
                                  f"{level:.0%}; {target.describe(sweep)}")  # fmt: skip
            break
        if ended(driver):
            code = driver.proc.returncode
            storm.exits[_exit_name(code)] += 1
            why = driver.err.read_text() if code == 2 else ""
            stopped = "the disk is full" in why or "in use by another driver" in why
            if code not in EXPECTED_EXITS or (code == 2 and not stopped):
                storm.problems.append(f"driver {driver.pid} exited {code}: {_tail(driver.err)}")
                odd += 1
                if odd >= 3:  # a run that fails every time: the storm cannot end
                    storm.problems.append("gave up after three odd exits in a row")
                    break
            else:
                odd = 0
            if code == 0 and _all_done(sweep):
                break
            if len(storm.drivers) >= max_drivers:
                storm.problems.append(f"gave up after {max_drivers} drivers")
                break
            if filler is not None:  # a user frees space before rerunning
                time.sleep(max(filler[1] - time.monotonic(), 0))
                filler[0].unlink()
                filler = None
            driver = start()
        elif armed is not None:
            fault, since = armed
            if target.deliver(fault, sweep, later):
                storm.delivered[fault.kind] += 1
            elif now - since < VICTIM_WAIT_S:
                time.sleep(SAMPLE_S)
                continue
            else:
                storm.missed[fault.kind] += 1
            armed = None
            next_at = time.monotonic() + (pending[0].gap if pending else 0)
        elif pending and _due(pending[0], level, before, now >= next_at):
            fault = pending.pop(0)
            if fault.kind not in (*DRIVER_KINDS, DISK_FULL):
                armed = (fault, now)
                continue
            storm.delivered[fault.kind] += 1
            if fault.kind == "driver SIGKILL":
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(driver.pid, signal.SIGKILL)
                driver.proc.wait()
            elif fault.kind == "driver SIGTERM":
                with contextlib.suppress(ProcessLookupError):
                    driver.proc.send_signal(signal.SIGTERM)
                try:
                    driver.proc.wait(TERM_GRACE_S)
                except subprocess.TimeoutExpired:
                    storm.problems.append(f"driver {driver.pid} ignored SIGTERM for "
                                          f"{TERM_GRACE_S:.0f} s")  # fmt: skip
                    os.killpg(driver.pid, signal.SIGKILL)
                    driver.proc.wait()
                if driver.proc.returncode == 0:  # it went on with the sweep: SIGTERM swallowed
                    storm.problems.append(f"driver {driver.pid} went on after SIGTERM and "
                                          "ended the sweep (exit 0)")  # fmt: skip
            elif fault.kind == "second driver":
                driver = _second_driver(start, driver, ended, storm)
            elif fault.kind == DISK_FULL:
                assert disk is not None
                try:
                    filler = (_fill(disk, fault.leave), time.monotonic() + fault.hold)
                except OSError as err:  # full already: something else filled it
                    storm.delivered[fault.kind] -= 1
                    storm.problems.append(f"the disk was full before the fault ({err}); "
                                          f"largest files: {_largest(disk)}")  # fmt: skip
            next_at = time.monotonic() + (pending[0].gap if pending else 0)
        time.sleep(SAMPLE_S)
    if filler is not None:
        filler[0].unlink()
    for _, action in later:
        action()
    for fault in [armed[0]] if armed is not None else []:
        storm.missed[fault.kind] += 1  # the sweep ended before it found anything to hit
    storm.undelivered = len(pending)


def _due(fault: Fault, progress: float, before: float, waited: bool) -> bool:
    """Whether ``fault`` comes now: the sweep's progress has reached its point, and either its
    gap since the fault before has passed (``waited``) or the fault is late: the sweep had
    passed its point already before it came to the progress it has now (``before``). So faults
    at one progress step are a gap apart, and those the sweep left behind come one after the
    other; none is left when the sweep is done, however fast the machine.

    >>> f = Fault("driver SIGKILL", 5.0, at=0.25)
    >>> _due(f, 0.2, 0.1, True), _due(f, 0.3, 0.2, False), _due(f, 0.3, 0.2, True)
    (False, False, True)
    >>> _due(f, 0.5, 0.3, False)  # late
    True
    """
    return progress >= fault.at and (waited or fault.at <= before)


def _second_driver(start: Any, first: Driver, ended: Any, storm: Storm) -> Driver:
    """Start the same command beside ``first``: it must be refused while ``first`` runs. If
    ``first`` dies meanwhile, the second may take over: it is the driver then."""
    second = start()
    while not ended(second):
        if ended(first):  # it is the driver now; the first's exit goes on the record
            storm.exits[_exit_name(first.proc.returncode)] += 1
            return second
        time.sleep(0.2)
    text = second.err.read_text()
    refused = second.proc.returncode == 2 and "in use by another driver" in text
    # Or the full disk had stopped the first, which let go of the lock and was still exiting:
    # the second took over and met the full disk too.
    stopped = second.proc.returncode == 2 and "the disk is full" in text
    if not refused and not stopped and not ended(first):
        storm.problems.append(
            f"a second driver beside {first.pid} exited "
            f"{second.proc.returncode}, not refused: {_tail(second.err)}"
        )
    storm.exits["second driver refused" if refused else
                "second driver stopped by the full disk" if stopped else
                "second driver"] += 1  # fmt: skip
    return first


def _all_done(sweep: Path) -> bool:
    from collabmarl.sweep.status import SweepStatus

    status = SweepStatus.load(sweep)
    status.sync()
    return bool(status.runs) and all(r.state == "done" for r in status.runs.values())


def check_sweep(sweep: Path, storm: Storm, report: Path | None) -> list[tuple[str, bool, str]]:
    """The end checks: ``(check, passed, detail)`` each; ``collab report`` writes into
    ``report`` (None: not run)."""
    from collabmarl.runs import (
        EVAL_FILE,
        checkpoint_frames,
        checkpoints,
        find_runs,
        read_scalar,
        verify_checkpoint,
    )
    from collabmarl.sweep.status import RunFiles, SweepStatus, read_json

    status = SweepStatus.load(sweep)
    status.sync()
    rows = list(status.runs.values())
    checks = []
    done = [r for r in rows if r.state == "done"]
    not_done = [f"{r.run_id} {r.state}" for r in rows if r.state != "done"]
    checks.append(
        (
            "every run done",
            bool(rows) and not not_done,
            f"{len(done)}/{len(rows)}" + (f"; {', '.join(not_done[:3])}" if not_done else ""),
        )
    )

    rows_bad: list[str] = []
    evals_bad: list[str] = []
    ckpt_bad: list[str] = []
    csvs = 0
    for r in rows:
        files = RunFiles.of(sweep, r.run_id)
        found = find_runs(files.folder)
        if len(found) != 1:
            rows_bad.append(f"{r.run_id}: {len(found)} BenchMARL runs")
            continue
        (run,) = found
        iters = (r.max_frames or 0) // BATCH
        for csv in sorted((run / run.name / "scalars").glob("*.csv")):
            csvs += 1
            steps, values = read_scalar(run, csv.stem)
            want = list(range(iters))
            if steps.tolist() != want:
                where = evals_bad if csv.stem.startswith("eval") else rows_bad
                where.append(f"{r.run_id} {csv.name}: steps {steps.tolist()} not {want}")
            if csv.stem == "counters_total_frames" and values.tolist() != [
                BATCH * (i + 1) for i in want
            ]:
                rows_bad.append(f"{r.run_id}: total frames {values.tolist()}")
        data = read_json(run / f"{run.name}.json")
        entries = [s for task in data.values() for algo in task.values() for a in algo.values()
                   for s in a.values()]  # fmt: skip
        frames = sorted(v["step_count"] for e in entries for k, v in e.items()
                        if k.startswith("step_"))  # fmt: skip
        if frames != [BATCH * (i + 1) for i in range(iters)]:
            evals_bad.append(f"{r.run_id}: marl-eval evaluations at {frames}")
        final = read_json(run / EVAL_FILE)
        if final is None or final.get("frames") != r.max_frames:
            evals_bad.append(
                f"{r.run_id}: {EVAL_FILE} {None if final is None else final.get('frames')}"
            )
        saved = sorted(checkpoint_frames(p) for p in checkpoints(run))
        want = list(range(saved[0], (r.max_frames or 0) + 1, BATCH)) if saved else [-1]
        if saved != want or not saved:
            ckpt_bad.append(f"{r.run_id}: checkpoints at {saved}")
        for path in checkpoints(run):
            try:
                verify_checkpoint(path)
            except Exception as err:  # noqa: BLE001 - what fails is the finding
                ckpt_bad.append(f"{path}: {err}")
    checks.append(("iteration rows once", not rows_bad, f"{csvs} csv files" + _first(rows_bad)))
    checks.append(("evaluations once", not evals_bad, "marl-eval json, eval csvs, "
                   f"{EVAL_FILE}" + _first(evals_bad)))  # fmt: skip
    checks.append(("checkpoints: no gap, pass", not ckpt_bad, _first(ckpt_bad).lstrip("; ")))

    left = [p for p in sweep.rglob("*") if p.is_file() and (TEMPORARY.search(p.name)
            or p.name.endswith(".damaged"))]  # fmt: skip
    checks.append(
        (
            "no temporary/partial file",
            not left,
            _first([str(p.relative_to(sweep)) for p in left]).lstrip("; "),
        )
    )

    twice, attempts = trained_twice(sweep, [r.run_id for r in rows], storm)
    checks.append(("no run trained twice at once", not twice,
                   f"{attempts} attempts" + _first(twice)))  # fmt: skip

    if report is not None:
        code, out = _collab(["report", str(sweep), "--out", str(report), "--no-progress",
                             "--reps", "50"])  # fmt: skip
        checks.append(
            ("collab report", code == 0, f"exit {code}" + ("" if code == 0 else f": {out}"))
        )
    return checks


def trained_twice(sweep: Path, run_ids: list[str], storm: Storm) -> tuple[list[str], int]:
    """Runs that two processes trained at once, as what went wrong in each, and the attempts
    looked at.

    An attempt's process must not write the run's progress once the next attempt's line is
    there (:class:`Watcher`: the line is written once the attempt holds the run's lock, and
    first seen after that). With the local executor an attempt's process is a driver of this
    harness, whose end it saw: that driver must be gone before the next attempt starts.
    """
    from collabmarl.sweep.status import RunFiles

    ends = {d.pid: d.ended for d in storm.drivers}
    twice = []
    attempts = 0
    for run_id in run_ids:
        tries = RunFiles.of(sweep, run_id).read_attempts()
        attempts += len(tries)
        for k, (before, after) in enumerate(zip(tries, tries[1:], strict=False)):
            if storm.executor == "local":
                end = ends.get(before["pid"])
                if end is None:
                    twice.append(f"{run_id}: attempt of pid {before['pid']}, no driver of ours")
                elif end > after["start"]:
                    twice.append(
                        f"{run_id}: pid {before['pid']} ran until {end:.1f}, "
                        f"after pid {after['pid']} started at {after['start']:.1f}"
                    )
            seen = storm.attempt_seen.get((run_id, k + 1))
            wrote = storm.wrote.get((run_id, before["pid"]), (0.0, 0))[0]
            if seen is not None and before["pid"] != after["pid"] and wrote > seen:
                twice.append(
                    f"{run_id}: pid {before['pid']} still trained at {wrote:.1f}, after pid "
                    f"{after['pid']}'s attempt was there at {seen:.1f}"
                )
    return twice, attempts


def frames_again(sweep: Path, storm: Storm) -> int:
    """Frames collected again: for each attempt after the first, what the attempt before had
    collected (its process's progress, as :class:`Watcher` saw it) past the checkpoint this
    one resumed from."""
    from collabmarl.sweep.status import RunFiles

    total = 0
    for folder in (sweep / "runs").iterdir():
        tries = RunFiles.of(sweep, folder.name).read_attempts()
        for before, attempt in zip(tries, tries[1:], strict=False):
            reached = storm.wrote.get((folder.name, before["pid"]), (0.0, 0))[1]
            total += max(reached - (attempt.get("resumed_from") or 0), 0)
    return total


def print_table(
    executor: str, storm: Storm, checks: list[tuple[str, bool, str]], baseline: float | None,
    again: int,
) -> None:  # fmt: skip
    """The end checks as a table, then the faults, the drivers, the frames collected again
    and the wall time."""
    width = max(len(name) for name, _, _ in checks)
    print(f"\nchaos sweep, {executor} executor")
    for name, ok, detail in checks:
        print(f"  {name:<{width}}  {'ok  ' if ok else 'FAIL'}  {detail}")
    kinds = ", ".join(f"{k} {n}" for k, n in sorted(storm.delivered.items())) or "none"
    print(f"  faults injected: {kinds}")
    if storm.undelivered:
        print(f"  faults not delivered (the sweep was done first): {storm.undelivered}")
    if storm.missed:
        missed = ", ".join(f"{k} {n}" for k, n in sorted(storm.missed.items()))
        print(f"  faults that found nothing to hit: {missed}")
    exits = ", ".join(f"{k} {n}" for k, n in sorted(storm.exits.items()))
    print(f"  drivers started: {len(storm.drivers)} (exits: {exits})")
    print(f"  frames collected again: {again:,}")
    versus = (
        ""
        if baseline is None
        else f" against {baseline:.0f} s fault-free (x{storm.wall_s / baseline:.2f})"
    )
    print(f"  wall time: {storm.wall_s:.0f} s{versus}")
    for problem in storm.problems:
        print(f"  problem: {problem}")


def _first(items: list[str]) -> str:
    return (
        ""
        if not items
        else f"; {items[0]}" + (f" (+{len(items) - 1} more)" if len(items) > 1 else "")
    )


def _exit_name(code: int) -> str:
    names = {
        0: "0 done",
        2: "2 stopped",
        -signal.SIGKILL: "SIGKILL",
        128 + signal.SIGTERM: "143 checkpointed on SIGTERM",
        -signal.SIGTERM: "SIGTERM outside training",
    }
    return names.get(code, str(code))


def _tail(path: Path, n: int = 800) -> str:
    return path.read_text()[-n:].strip()


def _collab(argv: list[str]) -> tuple[int, str]:
    done = subprocess.run([*CLI, *argv], capture_output=True, text=True)
    return done.returncode, done.stderr[-1500:]


def _largest(folder: Path, n: int = 3) -> str:
    """The ``n`` largest files under ``folder`` (one that goes meanwhile is left out)."""
    sizes = []
    for path in folder.rglob("*"):
        with contextlib.suppress(OSError):
            if path.is_file():
                sizes.append((path.stat().st_size, path))
    sizes.sort(reverse=True)
    return ", ".join(f"{p.relative_to(folder)} {size:,} B" for size, p in sizes[:n])


def _fill(disk: Path, leave: int) -> Path:
    """A filler file that leaves ``leave`` bytes free on ``disk``."""
    filler = disk / "filler"
    with open(filler, "wb") as f:
        want = max(shutil.disk_usage(disk).free - leave, 0)
        block = b"\0" * (1 << 20)
        with contextlib.suppress(OSError):  # full: as full as it gets
            while want > 0:
                want -= f.write(block[: min(want, len(block))])
                f.flush()
    return filler


@contextlib.contextmanager
def _tmpfs(folder: Path):  # type: ignore[no-untyped-def]
    """A tmpfs of :data:`TMPFS` at ``folder`` (root only), unmounted after; None elsewhere."""
    folder.mkdir(parents=True, exist_ok=True)
    if os.geteuid() != 0:
        yield None
        return
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={TMPFS}", "tmpfs", str(folder)],
                             capture_output=True)  # fmt: skip
    if mounted.returncode != 0:
        yield None
        return
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=False)


if __name__ == "__main__":
    sys.exit(main())
