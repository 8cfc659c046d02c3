"""SIGTERM, as a scheduler sends it, to ``collab train`` and to a sweep driver: the iteration in
progress is checkpointed before the process exits, no frame is lost, and the next command
resumes from that checkpoint with every iteration logged once."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from collabmarl.errors import CollabError
from collabmarl.experiment.preemption import PREEMPTED_EXIT_CODE
from collabmarl.runs import find_runs, read_scalar
from collabmarl.sweep.grid import GridSpec, expand
from collabmarl.sweep.local_cluster import wait_for
from collabmarl.sweep.status import RunFiles, read_json

pytestmark = [pytest.mark.timeout(420), pytest.mark.heavy]

# Smoke runs of many iterations, evaluated only at the start and the end, so that a SIGTERM
# lands part way through.
SMOKE = ["experiment=smoke", "experiment.max_n_iters=6", "experiment.evaluation_interval=1200"]


def collab(*args: str, **kwargs) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "collabmarl.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kwargs,
    )


def iterations(run: Path) -> np.ndarray:
    steps, _ = read_scalar(run, "counters_total_frames")
    return steps


def wait_for_iterations(root: Path, n: int, process: subprocess.Popen, timeout: float = 240):
    """The run under ``root``, once it has logged ``n`` iterations; fails if ``process`` ends."""

    def reached() -> Path | None:
        assert process.poll() is None, process.communicate()
        runs = find_runs(root)
        try:
            return runs[0] if runs and len(iterations(runs[0])) >= n else None
        except CollabError:  # no scalars yet, or the csv is being written
            return None

    return wait_for(reached, timeout, f"a run under {root} to log {n} iterations")


def checkpoints(run: Path) -> list[int]:
    return sorted(int(p.stem.rsplit("_", 1)[1]) for p in (run / "checkpoints").glob("*.pt"))


def test_sigterm_to_collab_train_checkpoints_the_iteration_and_resumes(tmp_path):
    save = tmp_path / "runs"
    args = ["algorithm=mappo", "task=vmas/balance", *SMOKE, f"experiment.save_folder={save}"]
    process = collab("train", *args)
    run = wait_for_iterations(save, 2, process)
    sent = time.monotonic()
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=240)
    waited = time.monotonic() - sent
    assert process.returncode == PREEMPTED_EXIT_CODE, err
    (saved,) = checkpoints(run)
    logged = iterations(run)
    frames_lost = 200 * len(logged) - saved  # iterations trained minus iterations kept
    print(f"SIGTERM to collab train: exited after {waited:.1f} s, {frames_lost} frames lost")
    assert frames_lost == 0 and saved >= 400
    assert f"checkpoint_{saved}.pt" in err and "experiment.restore_file=" in err
    checkpoint = run / "checkpoints" / f"checkpoint_{saved}.pt"

    resumed = collab("train", f"experiment.restore_file={checkpoint}")
    out, err = resumed.communicate(timeout=240)
    assert resumed.returncode == 0, err
    np.testing.assert_array_equal(iterations(run), np.arange(6))


def test_sigterm_to_a_local_sweep_driver_resumes_in_the_next_sitting(tmp_path):
    grid = GridSpec(
        tasks=["vmas/balance"], algorithms=["mappo"], variants=["none"], seeds=[0],
        experiment="smoke", overrides=SMOKE[1:], checkpoint_interval=0,
    )  # fmt: skip
    grid_file = tmp_path / "grid.yaml"
    grid_file.write_text(yaml.safe_dump(grid.to_dict()))
    sweep = tmp_path / "sweep"
    command = ["benchmark", "run", str(grid_file), "--out", str(sweep), "--executor", "local"]
    driver = collab(*command, "--no-progress")
    run = wait_for_iterations(sweep, 2, driver)
    driver.send_signal(signal.SIGTERM)
    _, err = driver.communicate(timeout=240)
    assert driver.returncode == PREEMPTED_EXIT_CODE, err
    assert "stopped by SIGTERM" in err
    (saved,) = checkpoints(run)  # checkpoint_interval=0: only the SIGTERM wrote one
    assert 200 * len(iterations(run)) == saved
    (spec,) = expand(grid)
    files = RunFiles.of(sweep, spec.run_id)
    preempted = read_json(files.result)["preempted"]  # relative: the sweep folder may move
    checkpoint = f"runs/{spec.run_id}/{run.name}/checkpoints/checkpoint_{saved}.pt"
    assert preempted == {"checkpoint": checkpoint, "frames": saved}

    again = collab(*command, "--no-progress")
    _, err = again.communicate(timeout=300)
    assert again.returncode == 0, err
    attempts = files.read_attempts()
    assert [a["resumed_from"] for a in attempts] == [None, saved]
    np.testing.assert_array_equal(iterations(run), np.arange(6))
    assert os.path.isfile(files.result)
