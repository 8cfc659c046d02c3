"""``collab benchmark``: parsing, errors, and the status table."""

from __future__ import annotations

import pytest

from collabmarl.cli import main as collab_main
from collabmarl.errors import CollabError
from collabmarl.sweep.cli import main


def test_grids_lists_the_shipped_grids(capsys):
    assert collab_main(["benchmark", "grids"]) == 0
    out = capsys.readouterr().out
    assert "paper-cpu    56 runs, experiment=cpu" in out
    assert "paper       168 runs" in out and "smoke         4 runs" in out


def test_status_of_a_missing_folder(tmp_path):
    with pytest.raises(CollabError, match=r"sweep folder '.*nope' does not exist"):
        main(["status", str(tmp_path / "nope")])


def test_address_needs_the_ray_executor(tmp_path):
    # run is the default subcommand
    with pytest.raises(CollabError, match="--address joins a Ray cluster; it needs --executor ray"):
        main(["smoke", "--out", str(tmp_path), "--executor", "local", "--address", "auto"])


def test_bad_config_stops_the_sweep_before_anything_runs(tmp_path):
    grid = tmp_path / "g.yaml"
    grid.write_text("tasks: [vmas/balance]\nalgorithms: [mapo]\nexperiment: smoke\n")
    with pytest.raises(CollabError, match="mapo"):
        main(["run", str(grid), "--out", str(tmp_path / "sweep"), "--executor", "local"])
    assert not (tmp_path / "sweep").exists()


def test_checkpoint_interval_must_fit_the_batch(tmp_path):
    grid = tmp_path / "g.yaml"
    grid.write_text(
        "tasks: [vmas/balance]\nalgorithms: [mappo]\nexperiment: smoke\ncheckpoint_interval: 300\n"
    )
    with pytest.raises(CollabError, match=r"run mappo_balance_s0_\w+: .*checkpoint_interval"):
        main(["run", str(grid), "--out", str(tmp_path / "s"), "--executor", "local"])


def test_local_run_then_status_table(tmp_path, capsys):
    grid = tmp_path / "g.yaml"
    grid.write_text("tasks: [vmas/wheel]\nalgorithms: [mappo]\nvariants: [c]\nexperiment: smoke\n")
    out = tmp_path / "sweep"
    args = ["run", str(grid), "--out", str(out), "--executor", "local", "--no-progress"]
    assert main([*args, "--override", "task.max_steps=50"]) == 0
    capsys.readouterr()
    assert main(["status", str(out)]) == 0
    table = capsys.readouterr().out
    assert "c-mappo_wheel_s0_" in table and "200/200" in table
    assert "0 pending, 0 running, 1 done, 0 failed of 1 runs" in table
    # the override is part of the run's identity: without it, it is another run
    assert main(args) == 0
    assert "2 done, 0 failed of 2 runs" in capsys.readouterr().out
