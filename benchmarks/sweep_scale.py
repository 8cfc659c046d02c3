"""Sweeps of many runs (issue 38 §3): ``collab benchmark status``, the planning of
``collab benchmark run`` and of its resume, on sweep folders of 100, 1,000 and 10,000 runs.

Nothing of the big sweeps is trained. One real run is (a smoke MAPPO run on balance, three
iterations, a checkpoint each, evaluated on two episodes; or ``--template``, a finished sweep's
run folder), and its files are the template of every synthetic run: each started run gets a copy
of its BenchMARL folder (hard links: config.pkl, collab_config.yaml, collab_versions.json,
checkpoints and their records, csv scalars, the marl-eval json), and records written by the
sweep's own writers (:class:`~collabmarl.sweep.status.RunFiles`: ``attempts.jsonl``,
``result.json``; ``progress.json`` as the worker writes it), as a driver killed half way
through the sweep leaves them: about half the runs done, 1% failed, 4% cut off part way
(attempts of the dead driver's session, progress, checkpoints, no result), the rest not
started, the dead driver's record in ``driver.lock`` and its last ``status.json``.

Timed, each ``--repeat`` times (the best is shown), wall and CPU seconds:

- ``status``: ``collab benchmark status SWEEP`` (its ``main``, in this process; the table is
  printed to nothing), and once as a command of its own, whose wall time includes Python's start
  and the imports;
- ``plan``: a first driver on an empty folder, from :func:`~collabmarl.sweep.runner.run_sweep`'s
  call to the moment it hands the executor the runs to run;
- ``resume``: the same for the driver that follows the dead one, on the half-done folder; the
  runs it hands over are checked against those the folder holds as not done.

The executor that is handed the runs records them and runs none (the sweep's closing sync
then runs as after Ctrl-C; its time is in the ``sitting`` column). The goal is at most 5 s each
at 10,000 runs; the growth from the smallest to the largest size is printed beside them (1.0:
constant, the ratio of sizes: linear).

Usage: .venv/bin/python benchmarks/sweep_scale.py [--sizes 100,1000,10000] [--repeat 3]
       [--template SWEEP_DIR/runs/RUN_ID] [--keep DIR]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import yaml

from collabmarl.atomic import atomic_write_json, atomic_write_text
from collabmarl.runs import EVAL_FILE, checkpoint_frames, checkpoints, find_runs
from collabmarl.sweep.executors import Executor
from collabmarl.sweep.grid import GridSpec, RunSpec, expand
from collabmarl.sweep.status import RunFiles, SweepStatus

GOAL_S = 5.0
ITERS = 3
FRAMES_PER_ITER = 200
SHARES = {"done": 0.50, "failed": 0.01, "cut off": 0.04}
"""Shares of the runs in each state when the driver died; the rest had not started."""


def grid_of(n: int) -> GridSpec:
    """``n`` runs (n even): MAPPO on balance, with and without coalition labels, n/2 seeds; the
    template run's shape (smoke, three iterations, a checkpoint each, evaluated)."""
    return GridSpec(
        name=f"scale-{n}", tasks=["vmas/balance"], algorithms=["mappo"], variants=["none", "c"],
        seeds=list(range(n // 2)), experiment="smoke",
        overrides=[f"experiment.max_n_iters={ITERS}"], checkpoint_interval=FRAMES_PER_ITER,
        evaluate_episodes=2,
    )  # fmt: skip


class _Handover(Executor):
    """Records the runs the driver hands it, and when; runs none of them."""

    name = "handover"

    def __init__(self) -> None:
        self.handed: list[RunSpec] | None = None
        self.at: tuple[float, float] | None = None

    def run(self, runs: Sequence[RunSpec], job: Any) -> Iterator[tuple[RunSpec, dict[str, Any]]]:
        self.at = (time.perf_counter(), time.process_time())
        self.handed = list(runs)
        yield from ()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="100,1000,10000", help="runs per sweep (even)")
    parser.add_argument("--repeat", type=int, default=3, help="timings per measure (3)")
    parser.add_argument("--template", type=Path, help="a finished run's folder (SWEEP/runs/ID)")
    parser.add_argument("--keep", type=Path, help="build the sweeps here and keep them")
    parser.add_argument("--seed", type=int, default=0, help="which runs are in which state")
    parser.add_argument(
        "--profile", action="store_true", help="print cProfile's top functions of each measure"
    )
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    if any(n < 2 or n % 2 for n in sizes):
        raise SystemExit(f"--sizes {args.sizes}: each size must be an even number >= 2")
    with contextlib.ExitStack() as stack:
        scratch = args.keep or Path(stack.enter_context(tempfile.TemporaryDirectory()))
        scratch.mkdir(parents=True, exist_ok=True)
        template = args.template or _train_template(scratch / "template")
        print(f"template run: {template}", flush=True)
        _measure(0, scratch / "warm", template, args.seed, 1)  # imports and first composes
        rows = [_measure(n, scratch / f"sweep-{n}", template, args.seed, args.repeat,
                         profile=args.profile) for n in sizes]  # fmt: skip
    _print(rows)
    worst = max(max(r["status"][0], r["plan"][0], r["resume"][0]) for r in rows if r["n"])
    return 0 if worst <= GOAL_S else 1


def _train_template(folder: Path) -> Path:
    """One real run of the grid's shape, trained by ``collab benchmark run``: its run folder."""
    grid = grid_of(2).to_dict()
    grid.update(variants=[{"coalition": "none"}], seeds=[0], name="scale-template")
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "grid.yaml").write_text(yaml.safe_dump(grid))
    print("training the template run (one smoke run)...", flush=True)
    sweep = folder / "sweep"
    subprocess.run(
        [sys.executable, "-m", "collabmarl.cli", "benchmark", "run", str(folder / "grid.yaml"),
         "--out", str(sweep), "--executor", "local", "--no-progress"],
        check=True, stdout=subprocess.DEVNULL,
    )  # fmt: skip
    (run,) = (sweep / "runs").iterdir()
    return run


