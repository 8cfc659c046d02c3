"""Sweep throughput: the smoke grid on 2 Ray workers (1 thread each) vs the sequential executor.

Both executors run the same grid (by default the shipped ``smoke`` grid: 2 tasks x MAPPO x
{none, c} x 1 seed) into fresh folders, one after the other in this one process. Ray's start-up
is timed apart from the sweep: ``ray.init`` of a 2-CPU local instance, then one warm-up task per
worker that imports torch, BenchMARL and VMAS and composes one config (the sequential side has
done both in this process before its clock starts). Sweep times run from the first run submitted
to the last result; "mean run s" is the mean wall time of one run inside it.

Usage: .venv/bin/python benchmarks/sweep_throughput.py [--grid smoke] [--iters K] [--order ...]

``--iters K`` sets ``experiment.max_n_iters=K`` so that each run is longer and fixed costs
(env creation, evaluation, checkpointing) weigh less.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import torch


def _warm(run) -> int:
    """What the driver has done before the sequential clock starts: the imports (torch,
    BenchMARL, VMAS, Hydra) and one Hydra compose (``frame_budgets``)."""
    from collabmarl.sweep.runner import frame_budgets

    frame_budgets([run])
    time.sleep(0.5)  # hold the CPU so that the second warm-up lands on another worker
    return os.getpid()


def sequential(grid, folder: Path) -> float:
    from collabmarl.sweep.executors import LocalExecutor
    from collabmarl.sweep.runner import run_sweep

    start = time.perf_counter()
    with LocalExecutor() as executor:
        status = run_sweep(grid, folder, executor, progress=False)
    elapsed = time.perf_counter() - start
    return elapsed, _check(status)


def on_ray(grid, folder: Path) -> tuple[float, float, float]:
    import ray

    from collabmarl.sweep.grid import expand
    from collabmarl.sweep.ray_executor import RayExecutor, RaySession
    from collabmarl.sweep.runner import run_sweep

    start = time.perf_counter()
    session = RaySession(num_cpus=2).start()
    try:
        init = time.perf_counter() - start
        start = time.perf_counter()
        warm = ray.remote(num_cpus=1)(_warm)
        pids = ray.get([warm.remote(expand(grid)[0]) for _ in range(2)])
        warmup = time.perf_counter() - start
        if len(set(pids)) != 2:
            print(f"note: warm-up landed on {len(set(pids))} worker(s), not 2")
        start = time.perf_counter()
        with RayExecutor(session) as executor:
            status = run_sweep(grid, folder, executor, progress=False)
            elapsed = time.perf_counter() - start
            start = time.perf_counter()
    finally:
        session.shutdown()
    shutdown = time.perf_counter() - start
    return init + warmup + shutdown, warmup, elapsed, _check(status), shutdown


def _check(status) -> float:
    """Mean wall time of one run, after checking that every run is done."""
    counts = status.counts()
    if counts["done"] != len(status.runs):
        raise SystemExit(f"not every run finished: {counts}")
    return sum(r.elapsed_s for r in status.runs.values()) / len(status.runs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", default="smoke", help="shipped grid or YAML file")
    parser.add_argument("--iters", type=int, default=None, help="experiment.max_n_iters per run")
    parser.add_argument(
        "--order", choices=["local-first", "ray-first"], default="local-first", help="which first"
    )
    args = parser.parse_args()
    torch.set_num_threads(1)

    import collabmarl.sweep.worker  # noqa: F401  (the imports the warm-up pays on Ray)
    from collabmarl.sweep.grid import expand, load_grid

    grid = load_grid(args.grid)
    if args.iters is not None:
        grid.overrides = [*grid.overrides, f"experiment.max_n_iters={args.iters}"]
    n_runs = len(expand(grid))
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="sweep-bench-") as tmp:
        root = Path(tmp)
        if args.order == "local-first":
            local_s, local_run = sequential(grid, root / "local")
            fixed_s, warm_s, ray_s, ray_run, down_s = on_ray(grid, root / "ray")
        else:
            fixed_s, warm_s, ray_s, ray_run, down_s = on_ray(grid, root / "ray")
            local_s, local_run = sequential(grid, root / "local")

    load_after = os.getloadavg()[0]
    iters = "preset" if args.iters is None else str(args.iters)
    print(f"grid {args.grid}: {n_runs} runs, iterations per run: {iters}, order: {args.order}")
    print(f"{'executor':32s} {'wall s':>7s} {'runs/min':>9s} {'speedup':>8s} {'mean run s':>11s}")
    print(
        f"{'local (sequential, 1 thread)':32s} {local_s:7.1f} {60 * n_runs / local_s:9.1f} "
        f"{1:8.2f} {local_run:11.1f}"
    )
    print(
        f"{'ray (2 workers, 1 thread each)':32s} {ray_s:7.1f} {60 * n_runs / ray_s:9.1f} "
        f"{local_s / ray_s:8.2f} {ray_run:11.1f}"
    )
    init_s = fixed_s - warm_s - down_s
    print(
        f"ray start-up and shutdown, not in the sweep time: ray.init {init_s:.1f} s, "
        f"worker warm-up {warm_s:.1f} s, shutdown {down_s:.1f} s"
    )
    total = fixed_s + ray_s
    print(f"ray including start-up and shutdown: {total:.1f} s, speedup {local_s / total:.2f}")
    print(
        f"1-min load average before {load_before:.1f}, after {load_after:.1f} on "
        f"{os.cpu_count()} CPUs (other processes compete for the cores above 0)"
    )


if __name__ == "__main__":
    main()
