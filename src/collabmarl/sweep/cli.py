"""``collab benchmark``: run a grid of experiments (locally, on Ray or on Slurm) and show its
status.

Forms::

    collab benchmark run GRID --out SWEEP_DIR [--executor ray|local|slurm] [--address ADDR] ...
    collab benchmark GRID --out SWEEP_DIR ...          (run is the default subcommand)
    collab benchmark status SWEEP_DIR
    collab benchmark grids                             (the shipped grids and their sizes)

GRID is a shipped grid name (``smoke``, ``paper-cpu``, ``paper``) or a YAML file. One driver at
a time per sweep folder: a second ``run`` on a folder in use is refused, naming the first.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from collabmarl.errors import CollabError
from collabmarl.runs import add_trust_run

__all__ = ["main", "build_parser"]

SLURM_OPTIONS = ("partition", "time", "mem", "account", "qos", "sbatch_arg", "detach")
"""The options of ``run`` that only ``--executor slurm`` takes (``--time-warning`` has a
default, so it is not among them)."""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``collab benchmark``."""
    p = argparse.ArgumentParser(
        prog="collab benchmark",
        description="Sweeps of tasks x algorithms x variants x seeds, resumable, on Ray, on "
        "Slurm or one run after another in-process.",
    )
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a grid (rerun the same command to resume)")
    run.add_argument("grid", help="a shipped grid (smoke, paper-cpu, paper) or a YAML file")
    run.add_argument("--out", required=True, type=Path, help="sweep folder")
    run.add_argument(
        "--executor",
        choices=["ray", "local", "slurm"],
        default="ray",
        help="ray (default): Ray tasks; local: one run after another in-process; slurm: one "
        "sbatch job per run",
    )
    run.add_argument(
        "--address",
        default=None,
        help="join this Ray cluster (or set RAY_ADDRESS); default: a local instance",
    )
    run.add_argument(
        "--num-cpus", type=int, default=None, help="CPUs of the local Ray instance (default: all)"
    )
    run.add_argument(
        "--num-gpus",
        type=int,
        default=None,
        help="GPUs of the local Ray instance (default: detected)",
    )
    run.add_argument(
        "--cpus-per-run",
        type=float,
        default=None,
        help="CPUs (and torch threads) per run, overriding the grid's num_cpus",
    )
    run.add_argument(
        "--gpus-per-run",
        type=float,
        default=None,
        help="GPUs per run, overriding the grid's num_gpus (>0 trains on cuda)",
    )
    run.add_argument(
        "--max-retries",
        type=int,
        default=3,
        help="retries of a run whose worker, node or Slurm job died without a record (default 3)",
    )
    slurm = run.add_argument_group("slurm", "with --executor slurm (sbatch's own options)")
    slurm.add_argument("--partition", default=None, help="sbatch --partition")
    slurm.add_argument("--time", default=None, help="sbatch --time per job, e.g. 4:00:00")
    slurm.add_argument("--mem", default=None, help="sbatch --mem per run, e.g. 8G")
    slurm.add_argument("--account", default=None, help="sbatch --account")
    slurm.add_argument("--qos", default=None, help="sbatch --qos")
    slurm.add_argument(
        "--sbatch-arg",
        action="append",
        default=[],
        metavar="ARG",
        help="a further sbatch argument, e.g. --sbatch-arg=--constraint=avx2 (repeatable)",
    )
    slurm.add_argument(
        "--time-warning",
        type=int,
        default=120,
        metavar="SECONDS",
        help="checkpoint and requeue a job this long before its time limit (default 120)",
    )
    slurm.add_argument(
        "--detach",
        action="store_true",
        help="exit once every run is submitted; rerun the command to collect and resubmit",
    )
    run.add_argument(
        "--override",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="extra Hydra override for every run (repeatable); changes run ids",
    )
    run.add_argument(
        "--skip-failed",
        action="store_true",
        help="leave runs that failed in an earlier sitting failed",
    )
    run.add_argument("--no-progress", action="store_true", help="hide the live display")
    add_trust_run(run)
    status = sub.add_parser("status", help="print a table of a sweep's runs")
    status.add_argument("sweep_dir", type=Path)
    sub.add_parser("grids", help="list the shipped grids and their sizes")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``collab benchmark``; returns the exit status (1 if any run failed)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] not in ("run", "status", "grids", "-h", "--help"):
        argv = ["run", *argv]
    args = build_parser().parse_args(argv)
    if args.command == "status":
        from collabmarl.sweep.status import SweepStatus, format_table

        if not args.sweep_dir.is_dir():
            raise CollabError(f"sweep folder {str(args.sweep_dir)!r} does not exist.")
        from collabmarl.sweep.slurm import job_states

        status = SweepStatus.load(args.sweep_dir)
        print(format_table(status, job_states(args.sweep_dir, list(status.runs))))
        return 0
    if args.command == "grids":
        from collabmarl.sweep.grid import expand, load_grid, named_grids

        for name in named_grids():
            grid = load_grid(name)
            presets = ", ".join(f"{a}={p}" for a, p in grid.algorithm_experiments.items())
            extra = f" ({presets})" if presets else ""
            print(f"{name:10s} {len(expand(grid)):4d} runs, experiment={grid.experiment}{extra}")
        return 0
    return _run(args)


