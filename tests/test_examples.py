"""The scripts in examples/ run, in smoke mode, and print what their docstrings promise."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}


def _run(script: str, *args: str, cwd: Path, timeout: int = 300, home: Path | None = None) -> str:
    done = subprocess.run(
        [sys.executable, str(ROOT / "examples" / script), *args, "--smoke"],
        cwd=cwd,
        env=ENV if home is None else {**ENV, "HOME": str(home)},
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


def test_train_with_label(tmp_path):
    out = _run("train_with_label.py", "--out", str(tmp_path / "runs"), cwd=tmp_path)
    assert "c-mappo after 200 frames: mean return" in out
    (folder,) = (tmp_path / "runs").iterdir()
    assert folder.name.startswith("c-mappo_balance_mlp")
    assert (folder / "collab_config.yaml").exists()


def test_entropy_of_trajectory(tmp_path):
    out = _run("entropy_of_trajectory.py", cwd=tmp_path)
    header = out.splitlines()[0].split()
    assert header == ["frame", "H1", "H2", "Hinf", "n_communities", "nmi"]
    assert "last frame: communities" in out


def test_report_from_sweep(tmp_path):
    sweep = ROOT / "results" / "cpu-balance-wheel" / "sweep"
    out = _run("report_from_sweep.py", str(sweep), "--out", str(tmp_path / "report"), cwd=tmp_path)
    assert "P(c-mappo > mappo)" in out
    assert (tmp_path / "report" / "index.html").exists()


def test_pettingzoo_sb3(tmp_path):
    out = _run("pettingzoo_sb3.py", cwd=tmp_path)
    assert "labels {'agent_0': 0, 'agent_1': 1, 'agent_2': 2}, observation 21 columns" in out
    assert "4 episodes: mean H2" in out  # 4 env copies x 25 steps (300 rows) / 25-step episodes
    assert "last episode's communities: [" in out


def test_pettingzoo_rllib(tmp_path):
    # Ray's start and RLlib's import take most of it; on a loaded machine, minutes. $HOME is a
    # scratch folder: every RLlib Algorithm makes a run folder in ~/ray_results
    out = _run("pettingzoo_rllib.py", cwd=tmp_path, timeout=600, home=tmp_path)
    assert "module observation: 21 columns" in out
    assert "iteration 1: return " in out and "H2 " in out and "NMI vs labels " in out
    assert not (tmp_path / ".ray").exists()  # RaySession writes no token under $HOME


def test_pettingzoo_skrl(tmp_path):
    out = _run("pettingzoo_skrl.py", cwd=tmp_path)
    assert "observation 21 columns, state 63" in out
    assert "25 steps; agent_0's reward over the last rollout: -" in out
