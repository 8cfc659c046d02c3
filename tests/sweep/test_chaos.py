"""The chaos harness (``benchmarks/chaos_sweep.py``), short: two runs of three iterations on the
local executor through a schedule of three faults (driver SIGKILL, SIGTERM, a second
driver), restarted as a user would; then every end check of the harness must hold, and the
checks must see a row logged twice and a temporary file left behind.

Heavy: the same on a two-node Ray cluster on 127.0.0.1 (a worker SIGKILLed, the second node
lost, a worker SIGTERMed) and on the single-node Slurm in its network namespace (a job step
SIGKILLed, a running job requeued, slurmd SIGKILLed, a job step SIGTERMed)."""

from __future__ import annotations

import json
import os
import shutil
import time

import pytest

from collabmarl.runs import find_runs
from collabmarl.sweep import worker
from collabmarl.sweep.executors import Executor
from collabmarl.sweep.grid import GridSpec, expand
from collabmarl.sweep.local_slurm import PROGRAMS
from collabmarl.sweep.runner import run_sweep
from collabmarl.sweep.status import RunFiles

KINDS = ("driver SIGKILL", "driver SIGTERM", "second driver")


@pytest.fixture(scope="module")
def chaos(benchmark_script):
    return benchmark_script("chaos_sweep")


@pytest.mark.timeout(900)
def test_a_short_storm_of_faults_loses_nothing_and_trains_nothing_twice(chaos, tmp_path):
    grid = tmp_path / "grid.yaml"
    grid.write_text(json.dumps(chaos.grid_of(seeds=1, iters=3, variants=("none", "c"))))
    assert chaos.schedule(3, 3, 6.0, KINDS) == chaos.schedule(3, 3, 6.0, KINDS)  # it replays
    # One fault of each kind, early enough that the sweep cannot finish first, however fast the
    # machine: each fault ends or hits a driver, which then starts again from its checkpoints.
    plan = [chaos.Fault("driver SIGTERM", 5.0), chaos.Fault("driver SIGKILL", 5.0),
            chaos.Fault("second driver", 2.0)]  # fmt: skip
    sweep = tmp_path / "sweep"
    storm = chaos.run_storm(grid, sweep, plan, tmp_path / "logs", disk=None, max_drivers=12)
    assert storm.problems == []
    assert sum(storm.delivered.values()) == len(plan)
    checks = chaos.check_sweep(sweep, storm, tmp_path / "report")
    failed = [(name, detail) for name, ok, detail in checks if not ok]
    assert failed == [], failed
    assert chaos.frames_again(sweep, storm) >= 0

    # The checks can fail: an iteration's row logged twice, and a temporary file left behind.
    run = find_runs(sweep / "runs")[0]
    csv = run / run.name / "scalars" / "counters_iter.csv"
    csv.write_text(csv.read_text() + "1,1.0\n")
    (run / ".status.json.abcd1234").write_text("{}")
    again = {name: ok for name, ok, _ in chaos.check_sweep(sweep, storm, None)}
    assert not again["iteration rows once"] and not again["no temporary/partial file"]
    assert again["every run done"] and again["no run trained twice at once"]


def test_the_progress_that_times_the_faults_counts_each_runs_frames_once(chaos):
    storm = chaos.Storm(runs=3)
    assert storm.progress() == 0.0  # no run has written progress yet
    storm.budget = 400
    # Run a: one attempt reached 400, the next resumed at 200 and is at 300; run b at 200;
    # run c not started. What counts is the most each run reached: (400 + 200 + 0) / 1200.
    storm.wrote = {("a", 1): (1.0, 400), ("a", 2): (2.0, 300), ("b", 3): (1.5, 200)}
    assert storm.progress() == 0.5
    with pytest.raises(ValueError, match="in \\[0, 1\\), not 1.0"):
        chaos.Fault("driver SIGKILL", 1.0, at=1.0)
    plan = chaos.schedule(7, 40, 3.0, KINDS)
    ats = [f.at for f in plan]
    assert ats == sorted(ats) and ats[0] >= 0 and ats[-1] < chaos.LAST_AT


# What the storm found: a writer SIGKILLed between creating its temporary file and renaming it
# (a driver writes the status every second, an attempt its progress every batch) left the
# temporary file for good. The next writer, holding the same lock, removes it.


def test_an_attempt_removes_what_a_killed_attempt_left_half_written(tmp_path, monkeypatch):
    (run,) = expand(GridSpec(tasks=["vmas/balance"], algorithms=["mappo"], variants=["c"],
                             seeds=[0], experiment="smoke"))  # fmt: skip
    folder = RunFiles.of(tmp_path, run.run_id).folder
    dead = [
        ".progress.json.ab12cd34",
        ".result.json.zz_99yy0",
        "bm/.bm.json.q1w2e3r4",
        "bm/bm/scalars/.eval_reward.csv.0a1b2c3d",
        "bm/checkpoints/.checkpoint_400.pt.partial",
    ]
    kept = [".slurm.json.aaaabbbb", ".slurm.sh.ccccdddd", "bm/checkpoints/checkpoint_200.pt",
            ".progress.json.short", "bm/.hydra/config.yaml"]  # fmt: skip
    for name in dead + kept:
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text("x")

    def train(*args, **kwargs):
        raise RuntimeError("stopped here: the test is about what came before")

    monkeypatch.setattr(worker, "_train", train)
    record = worker.execute_run(run, worker.Job(sweep_dir=str(tmp_path), session="s"))
    assert record["state"] == "failed" and "stopped here" in record["error"]
    assert [n for n in dead if (folder / n).exists()] == []
    assert [n for n in kept if not (folder / n).exists()] == []
    log = (folder / "log.txt").read_text()
    assert f"removed runs/{run.run_id}/.progress.json.ab12cd34, left by a write" in log


