"""Sweeps on a local Ray instance: a smoke grid, a run that raises, a SIGKILLed worker, and a
SIGKILLed driver. One Ray instance serves the module (see conftest.py)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading

import numpy as np
import pytest
import yaml

from collabmarl.runs import find_runs, read_scalar
from collabmarl.sweep.grid import GridSpec, expand
from collabmarl.sweep.local_cluster import wait_for
from collabmarl.sweep.ray_executor import RayExecutor
from collabmarl.sweep.runner import run_sweep
from collabmarl.sweep.status import RunFiles, SweepStatus, read_json
from collabmarl.sweep.worker import is_locked

pytestmark = pytest.mark.timeout(240)

BENCHMARK = [sys.executable, "-m", "collabmarl.cli", "benchmark"]


def test_smoke_grid_finishes_with_right_folders_and_status(ray_session, tmp_path):
    grid = GridSpec(
        tasks=["vmas/balance", "vmas/wheel"],
        algorithms=["mappo"],
        variants=["none", "c"],
        seeds=[0],
        experiment="smoke",
        checkpoint_interval=200,
    )
    with RayExecutor() as executor:
        status = run_sweep(grid, tmp_path, executor, progress=False)
    runs = expand(grid)
    assert status.counts() == {"pending": 0, "running": 0, "done": 4, "failed": 0}
    assert len(find_runs(tmp_path)) == 4  # collab report can take the sweep folder
    reloaded = SweepStatus.load(tmp_path)
    pids = set()
    for run in runs:
        row = reloaded.runs[run.run_id]
        assert (row.state, row.attempts, row.frames, row.max_frames) == ("done", 1, 200, 200)
        assert row.resumed_from is None and row.finished >= row.started
        (folder,) = find_runs(tmp_path / "runs" / run.run_id)
        assert row.run_folder == f"runs/{run.run_id}/{folder.name}"  # the sweep folder may move
        assert reloaded.run_folder(run.run_id) == folder
        assert folder.name.startswith(f"{run.variant}_{run.task.split('/')[1]}_mlp")
        assert (folder / "checkpoints" / "checkpoint_200.pt").is_file()
        _, rewards = read_scalar(folder, "collection_reward_reward_mean")
        assert len(rewards) == 1 and np.isfinite(rewards).all()
        pids.add(RunFiles.of(tmp_path, run.run_id).read_attempts()[0]["pid"])
    assert os.getpid() not in pids  # the runs ran in Ray workers, not here


def test_run_that_raises_is_failed_with_traceback_and_others_finish(ray_session, tmp_path):
    grid = GridSpec(
        tasks=["vmas/balance", "vmas/wheel"],
        algorithms=["mappo"],
        variants=["c"],
        seeds=[0],
        experiment="smoke",
        # wheel has 4 agents: a 3-label layout raises when the run builds its task
        task_overrides={"vmas/wheel": ["coalition.layout=[0,0,1]"]},
    )
    with RayExecutor() as executor:
        status = run_sweep(grid, tmp_path, executor, progress=False)
    by_task = {r.task: r for r in status.runs.values()}
    assert by_task["vmas/balance"].state == "done"
    failed = by_task["vmas/wheel"]
    assert failed.state == "failed"
    assert "Traceback" in failed.error and "coalition.layout=[0,0,1]" in failed.error
    saved = read_json(tmp_path / "status.json")
    assert [r["state"] for r in saved["runs"]] == ["done", "failed"]
    assert saved["counts"]["failed"] == 1


@pytest.mark.heavy
def test_sigkilled_worker_is_retried_and_resumes_from_its_checkpoint(ray_session, tmp_path):
    grid = GridSpec(
        tasks=["vmas/balance"],
        algorithms=["mappo"],
        variants=["none"],
        seeds=[0],
        experiment="smoke",
        overrides=["experiment.max_n_iters=8", "experiment.evaluation=false"],
        checkpoint_interval=200,
    )
    (run,) = expand(grid)
    files = RunFiles.of(tmp_path, run.run_id)
    outcome = {}

    def drive():
        with RayExecutor(max_retries=2) as executor:
            outcome["status"] = run_sweep(grid, tmp_path, executor, progress=False)

    driver = threading.Thread(target=drive)
    driver.start()
    wait_for(lambda: files.checkpoint_frames() >= 400, 120, "a checkpoint")
    killed_pid = read_json(files.progress)["pid"]
    frames_at_kill = files.checkpoint_frames()
    os.kill(killed_pid, signal.SIGKILL)
    driver.join(timeout=180)
    assert not driver.is_alive()

    row = outcome["status"].runs[run.run_id]
    assert row.state == "done", row.error
    first, second = files.read_attempts()
    assert first["pid"] == killed_pid and second["pid"] != killed_pid
    assert first["resumed_from"] is None
    assert second["resumed_from"] >= frames_at_kill >= 400
    result = read_json(files.result)
    # BenchMARL's restored counters: the retry started where the checkpoint left off
    assert result["start_iter"] == second["resumed_from"] // 200 > 0
    assert (result["iters"], result["frames"]) == (8, 1600)
    (folder,) = find_runs(files.folder)
    steps, _ = read_scalar(folder, "counters_total_frames")
    assert steps.tolist() == list(range(8))  # each iteration logged once, none lost


@pytest.mark.heavy
def test_killed_driver_restarted_skips_finished_runs(ray_session, tmp_path):
    import ray

    grid = {
        "tasks": ["vmas/wheel"],
        "algorithms": ["mappo"],
        "variants": ["none", "c", "a"],
        "seeds": [0],
        "experiment": "smoke",
        "overrides": ["experiment.max_n_iters=10", "experiment.evaluation=false"],
        "checkpoint_interval": 200,
    }
    grid_file = tmp_path / "grid.yaml"
    grid_file.write_text(yaml.safe_dump(grid))
    sweep = tmp_path / "sweep"
    command = [
        *BENCHMARK, "run", str(grid_file), "--out", str(sweep),
        "--address", ray.get_runtime_context().gcs_address, "--no-progress",
    ]  # fmt: skip
    runs = expand(GridSpec.from_dict(grid))
    files = {r.run_id: RunFiles.of(sweep, r.run_id) for r in runs}

    def mid_grid() -> bool:
        """At least one run done, and one part way: past its first checkpoint, with at least 7
        of its 10 iterations to go, so that it cannot finish before its orphan is killed."""
        done = [f.result.is_file() for f in files.values()]
        partway = [
            not d and 200 <= f.checkpoint_frames() <= 600
            for f, d in zip(files.values(), done, strict=True)
        ]
        return any(done) and any(partway)

    first = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_for(mid_grid, 150, "one run done and one part way")
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait()
    # The driver's tasks outlive it until Ray notices the owner is gone: wait until no attempt
    # holds a run's lock, so that what the second driver finds is what is recorded below.
    wait_for(
        lambda: not any(is_locked(f.lock) for f in files.values()), 60, "the orphaned runs to stop"
    )
    finished = {i: read_json(f.result) for i, f in files.items() if f.result.is_file()}
    checkpoints = {i: f.checkpoint_frames() for i, f in files.items()}
    assert 0 < len(finished) < len(runs), "the driver must die mid-grid"

    second = subprocess.run(command, capture_output=True, text=True, timeout=200)
    assert second.returncode == 0, second.stderr[-3000:]
    status = SweepStatus.load(sweep)
    resumed = []
    assert all(r.state == "done" for r in status.runs.values())
    for run in runs:
        attempts = files[run.run_id].read_attempts()
        if run.run_id in finished:  # skipped: not run again, its record untouched
            assert len(attempts) == 1
            assert read_json(files[run.run_id].result) == finished[run.run_id]
        elif 0 < checkpoints[run.run_id] < 2000:  # resumed, not restarted from zero
            resumed.append(run.run_id)
            assert attempts[-1]["resumed_from"] >= checkpoints[run.run_id]
    assert resumed
    assert len(find_runs(sweep)) == len(runs)
    table = subprocess.run(
        [*BENCHMARK, "status", str(sweep)], capture_output=True, text=True, check=True
    ).stdout
    assert "3 done" in table and all(r.run_id in table for r in runs)