def _measure(
    n: int, folder: Path, template: Path, seed: int, repeat: int, *, profile: bool = False
) -> dict[str, Any]:
    """Build the half-done sweep of ``n`` runs (n=0: a warm-up of 2) and time the three."""
    grid = grid_of(max(n, 2))
    runs = expand(grid)
    if folder.exists():
        shutil.rmtree(folder)
    begin = time.perf_counter()
    left = build_sweep(folder / "half", grid, runs, template, random.Random(seed))
    built = time.perf_counter() - begin
    if n:
        files = sum(len(files) for _, _, files in os.walk(folder / "half"))
        print(f"{n:,} runs: built in {built:.0f} s ({files:,} files)", flush=True)
    row: dict[str, Any] = {"n": n, "runs": len(runs), "left": len(left)}

    def status() -> tuple[float, float]:
        from collabmarl.sweep.cli import main as benchmark

        wall, cpu = time.perf_counter(), time.process_time()
        with contextlib.redirect_stdout(io.StringIO()):
            benchmark(["status", str(folder / "half")])
        return time.perf_counter() - wall, time.process_time() - cpu

    def plan(target: Path, expected: set[str]) -> tuple[float, float, float]:
        from collabmarl.sweep.runner import run_sweep

        handover = _Handover()
        wall, cpu = time.perf_counter(), time.process_time()
        run_sweep(grid, target, handover, progress=False, stream=io.StringIO())
        sitting = time.perf_counter() - wall
        assert handover.at is not None and handover.handed is not None
        handed = {r.run_id for r in handover.handed}
        if handed != expected:
            raise SystemExit(
                f"{target}: the driver handed over {len(handed)} runs, the folder has "
                f"{len(expected)} not done ({len(handed ^ expected)} differ)"
            )
        return handover.at[0] - wall, handover.at[1] - cpu, sitting

    def fresh() -> tuple[float, float, float]:
        shutil.rmtree(folder / "fresh", ignore_errors=True)
        return plan(folder / "fresh", {r.run_id for r in runs})

    def resume() -> tuple[float, float, float]:
        leave_dead_driver(folder / "half")
        return plan(folder / "half", left)

    row["status"] = _best(status, repeat, profile and n > 0)
    row["plan"] = _best(fresh, repeat, profile and n > 0)
    row["resume"] = _best(resume, repeat, profile and n > 0)
    if n:
        wall = time.perf_counter()
        subprocess.run([sys.executable, "-m", "collabmarl.cli", "benchmark", "status",
                        str(folder / "half")], check=True, stdout=subprocess.DEVNULL)  # fmt: skip
        row["status command"] = time.perf_counter() - wall
        print(f"  status {_cells(row['status'])}, plan {_cells(row['plan'])}, resume "
              f"{_cells(row['resume'])}, status command {row['status command']:.2f} s",
              flush=True)  # fmt: skip
    return row


def _best(measure: Any, repeat: int, profile: bool = False) -> tuple[float, ...]:
    """The fastest of ``repeat`` timings (by wall time); ``profile``: then one more under
    cProfile, whose top functions are printed."""
    best = min((measure() for _ in range(repeat)), key=lambda t: t[0])
    if profile:
        import cProfile
        import pstats

        profiler = cProfile.Profile()
        profiler.runcall(measure)
        print(f"profile of {measure.__name__}:")
        pstats.Stats(profiler, stream=sys.stdout).sort_stats("cumulative").print_stats(25)
    return best


