"""The safety tests' trained run, and how many hostile inputs they tried, per reader, printed
after the run."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from collabmarl.experiment.build import build_experiment, compose_config


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:  # type: ignore[no-untyped-def]
    """One smoke run of MAPPO on balance (with its default label), per test module: the run
    folder that payloads are planted into, always in a copy."""
    save = tmp_path_factory.mktemp("trained")
    overrides = ["algorithm=mappo", "task=vmas/balance", "experiment=smoke"]
    experiment = build_experiment(compose_config([*overrides, f"experiment.save_folder={save}"]))
    experiment.run()
    experiment.close()
    return Path(experiment.folder_name)


def pytest_terminal_summary(terminalreporter) -> None:  # type: ignore[no-untyped-def]
    hostile = sys.modules.get("collabmarl_safety_hostile")
    if hostile is not None and hostile.TALLY:
        terminalreporter.section("hostile inputs tried")
        terminalreporter.write_line(hostile.summary())
