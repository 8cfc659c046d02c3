"""The 3D drone swarm (`vmas/drones`): dynamics in 3D, reward, training with and without labels,
rendering with a side view and the entropy toolkit on its 3D positions."""

import json
from importlib import resources

import numpy as np
import pytest
import torch
import vmas
import yaml

from collabmarl.analysis.cli import main as entropy_main
from collabmarl.experiment.build import train
from collabmarl.experiment.task import make_task
from collabmarl.labeling import CoalitionConfig
from collabmarl.render.cli import main as render_main
from collabmarl.scenarios.drones import Scenario


def _env(n_envs=3, **kwargs):
    return vmas.make_env(Scenario(), num_envs=n_envs, continuous_actions=True, seed=0, **kwargs)


def test_state_is_3d_and_starts_in_the_air():
    env = _env()
    obs = env.reset()
    s = env.scenario
    assert len(obs) == 4 and obs[0].shape == (3, 12 + 3 * 2 + 3 * 3)
    pos = s.positions_3d()
    assert pos.shape == (3, 4, 3) and s.targets_3d().shape == (3, 2, 3)
    assert ((pos[..., 2] >= 0.6) & (pos[..., 2] <= 1.0)).all()
    assert ((s.targets_3d()[..., 2] >= 0.8) & (s.targets_3d()[..., 2] <= 1.6)).all()


def test_thrust_moves_altitude_and_reward_is_the_coverage_decrease():
    env = _env()
    env.reset()
    s = env.scenario
    z0 = s.positions_3d()[..., 2].clone()

    def coverage():
        d = np.linalg.norm(s.targets_3d().numpy()[:, :, None] - s.positions_3d().numpy()[:, None],
                           axis=-1)  # fmt: skip
        return d.min(-1).sum(-1)

    before = coverage()
    up = [torch.tensor([[1.0, 0.0, 0.0, 0.0]]).expand(3, 4) for _ in env.agents]
    _, rews, dones, _ = env.step(up)
    assert (s.positions_3d()[..., 2] > z0).all()  # thrust above hover climbs
    assert not dones.any()
    np.testing.assert_allclose(rews[0].numpy(), 10.0 * (before - coverage()), rtol=1e-4,
                               atol=1e-5)  # fmt: skip
    assert all(torch.equal(r, rews[0]) for r in rews)  # shared reward


def test_hitting_the_ground_ends_the_episode_with_a_penalty():
    env = _env()
    env.reset()
    env.agents[1].dynamics.drone_state[0, 11] = -0.5
    zero = [torch.zeros(3, 4) for _ in env.agents]
    _, rews, dones, _ = env.step(zero)
    assert dones.tolist() == [True, False, False]
    assert rews[0][0] < -9


def test_yaml_twin_matches_the_scenario_defaults():
    text = resources.files("collabmarl").joinpath("conf/task/vmas/drones.yaml").read_text()
    config = yaml.safe_load(text)
    s = _env(1).scenario
    assert config["n_agents"] == s.n_agents and config["n_targets"] == s.n_targets
    assert config["arena"] == s.arena_half and config["ceiling"] == s.ceiling
    assert config["shaping"] == s.shaping and config["crash_penalty"] == s.crash_penalty
    assert config["control"] == s.control == "attitude"
    assert (config["max_climb"], config["max_tilt"], config["max_yaw_rate"]) == (
        s.max_climb, s.max_tilt, s.max_yaw_rate
    )  # fmt: skip
    motor = _env(1, control="motor").scenario.world.agents[0].u_range
    assert config["thrust_range"] == motor[0] and config["torque_range"] == motor[1]


def _fly(env, actions, steps):
    """Step ``env`` with the same actions; returns the drone states after each step."""
    states = []
    for _ in range(steps):
        env.step(actions)
        states.append(torch.stack([a.dynamics.drone_state.clone() for a in env.agents], 1))
    return torch.stack(states)  # [steps, envs, agents, 12]


def test_attitude_mode_hovers_on_zero_and_holds_commanded_angles():
    env = _env()
    env.reset()
    z0 = env.scenario.positions_3d()[..., 2].clone()
    still = _fly(env, [torch.zeros(3, 4) for _ in env.agents], 50)
    torch.testing.assert_close(still[-1, ..., 11], z0)  # zero action: hover in place
    assert still[..., :6].abs().max() < 1e-6
    env.reset()
    # roll +1 (15 degrees), pitch -0.5 (-7.5 degrees), climb at 0.5 * max_climb
    states = _fly(env, [torch.tensor([[0.5, 1.0, -0.5, 0.0]]).expand(3, 4) for _ in env.agents], 20)
    tilt = torch.tensor([15.0, -7.5]) * torch.pi / 180
    torch.testing.assert_close(states[-1, ..., :2], tilt.expand(3, 4, 2), atol=0.01, rtol=0)
    assert states[..., :2].abs().max() < 30 * torch.pi / 180  # never past the crash angle
    assert (states[-1, ..., 8] - 0.25).abs().max() < 0.02  # climb rate reached


