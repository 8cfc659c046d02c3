"""The chaos harness (``benchmarks/chaos_sweep.py``), short: two runs of three iterations on the
local executor through a schedule of three faults (driver SIGKILL, SIGTERM, a second
driver), restarted as a user would; then every end check of the harness must hold, and the
checks must see a row logged twice and a temporary file left behind."""

from __future__ import annotations

import json

import pytest

from collabmarl.runs import find_runs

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