class _Failing(Executor):
    def run(self, runs, job):
        for run in runs:
            yield run, {"state": "failed", "start": time.time(), "error": "x"}


def test_a_driver_removes_what_a_killed_driver_left_half_written(tmp_path):
    grid = GridSpec(tasks=["vmas/balance"], algorithms=["mappo"], variants=["none"], seeds=[0],
                    experiment="smoke")  # fmt: skip
    tmp_path.mkdir(exist_ok=True)
    left = [tmp_path / ".status.json.ab12cd34", tmp_path / ".grid.yaml.x_y_z_12"]
    other = tmp_path / ".notes.txt.abcdefgh"  # not a driver's file: not the driver's to remove
    for path in [*left, other]:
        path.write_text("{")
    run_sweep(grid, tmp_path, _Failing(), progress=False)
    assert [p.name for p in left if p.exists()] == [] and other.exists()


def test_a_slurm_driver_removes_what_a_killed_driver_left_of_a_jobs_files(tmp_path, monkeypatch):
    import collabmarl.sweep.slurm_executor as slurm_executor

    (run,) = expand(GridSpec(tasks=["vmas/balance"], algorithms=["mappo"], variants=["c"],
                             seeds=[0], experiment="smoke"))  # fmt: skip
    folder = RunFiles.of(tmp_path, run.run_id).folder
    folder.mkdir(parents=True)
    left = [folder / ".slurm.json.ab12cd34", folder / ".slurm.sh.zz_99yy0"]
    other = folder / ".progress.json.ab12cd34"  # an attempt's: the next attempt's to remove
    for path in [*left, other]:
        path.write_text("{")
    monkeypatch.setattr(slurm_executor, "queue", dict)  # no job of the sweep's is queued
    submitted = []
    monkeypatch.setattr(slurm_executor.SlurmExecutor, "_submit",
                        lambda self, run, job, tries: submitted.append(run.run_id))  # fmt: skip
    executor = slurm_executor.SlurmExecutor(detach=True)
    assert list(executor.run([run], worker.Job(sweep_dir=str(tmp_path), session="s"))) == []
    assert submitted == [run.run_id]
    assert [p.name for p in left if p.exists()] == [] and other.exists()


def _short_storm(chaos, tmp_path, executor, kinds):
    """Two runs of two iterations on ``executor`` through one fault of each of ``kinds``; every
    fault must hit something and every end check must hold.

    The faults come at progress points below one half (the last once both runs are past their
    first iteration, or one run is through both), so that the sweep cannot end first, however
    fast the machine: a schedule in seconds let the sweep on an idle machine end before its
    last fault."""
    grid = tmp_path / "grid.yaml"
    grid.write_text(json.dumps(chaos.grid_of(seeds=1, iters=2, variants=("none", "c"))))
    plan = [chaos.Fault(kind, gap=2.0, hold=1.0 + 0.7 * i, at=i / (2 * len(kinds)))
            for i, kind in enumerate(kinds)]  # fmt: skip
    sweep = tmp_path / "sweep"
    with chaos.target_of(executor, tmp_path / "cluster") as target:
        storm = chaos.run_storm(grid, sweep, plan, tmp_path / "logs", target=target,
                                max_drivers=12)  # fmt: skip
    assert storm.problems == []
    assert storm.undelivered == 0 and storm.missed == {}
    assert storm.delivered == {kind: 1 for kind in kinds}
    checks = chaos.check_sweep(sweep, storm, tmp_path / "report")
    failed = [(name, detail) for name, ok, detail in checks if not ok]
    assert failed == [], failed
    return storm


@pytest.mark.heavy
@pytest.mark.timeout(1500)
def test_a_short_storm_on_a_two_node_ray_cluster_loses_nothing(chaos, tmp_path, monkeypatch):
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    for key in ("RAY_ADDRESS", "RAY_AUTH_TOKEN", "RAY_AUTH_TOKEN_PATH", "RAY_AUTH_MODE"):
        monkeypatch.delenv(key, raising=False)
    storm = _short_storm(chaos, tmp_path, "ray", chaos.RAY_KINDS)
    assert not (home / ".ray").exists(), "Ray wrote under $HOME"
    print(f"ray: {len(storm.drivers)} drivers, {storm.wall_s:.0f} s")


@pytest.mark.heavy
@pytest.mark.skipif(
    any(shutil.which(p) is None for p in PROGRAMS) or os.geteuid() != 0,
    reason="needs root and Debian's slurm-wlm and munge (.ci/run installs them)",
)
@pytest.mark.timeout(1500)
def test_a_short_storm_on_slurm_loses_nothing(chaos, tmp_path):
    storm = _short_storm(chaos, tmp_path, "slurm", chaos.SLURM_KINDS)
    print(f"slurm: {len(storm.drivers)} drivers, {storm.wall_s:.0f} s")
