"""Node loss on a 2-node Ray cluster on this machine (127.0.0.1 only): recovery time, frames lost.

The cluster recipe of docs/sweeps.md: a head and a second node, each with 1 CPU, and
``collab benchmark run GRID --out DIR --address HEAD`` as a separate driver process. One run
(MAPPO on balance, the smoke preset with ``--iters`` iterations, a checkpoint every batch) is
sent to the second node: a task pinned to the head holds the head's CPU until the run has
started there, then lets go. Once the run has written a checkpoint, the second node's raylet is
SIGKILLed. Ray retries the run on the head (node death counts against ``--max-retries``) and the
retry resumes from the checkpoint.

Printed: the recovery time, from the kill to the retry starting on the head (``attempts.jsonl``)
and to the retry training again (its first ``progress.json``), when the retry's Ray worker
process started, and the frames lost: collected before the kill but after the checkpoint the
retry resumed from.

Usage: .venv/bin/python benchmarks/cluster_node_loss.py [--iters 4] [--keep DIR]

Killing processes on one machine closes their connections at once, so Ray learns of the death
at once. A machine that vanishes from the network is found dead by the GCS's health checks
instead, which adds their period times their failure threshold.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

COLLAB = str(Path(sys.executable).with_name("collab"))


def process_start(pid: int) -> float:
    """Unix time a process started (Linux ``/proc``)."""
    from collabmarl.sweep.status import proc_stat

    fields = proc_stat(pid)
    if fields is None:
        raise ProcessLookupError(f"process {pid} is gone: no /proc/{pid}/stat to read")
    uptime = float(Path("/proc/uptime").read_text().split()[0])
    return time.time() - uptime + int(fields[19]) / os.sysconf("SC_CLK_TCK")


def _hold(release: str, held: str) -> None:
    """Hold one CPU until ``release`` exists."""
    Path(held).touch()
    while not os.path.exists(release):
        time.sleep(0.1)


def node_loss(
    root: Path, *, iters: int = 4, watch: Callable[[str, Any, int], None] | None = None
) -> dict[str, Any]:
    """Run the scenario in ``root``; returns what happened (see the keys at the end).

    ``watch(stage, cluster, driver_pid)`` is called just before the kill (``"kill"``) and once
    the retry has started (``"retry"``), while every process of the cluster is up.
    """
    import ray
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    from collabmarl.sweep.grid import GridSpec, expand
    from collabmarl.sweep.local_cluster import LoopbackCluster, wait_for
    from collabmarl.sweep.ray_executor import RaySession
    from collabmarl.sweep.status import RunFiles, read_json

    grid = {
        "tasks": ["vmas/balance"],
        "algorithms": ["mappo"],
        "variants": ["none"],
        "experiment": "smoke",
        # a short episode: the evaluation after every batch stays cheap
        "overrides": [f"experiment.max_n_iters={iters}", "task.max_steps=50"],
        "checkpoint_interval": 200,
    }
    root.mkdir(parents=True, exist_ok=True)
    grid_file = root / "grid.yaml"
    grid_file.write_text(yaml.safe_dump(grid))
    sweep = root / "sweep"
    if ray.is_initialized():
        raise RuntimeError("this process is already connected to Ray; run it in a fresh one")
    (run,) = expand(GridSpec.from_dict(grid))
    files = RunFiles.of(sweep, run.run_id)
    release, held = root / "release", root / "held"

    with LoopbackCluster(head_cpus=1) as cluster:
        second = cluster.add_node(num_cpus=1)
        session = RaySession(cluster.address).start()  # this process: a driver for the hold
        driver = None
        try:
            pin = NodeAffinitySchedulingStrategy(cluster.head.node_id, soft=False)
            hold = ray.remote(num_cpus=1)(_hold).options(scheduling_strategy=pin)
            holding = hold.remote(str(release), str(held))
            wait_for(held.exists, 120, "the head's CPU to be held")
            command = [COLLAB, "benchmark", "run", str(grid_file), "--out", str(sweep)]
            command += ["--address", cluster.address, "--no-progress"]
            with open(root / "driver.log", "w") as log:
                driver = subprocess.Popen(
                    command, env=cluster.driver_env(), stdout=log, stderr=subprocess.STDOUT
                )
            first = wait_for(files.read_attempts, 180, "the run's first attempt")[0]
            first_node = cluster.node_of(first["pid"])
            release.touch()
            ray.get(holding, timeout=60)
            wait_for(lambda: files.checkpoint_frames() >= 200, 180, "a checkpoint")
            if watch is not None:
                watch("kill", cluster, driver.pid)
            frames_at_kill = read_json(files.progress)["frames"]
            checkpoint_at_kill = files.checkpoint_frames()
            ended_before_kill = files.result.is_file()
            killed = time.time()
            cluster.kill_node(second)
            retry = wait_for(lambda: files.read_attempts()[1:], 180, "the retry")[0]
            retry_node = cluster.node_of(retry["pid"])
            retry_process = process_start(retry["pid"])
            if watch is not None:
                watch("retry", cluster, driver.pid)

            def retry_training() -> float | None:
                progress = read_json(files.progress) or {}
                return time.time() if progress.get("pid") == retry["pid"] else None

            trained = wait_for(retry_training, 180, "the retry to train")
            exit_code = driver.wait(timeout=300)
        finally:
            if driver is not None and driver.poll() is None:
                driver.kill()
                driver.wait()
            session.shutdown()
        on_second = first_node is second
        on_head = retry_node is cluster.head
    return {
        "sweep": sweep,
        "run_id": run.run_id,
        "iters": iters,
        "exit_code": exit_code,
        "driver_log": root / "driver.log",
        "first": first,
        "retry": retry,
        "first_on_second_node": on_second,
        "retry_on_head": on_head,
        "ended_before_kill": ended_before_kill,
        "frames_at_kill": frames_at_kill,
        "checkpoint_at_kill": checkpoint_at_kill,
        "frames_lost": frames_at_kill - (retry["resumed_from"] or 0),
        "recovery_s": retry["start"] - killed,
        "retry_process_s": retry_process - killed,
        "training_again_s": trained - killed,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iters", type=int, default=4, help="iterations of 200 frames")
    parser.add_argument("--keep", type=Path, default=None, help="keep the sweep folder here")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="node-loss-") as tmp:
        root = Path(tmp) if args.keep is None else args.keep
        start = time.perf_counter()
        out = node_loss(root, iters=args.iters)
        wall = time.perf_counter() - start
        if out["exit_code"] != 0:
            raise SystemExit(f"the sweep exited {out['exit_code']}; see {out['driver_log']}")
    first, retry = out["first"], out["retry"]
    print(f"run {out['run_id']}: {out['iters']} iterations of 200 frames, checkpoint each")
    print(
        f"first attempt pid {first['pid']} on the second node: {out['first_on_second_node']}; "
        f"retry pid {retry['pid']} on the head: {out['retry_on_head']}"
    )
    print(
        f"killed at {out['frames_at_kill']} frames (checkpoint {out['checkpoint_at_kill']}); "
        f"retry resumed from {retry['resumed_from']}: {out['frames_lost']} frames lost"
    )
    print(
        f"recovery: retry started {out['recovery_s']:.1f} s after the kill, "
        f"training again after {out['training_again_s']:.1f} s"
    )
    print(
        f"  of which: its Ray worker process started {out['retry_process_s']:.1f} s after the "
        "kill (negative: started before it); the rest is the worker importing torch and BenchMARL"
    )
    print(f"scenario wall time {wall:.0f} s; 1-min load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