def _run(args: argparse.Namespace) -> int:
    from collabmarl.runs import check_writable

    check_writable(args.out, "--out")  # before the lock, torch, BenchMARL and Ray
    from collabmarl.experiment.preemption import PREEMPTED_EXIT_CODE, Preempted
    from collabmarl.sweep.status import DriverLock

    # Refuse at once, before torch, BenchMARL and Ray load, if another driver holds the folder.
    DriverLock.check(args.out)
    from collabmarl.sweep.executors import Executor, LocalExecutor
    from collabmarl.sweep.grid import load_grid
    from collabmarl.sweep.runner import run_sweep
    from collabmarl.sweep.status import format_table

    grid = load_grid(args.grid)
    grid.overrides = [*grid.overrides, *args.override]
    if args.cpus_per_run is not None:
        grid.num_cpus = args.cpus_per_run
    if args.gpus_per_run is not None:
        grid.num_gpus = args.gpus_per_run
    grid.__post_init__()
    executor: Executor
    if args.executor != "ray" and args.address is not None:
        raise CollabError("--address joins a Ray cluster; it needs --executor ray.")
    given = [f"--{k.replace('_', '-')}" for k in SLURM_OPTIONS if getattr(args, k)]
    if args.executor != "slurm" and given:
        raise CollabError(f"{', '.join(given)} set Slurm's sbatch; they need --executor slurm.")
    if args.executor == "local":
        executor = LocalExecutor()
    elif args.executor == "slurm":
        from collabmarl.sweep.slurm import SlurmOptions
        from collabmarl.sweep.slurm_executor import SlurmExecutor

        options = SlurmOptions(
            partition=args.partition, time=args.time, mem=args.mem, account=args.account,
            qos=args.qos, sbatch_args=tuple(args.sbatch_arg), warn_s=args.time_warning,
        )  # fmt: skip
        executor = SlurmExecutor(options, max_retries=args.max_retries, detach=args.detach)
    else:
        from collabmarl.sweep.ray_executor import RayExecutor, RaySession

        session = RaySession(args.address, num_cpus=args.num_cpus, num_gpus=args.num_gpus)
        executor = RayExecutor(session, max_retries=args.max_retries)
    try:
        with executor:
            status = run_sweep(
                grid,
                args.out,
                executor,
                retry_failed=not args.skip_failed,
                progress=not args.no_progress,
                trust_run=args.trust_run,
            )
    except KeyboardInterrupt:
        if executor.terminated:
            print(
                "\nstopped by SIGTERM; the runs in progress checkpointed their current "
                f"iteration. Rerun the same command to resume. Status: {args.out}/status.json",
                file=sys.stderr,
            )
            return PREEMPTED_EXIT_CODE
        print(
            f"\ninterrupted; rerun the same command to resume. Status: {args.out}/status.json",
            file=sys.stderr,
        )
        return 130
    except Preempted as stop:
        print(
            f"\nstopped by SIGTERM; {stop.checkpoint} holds the run in progress at {stop.frames} "
            f"frames. Rerun the same command to resume. Status: {args.out}/status.json",
            file=sys.stderr,
        )
        return PREEMPTED_EXIT_CODE
    from collabmarl.sweep.slurm import job_states
    from collabmarl.sweep.slurm_executor import SlurmExecutor

    print(format_table(status, job_states(args.out, list(status.runs))))
    if isinstance(executor, SlurmExecutor) and executor.detach:
        print(
            f"submitted {len(executor.submitted)} job(s), adopted {len(executor.adopted)}; "
            f"collab benchmark status {args.out} shows them. Rerun this command to collect "
            "them and resubmit what failed or was cancelled.",
            file=sys.stderr,
        )
    return 1 if status.counts()["failed"] else 0
