"""The built wheel installs into a fresh venv, ships its YAML configs and trains.

It builds from a copy of the sources, so nothing is written into the checkout, and installs
with the project's constraints (the CPU torch first), as `make install` does; the install
takes minutes, hence heavy.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.heavy


def _run(*cmd: str | Path, cwd: Path, timeout: int = 900) -> str:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    done = subprocess.run(
        [str(c) for c in cmd],
        cwd=cwd,
        env={**env, "OMP_NUM_THREADS": "1"},
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert done.returncode == 0, f"{cmd}: {done.stderr[-3000:]}"
    return done.stdout


def test_the_wheel_installs_ships_its_configs_and_trains(tmp_path):
    source = tmp_path / "source"
    source.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, source / name)
    shutil.copytree(ROOT / "src", source / "src", ignore=shutil.ignore_patterns("__pycache__"))
    _run(
        sys.executable,
        "-m",
        "build",
        "--wheel",
        "--no-isolation",
        "--outdir",
        tmp_path / "dist",
        cwd=source,
    )
    (wheel,) = (tmp_path / "dist").glob("collab_marl-*.whl")

    venv = tmp_path / "venv"
    _run(sys.executable, "-m", "venv", venv, cwd=tmp_path)
    pip = venv / "bin" / "pip"
    _run(pip, "install", "--quiet", "torch==2.13.0", cwd=tmp_path)
    _run(pip, "install", "--quiet", "-c", ROOT / "constraints.txt", wheel, cwd=tmp_path)

    where = _run(
        venv / "bin" / "python", "-c", "import collabmarl; print(collabmarl.__file__)", cwd=tmp_path
    )
    package = Path(where.strip()).parent
    assert package.is_relative_to(venv)
    for config in (
        "config.yaml",
        "experiment/smoke.yaml",
        "experiment/cpu.yaml",
        "task_coalitions.yaml",
    ):
        assert (package / "conf" / config).is_file(), config

    assert "commands:" in _run(venv / "bin" / "collab", "--help", cwd=tmp_path)
    out = _run(
        venv / "bin" / "collab",
        "train",
        "algorithm=mappo",
        "task=vmas/balance",
        "experiment=smoke",
        f"experiment.save_folder={tmp_path / 'runs'}",
        cwd=tmp_path,
    )
    assert "run folder:" in out
    (run,) = (tmp_path / "runs").iterdir()
    assert (run / "collab_config.yaml").is_file()