def test_attitude_mode_survives_exploration_that_motor_mode_crashes():
    lengths = {}
    for control in ("attitude", "motor"):
        env = _env(200, control=control)
        env.reset()
        g = torch.Generator().manual_seed(0)
        alive, length = torch.ones(200, dtype=torch.bool), torch.zeros(200)
        for _ in range(100):
            noise = [(torch.randn(200, 4, generator=g) * 0.3).clamp(-1, 1) * a.action.u_range_tensor
                     for a in env.agents]  # fmt: skip
            _, _, dones, _ = env.step(noise)
            length += alive
            alive &= ~dones
        lengths[control] = length.mean().item()
    assert lengths["motor"] < 50 < 90 < lengths["attitude"]


def test_leaving_the_flight_volume_ends_the_episode_and_bad_control_is_refused():
    env = _env()
    env.reset()
    env.agents[2].dynamics.drone_state[1, 11] = env.scenario.ceiling + 0.1
    _, rews, dones, _ = env.step([torch.zeros(3, 4) for _ in env.agents])
    assert dones.tolist() == [False, True, False] and rews[0][1] < -9
    with pytest.raises(ValueError, match="control='rate' is unknown"):
        _env(1, control="rate")
    with pytest.raises(ValueError, match="max_tilt=45.0"):
        _env(1, max_tilt=45.0)


@pytest.mark.parametrize(
    ("coalition", "name", "obs"), [("c", "c-mappo", 28), ("none", "mappo", 27)]
)
def test_trains_one_smoke_iteration_with_and_without_labels(tmp_path, coalition, name, obs):
    common = ["algorithm=mappo", "task=vmas/drones", "experiment=smoke"]
    experiment = train([*common, f"coalition={coalition}", f"experiment.save_folder={tmp_path}"])
    assert experiment.algorithm_name == name
    assert experiment.n_iters_performed == 1
    assert experiment.observation_spec["agents", "observation"].shape[-1] == obs
    assert list((experiment.folder_name / "checkpoints").glob("checkpoint_*.pt"))


def test_make_task_knows_drones_and_checks_labels():
    task = make_task("vmas/drones", {"n_agents": 4, "max_steps": 10}, CoalitionConfig())
    assert task.name == "DRONES"
    with pytest.raises(ValueError, match="has 3 labels but group 'agents' has 4 agents"):
        make_task("vmas/drones", {"n_agents": 4}, CoalitionConfig(layout=[0, 0, 1]))


def test_render_shows_altitude_and_entropy_reads_the_3d_rollout(tmp_path):
    out = tmp_path / "render"
    assert render_main(["--random", "--task", "vmas/drones", "--out", str(out), "--steps", "8",
                        "--size", "200", "--communities"]) == 0  # fmt: skip
    meta = json.loads((out / "render.json").read_text())
    traj = np.load(out / "trajectory.npz")
    assert traj["positions"].shape == (meta["episode_lengths"][0], 4, 3)
    assert (traj["positions"][0, :, 2] > 0).all()
    from PIL import Image

    still = np.asarray(Image.open(out / "still.png").convert("RGB"))
    assert still.shape[1] >= 300  # top view 200 wide plus the side view
    assert entropy_main([str(out / "trajectory.npz"), "--out", str(tmp_path / "ent"),
                         "--no-progress"]) == 0  # fmt: skip
    table = json.loads((tmp_path / "ent" / "timeline.json").read_text())
    assert len(str(table)) > 0
    import pandas as pd

    timeline = pd.read_csv(tmp_path / "ent" / "timeline.csv")
    assert len(timeline) == meta["episode_lengths"][0]
    assert timeline["H1"].notna().all() and (timeline["H1"] >= 0).all()


def test_collab_entropy_random_on_drones_records_3d_state(tmp_path):
    out = tmp_path / "ent"
    args = ["--random", "--task", "vmas/drones", "--steps", "6", "--out", str(out)]
    assert entropy_main([*args, "--no-progress"]) == 0
    traj = np.load(out / "trajectory.npz")
    assert traj["positions"].shape == (7, 4, 3)
    assert (traj["positions"][0, :, 2] > 0).all()  # altitude, not a padded zero
    assert traj["velocities"].shape == (7, 4, 3)
