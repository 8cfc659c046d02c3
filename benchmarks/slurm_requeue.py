"""A Slurm job requeued mid-run (``scontrol requeue``): recovery time, frames lost, rows logged.

A single-node Slurm on this machine, in a network namespace of its own
(:class:`~collabmarl.sweep.local_slurm.NamespacedSlurm`), and
``collab benchmark run GRID --out DIR --executor slurm`` as the driver, in that namespace. One
run (MAPPO on balance, the smoke preset for ``--iters`` iterations, a checkpoint every batch of
200 frames). Once it has checkpointed 400 frames, ``scontrol requeue`` its job: Slurm sends
SIGTERM, the run checkpoints the iteration in progress and stops, and Slurm puts the same job
back in the queue; the requeued job resumes from that checkpoint.

Printed: the recovery time, from the requeue to the requeued job's attempt starting
(``attempts.jsonl``) and to it training again (its first ``progress.json`` past the checkpoint),
the frames lost (collected before the requeue but after the checkpoint the requeued job resumed
from), and whether each iteration was logged once.

Usage: .venv/bin/python benchmarks/slurm_requeue.py [--iters 40] [--keep DIR]   (as root, with
Debian's slurm-wlm and munge installed)
"""

from __future__ import annotations

import argparse
import contextlib
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml

COLLAB = str(Path(sys.executable).with_name("collab"))


def requeue(
    root: Path, *, iters: int = 40, release: bool = False, cluster: Any = None
) -> dict[str, Any]:
    """Run the scenario under ``root``; returns what it measured and the paths to check.

    Slurm holds a requeued job back for a while (until its ``EligibleTime``, measured here)
    before it may start again; ``release`` lets it start at once instead (``scontrol update
    StartTime=now``), as the tests do to save that wait. ``cluster``: a running
    :class:`~collabmarl.sweep.local_slurm.NamespacedSlurm` to use (default: a new one).
    """
    from collabmarl.runs import find_runs, read_scalar
    from collabmarl.sweep.grid import expand, load_grid
    from collabmarl.sweep.local_cluster import wait_for
    from collabmarl.sweep.local_slurm import NamespacedSlurm
    from collabmarl.sweep.slurm import SlurmRecord
    from collabmarl.sweep.status import RunFiles, read_json

    root.mkdir(parents=True, exist_ok=True)
    grid_file = root / "grid.yaml"
    grid_file.write_text(
        yaml.safe_dump(
            {
                "tasks": ["vmas/balance"],
                "algorithms": ["mappo"],
                "variants": ["none"],
                "seeds": [0],
                "experiment": "smoke",
                "checkpoint_interval": 200,
                "overrides": [f"experiment.max_n_iters={iters}", "experiment.evaluation=false"],
            }  # fmt: skip
        )
    )
    sweep = root / "sweep"
    (run,) = expand(load_grid(str(grid_file)))
    files = RunFiles.of(sweep, run.run_id)
    with contextlib.ExitStack() as stack:
        slurm = cluster or stack.enter_context(NamespacedSlurm(root / "slurm"))
        log = root / "driver.log"
        with open(log, "w") as out:
            driver = subprocess.Popen(
                slurm.command([COLLAB, "benchmark", "run", str(grid_file), "--out", str(sweep),
                               "--executor", "slurm", "--no-progress"]),
                env=slurm.env(), stdout=out, stderr=subprocess.STDOUT,
            )  # fmt: skip
        try:
            wait_for(lambda: files.checkpoint_frames() >= 400, 300, "a checkpoint at 400 frames")
            record = SlurmRecord.read(files.folder)
            assert record is not None
            first = files.read_attempts()[-1]
            requeued_at = time.time()
            slurm.run(["scontrol", "requeue", record.job_id], check=True)
            pending = wait_for(
                lambda: "JobState=PENDING" in (job := slurm.run(["scontrol", "show", "job",
                                                                 record.job_id]).stdout) and job,
                120, "the requeued job to be pending",
            )  # fmt: skip
            begin = _begin_time(pending)
            if release:
                slurm.run(["scontrol", "update", f"JobId={record.job_id}", "StartTime=now"],
                          check=True)  # fmt: skip
            wait_for(lambda: not Path(f"/proc/{first['pid']}").exists(), 300,
                     "the first job's run to exit")  # fmt: skip
            frames_before = int(read_json(files.progress)["frames"])  # its last batch

            def resumed() -> dict[str, Any] | None:
                attempts = files.read_attempts()
                return attempts[-1] if len(attempts) > 1 else None

            retry = wait_for(resumed, 300, "the requeued job to start")
            training = wait_for(
                lambda: (p := read_json(files.progress)) and p["pid"] == retry["pid"]
                and p["frames"] > retry["resumed_from"] and p,
                300, "the requeued job to train",
            )  # fmt: skip
            exit_code = driver.wait(timeout=600)
        finally:
            if driver.poll() is None:
                driver.kill()
        restarts = slurm.run(["scontrol", "show", "job", record.job_id]).stdout
    (folder,) = find_runs(files.folder)
    steps, _ = read_scalar(folder, "counters_total_frames")
    return {
        "sweep": sweep,
        "run_id": run.run_id,
        "job_id": record.job_id,
        "exit_code": exit_code,
        "driver_log": log,
        "first": first,
        "retry": retry,
        "iters": iters,
        "frames_before": frames_before,
        "held_s": begin - requeued_at,
        "recovery_s": retry["start"] - requeued_at,
        "training_again_s": training["time"] - requeued_at,
        "frames_lost": frames_before - retry["resumed_from"],
        "steps": steps.tolist(),
        "restarts": next((w for w in restarts.split() if w.startswith("Restarts=")), "?"),
    }


def _begin_time(job: str) -> float:
    """Unix time of ``EligibleTime=`` (when a held job may start) in ``scontrol show job``
    output, local time."""
    stamp = next(w for w in job.split() if w.startswith("EligibleTime=")).split("=", 1)[1]
    return time.mktime(time.strptime(stamp, "%Y-%m-%dT%H:%M:%S"))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iters", type=int, default=40)
    parser.add_argument("--keep", type=Path, default=None, help="keep the scenario here")
    parser.add_argument("--release", action="store_true", help="let the requeued job start at once")
    args = parser.parse_args(argv)
    root = args.keep or Path(tempfile.mkdtemp(prefix="collab-slurm-requeue-"))
    out = requeue(root, iters=args.iters, release=args.release)
    once = out["steps"] == list(range(out["iters"]))
    held = "released at once" if args.release else f"held by Slurm for {out['held_s']:.0f} s"
    print(
        f"requeue of job {out['job_id']} ({out['restarts']}), {held}: the requeued job's run "
        f"started {out['recovery_s']:.1f} s after the requeue and was training again after "
        f"{out['training_again_s']:.1f} s; it resumed from {out['retry']['resumed_from']} "
        f"frames, the first job had reached {out['frames_before']}: {out['frames_lost']} "
        f"frames lost; each of {out['iters']} iterations logged once: {once}; driver exit "
        f"{out['exit_code']}; scenario in {root}"
    )
    return 0 if out["exit_code"] == 0 and once else 1


if __name__ == "__main__":
    sys.exit(main())
