"""``collab entropy`` and ``collab render --communities`` on random policies of other families:
PettingZoo MPE (``pettingzoo/simple_spread``) and MAgent2 (``magent/adversarial_pursuit``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from collabmarl.analysis.cli import main
from collabmarl.entropy import load_trajectory
from collabmarl.render.draw import HALO_PALETTE
from collabmarl.render.episodes import RenderConfig, render_episodes

OUTPUTS = {"timeline.csv", "timeline.json", "entropy.png", "trajectory.npz"}


def test_collab_entropy_on_simple_spread(tmp_path: Path) -> None:
    out = tmp_path / "spread"
    argv = ["--random", "--task", "pettingzoo/simple_spread", "--steps", "5", "--episodes", "2"]
    assert main([*argv, "--labels", "0,0,1", "--out", str(out), "--no-progress"]) == 0
    assert {p.name for p in out.iterdir()} >= OUTPUTS
    table = pd.read_csv(out / "timeline.csv")
    assert len(table) == 2 * 6 and table["n_agents"].eq(3).all()
    assert table["method"].eq("exact").all()  # 3 agents
    assert table["time"].iloc[1] == pytest.approx(0.1)  # the MPE world's dt
    assert table["nmi"].notna().all()
    assert json.loads((out / "timeline.json").read_text())["meta"]["episodes"] == 2


def test_collab_entropy_on_adversarial_pursuit_goes_greedy(tmp_path: Path) -> None:
    """75 agents on a 45 x 45 grid; alpha 0.01 (cells, not VMAS metres) links most of them, so
    more than 20 agents are in the graph and every frame takes the greedy solver (warm-started
    after the first)."""
    out = tmp_path / "pursuit"
    argv = ["--random", "--task", "magent/adversarial_pursuit", "--steps", "3", "--alpha", "0.01"]
    assert main([*argv, "--out", str(out), "--no-progress"]) == 0
    assert {p.name for p in out.iterdir()} >= OUTPUTS
    table = pd.read_csv(out / "timeline.csv")
    assert len(table) == 4 and table["n_agents"].eq(75).all()
    assert table["method"].iloc[0] == "greedy"  # from single agents, then warm starts
    assert table["method"].iloc[1:].eq("warm").all()
    tr = load_trajectory(out / "trajectory.npz")
    assert tr.dt == 1.0 and tr.velocities is not None
    np.testing.assert_array_equal(tr.velocities[1:], np.diff(tr.positions, axis=0))


def test_render_communities_on_mpe_produces_frames(tmp_path: Path) -> None:
    from collabmarl.experiment.sources import random_source
    from collabmarl.render.cli import main as render_main
    from collabmarl.rollout import record_rollout

    config = RenderConfig(steps=3, seed=2, communities=True, size=160, trail=2)
    rendered = render_episodes(random_source("pettingzoo/simple_spread"), config)
    (frames,) = rendered.frames
    assert frames.shape[0] == 4 and frames.shape[-1] == 3 and frames.std() > 10
    halos = [np.all(np.abs(frames[-1].astype(float) - np.array(c) * 255) < 2, -1).sum()
             for c in HALO_PALETTE]  # fmt: skip
    assert max(halos) > 50  # community halos are drawn
    # the frames show the positions collab entropy measures: same seed, same states
    env = random_source("pettingzoo/simple_spread").env(1, seed=2)
    try:
        (tr,) = record_rollout(env, n_steps=3, seed=2)
    finally:
        env.close()
    np.testing.assert_array_equal(rendered.trajectories[0].positions, tr.positions)
    out = tmp_path / "render"
    argv = ["--random", "--task", "pettingzoo/simple_tag", "--steps", "2", "--communities"]
    assert render_main([*argv, "--size", "160", "--out", str(out)]) == 0
    assert {"render.gif", "render.mp4", "still.png", "render.json"} <= {
        p.name for p in out.iterdir()
    }
    assert json.loads((out / "render.json").read_text())["frames"] == 3


@pytest.mark.heavy
def test_collab_entropy_and_render_of_a_trained_pettingzoo_run(tmp_path: Path) -> None:
    """A smoke C-MAPPO run on simple_spread (25-step episodes): its policy's rollout is
    measured and rendered, and stops at the episode's end although --steps asks for more."""
    from collabmarl.experiment.build import train
    from collabmarl.render.cli import main as render_main
    from collabmarl.runs import find_runs

    train(["algorithm=mappo", "task=pettingzoo/simple_spread", "task.max_cycles=25",
           "experiment=smoke", f"experiment.save_folder={tmp_path / 'runs'}"])  # fmt: skip
    (run,) = find_runs(tmp_path / "runs")
    out = tmp_path / "entropy"
    assert main([str(run), "--steps", "40", "--out", str(out), "--no-progress"]) == 0
    table = pd.read_csv(out / "timeline.csv")
    assert len(table) == 26 and table["nmi"].notna().all()  # the run's labels, roundrobin:3
    assert (
        render_main([str(run), "--communities", "--size", "160", "--out", str(tmp_path / "r")]) == 0
    )
    assert json.loads((tmp_path / "r" / "render.json").read_text())["frames"] == 26