def build_sweep(
    folder: Path, grid: GridSpec, runs: list[RunSpec], template: Path, rng: random.Random
) -> set[str]:
    """A sweep folder of ``runs`` as a driver killed half way leaves it (see the module's
    docstring); returns the ids of the runs not done (failed ones included: they are retried)."""
    (source,) = find_runs(template)
    saved = checkpoints(source)
    dead = "dead0session"
    pid = _dead_pid()
    now = time.time()
    left = set()
    for index, run in enumerate(runs):
        draw = rng.random()
        state = "not started"
        for name, share in SHARES.items():
            if draw < share:
                state = name
                break
            draw -= share
        if state != "done":
            left.add(run.run_id)
        if state == "not started":
            continue
        files = RunFiles.of(folder, run.run_id)
        bench = files.folder / source.name
        shutil.copytree(source, bench, copy_function=os.link)
        start = now - 3600 + index
        files.append_attempt({"session": dead, "start": start, "pid": pid, "host": "localhost",
                              "resumed_from": None, "start_iter": 0})  # fmt: skip
        max_frames = ITERS * FRAMES_PER_ITER
        reached = max_frames if state == "done" else rng.randrange(1, ITERS) * FRAMES_PER_ITER
        atomic_write_json(
            files.progress,
            {
                "frames": reached,
                "iters": reached // FRAMES_PER_ITER,
                "max_frames": max_frames,
                "pid": pid,
                "time": start,
            },
        )
        if state != "done":
            (bench / EVAL_FILE).unlink()
            for path in saved:
                if checkpoint_frames(path) > reached:
                    (bench / "checkpoints" / path.name).unlink()
                    (bench / "checkpoints" / f"{path.name}.json").unlink(missing_ok=True)
        if state == "cut off":
            continue
        record: dict[str, Any] = {"start": start, "run_folder": files.record_path(bench),
                                  "frames": reached, "max_frames": max_frames, "start_iter": 0,
                                  "iters": reached // FRAMES_PER_ITER}  # fmt: skip
        if state == "done":
            record.update(state="done", error=None, eval_return=rng.gauss(0, 1), eval_s=1.0)
        else:
            record.update(state="failed", error="Traceback (most recent call last):\n  ...\n"
                          "RuntimeError: a run that failed")  # fmt: skip
        files.write_result(record)
    status = SweepStatus.load(folder)
    status.add(runs)
    for run in runs:
        status.runs[run.run_id].max_frames = ITERS * FRAMES_PER_ITER
    status.sync(sessions={dead})  # as the dead driver last saw it: its runs were running
    status.save()
    atomic_write_text(folder / "grid.yaml", yaml.safe_dump(grid.to_dict(), sort_keys=False), "")
    leave_dead_driver(folder)
    return left


def leave_dead_driver(folder: Path) -> None:
    """A driver that took ``folder``'s lock and died: its record is left in ``driver.lock``
    (a forked child, so that nothing is imported again)."""
    from collabmarl.sweep.status import DriverLock

    pid = os.fork()
    if pid == 0:  # the child: take the lock, then die without releasing it
        try:
            DriverLock(folder).acquire()
        finally:
            os._exit(0)
    os.waitpid(pid, 0)


def _dead_pid() -> int:
    """The pid of a process that has exited."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def _pair(t: tuple[float, ...]) -> str:
    return f"{t[0]:.2f} ({t[1]:.2f})"


def _cells(t: tuple[float, ...]) -> str:
    return f"{t[0]:.2f} s ({t[1]:.2f} s CPU)"


def _print(rows: list[dict[str, Any]]) -> None:
    rows = [r for r in rows if r["n"]]
    print("\nsweep folders of many runs; wall s (CPU s), best of the repeats")
    print(f"{'runs':>7} {'left':>6} | {'status':>16} {'command':>8} | {'plan':>16} "
          f"{'sitting':>8} | {'resume':>16} {'sitting':>8}")  # fmt: skip
    for r in rows:
        print(f"{r['runs']:>7,} {r['left']:>6,} | {_pair(r['status']):>16} "
              f"{r['status command']:>8.2f} | {_pair(r['plan']):>16} {r['plan'][2]:>8.2f} | "
              f"{_pair(r['resume']):>16} {r['resume'][2]:>8.2f}")  # fmt: skip
    if len(rows) > 1:
        small, big = rows[0], rows[-1]
        ratio = big["runs"] / small["runs"]
        print(f"\ngrowth from {small['runs']:,} to {big['runs']:,} runs ({ratio:.0f}x the runs); "
              "exponent k in time ~ runs^k (0: constant, 1: linear)")  # fmt: skip
        for key in ("status", "plan", "resume"):
            wall = big[key][0] / small[key][0]
            cpu = big[key][1] / max(small[key][1], 1e-9)
            print(
                f"  {key:7s} wall x{wall:.1f} (k={math.log(wall) / math.log(ratio):.2f}), "
                f"CPU x{cpu:.1f} (k={math.log(max(cpu, 1e-9)) / math.log(ratio):.2f})"
            )
    worst = max(max(r["status"][0], r["plan"][0], r["resume"][0]) for r in rows)
    verdict = "met" if worst <= GOAL_S else "NOT met"
    print(f"goal: each at most {GOAL_S:.0f} s at the largest size: {verdict} (worst {worst:.2f} s)")


if __name__ == "__main__":
    sys.exit(main())
