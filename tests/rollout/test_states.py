"""Positions and velocities beyond VMAS: PettingZoo MPE's world state and MAgent2's grid cells,
read through the TorchRL wrapper stack, checked against the simulators themselves."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from collabmarl.errors import CollabError
from collabmarl.experiment.sources import random_source
from collabmarl.rollout import play, random_policy, record_rollout, state_reader
from collabmarl.rollout.states import simulators


def _worlds(env) -> list:
    """Each copy's MPE world, found by hand: TransformedEnv -> (SerialEnv ->) PettingZooEnv."""
    base = env.base_env
    copies = base._envs if hasattr(base, "_envs") else [base]
    return [copy._env.unwrapped.world for copy in copies]


@pytest.mark.parametrize("n_envs", [1, 2])
def test_mpe_positions_are_the_worlds_p_pos(n_envs):
    source = random_source("pettingzoo/simple_tag")  # 3 adversaries, 2 good agents, 2 obstacles
    env = source.env(n_envs, seed=0)
    try:
        trajectories = record_rollout(env, n_steps=4, seed=0)
        worlds = _worlds(env)
    finally:
        env.close()
    assert len(trajectories) == n_envs
    for tr, world in zip(trajectories, worlds, strict=True):
        assert tr.positions.shape == (5, 5, 2) and tr.dt == pytest.approx(0.1)
        # the last frame is the world now: every agent's p_pos and p_vel, landmarks left out
        np.testing.assert_array_equal(tr.positions[-1], [a.state.p_pos for a in world.agents])
        np.testing.assert_array_equal(tr.velocities[-1], [a.state.p_vel for a in world.agents])
        assert not np.allclose(tr.positions[0], tr.positions[-1])  # the random actions moved them
    if n_envs == 2:  # two copies, two worlds, two episodes
        assert not np.allclose(trajectories[0].positions, trajectories[1].positions)


def test_mpe_reader_follows_every_step():
    """Read at each step of the loop, the reader and the world agree at that step."""
    source = random_source("pettingzoo/simple_spread")
    env = source.env(1, seed=3)
    try:
        reader = None
        for _ in play(env, steps=3, seed=3):
            reader = reader or state_reader(env)
            pos, vel = reader()
            (world,) = _worlds(env)
            np.testing.assert_array_equal(pos[0], [a.state.p_pos for a in world.agents])
            np.testing.assert_array_equal(vel[0], [a.state.p_vel for a in world.agents])
        assert reader is not None
        assert (reader.family, reader.names) == ("mpe", ["agent_0", "agent_1", "agent_2"])
    finally:
        env.close()


def test_magent2_velocity_is_the_one_step_difference():
    source = random_source("magent/adversarial_pursuit")  # 25 predators, 50 prey on 45 x 45
    env = source.env(1, seed=0)
    try:
        (tr,) = record_rollout(env, n_steps=3, seed=0)
        (raw,) = [sim.unwrapped for sim in simulators(env)]
        grid = raw.env
        now = np.zeros((75, 2))
        for handle in raw.handles:
            now[grid.get_agent_id(handle)] = grid.get_pos(handle)
    finally:
        env.close()
    assert tr.positions.shape == (4, 75, 2) and tr.dt == 1.0
    np.testing.assert_array_equal(tr.positions[-1], now)  # grid cells, by agent id
    np.testing.assert_array_equal(tr.velocities[0], 0.0)
    np.testing.assert_array_equal(tr.velocities[1:], np.diff(tr.positions, axis=0))
    assert np.abs(tr.velocities).max() > 0  # someone moved
    assert np.all(tr.positions == np.round(tr.positions)) and tr.positions.max() < 45


class _Grid:
    """A MAgent2 GridWorld stand-in whose agents are (id, cell) per step; ids over both
    groups as MAgent2 gives them (predators 0-1, prey 2-3)."""

    def __init__(self, steps: list[dict[int, tuple[int, int]]]):
        self.steps, self.t = steps, 0

    def _alive(self, handle: int) -> list[int]:
        return [i for i in sorted(self.steps[self.t]) if (i >= 2) == (handle == 1)]

    def get_agent_id(self, handle: int) -> np.ndarray:
        return np.array(self._alive(handle), dtype=np.int32)

    def get_pos(self, handle: int) -> np.ndarray:
        cells = [self.steps[self.t][i] for i in self._alive(handle)]
        return np.array(cells, dtype=np.int32).reshape(-1, 2)


class _MAgentEnv:
    def __init__(self, grid: _Grid):
        self.env, self.handles = grid, [0, 1]
        self.possible_agents = ["predator_0", "predator_1", "prey_0", "prey_1"]


def test_a_dead_magent2_agent_keeps_its_last_cell_and_stops():
    """prey_0 (id 2) is removed after step 1: it stays at its last cell, velocity 0."""
    grid = _Grid([
        {0: (1, 1), 1: (5, 5), 2: (3, 3), 3: (8, 8)},
        {0: (2, 1), 1: (5, 6), 2: (4, 3), 3: (8, 7)},
        {0: (3, 1), 1: (5, 7), 3: (8, 6)},
        {0: (4, 1), 1: (5, 8), 3: (8, 5)},
    ])  # fmt: skip
    reader = state_reader(_MAgentEnv(grid))
    assert reader.family == "magent2" and reader.dt == 1.0
    frames = []
    for t in range(4):
        grid.t = t
        frames.append(reader())
    pos = np.stack([p[0] for p, _ in frames])
    vel = np.stack([v[0] for _, v in frames])
    np.testing.assert_array_equal(pos[:, 2], [(3, 3), (4, 3), (4, 3), (4, 3)])
    np.testing.assert_array_equal(vel[:, 2], [(0, 0), (1, 0), (0, 0), (0, 0)])
    np.testing.assert_array_equal(pos[:, 1], [(5, 5), (5, 6), (5, 7), (5, 8)])
    np.testing.assert_array_equal(vel[1:, 1], [(0, 1)] * 3)


def test_a_family_without_positions_is_refused_by_name():
    source = random_source("pettingzoo/multiwalker")
    env = source.env(1, seed=0)
    try:
        env.reset()
        with pytest.raises(CollabError, match=r"pettingzoo/multiwalker: .*MAgent2.*\.npz"):
            state_reader(env, task="pettingzoo/multiwalker")
    finally:
        env.close()


def test_random_actions_on_discrete_specs_are_in_range():
    source = random_source("magent/adversarial_pursuit")
    env = source.env(1, seed=0)
    try:
        td = random_policy(env, torch.Generator().manual_seed(0))(env.reset())
        again = random_policy(env, torch.Generator().manual_seed(0))(env.reset())
        moves = {g: int(env.full_action_spec[g, "action"].space.n) for g in ("predator", "prey")}
    finally:
        env.close()
    for group, n in (("predator", 25), ("prey", 50)):
        action = td[group, "action"]
        assert action.shape == (n,) and action.dtype == torch.int64
        assert int(action.min()) >= 0 and int(action.max()) < moves[group]
        torch.testing.assert_close(action, again[group, "action"])
    assert moves["prey"] == 9 and len(torch.unique(td["prey", "action"])) > 1


def test_a_pettingzoo_rollout_stops_at_the_end_of_its_episode():
    """PettingZoo envs refuse a step past max_cycles; the rollout ends there instead."""
    source = random_source("pettingzoo/simple_spread", task_config={"max_cycles": 5})
    env = source.env(2, seed=0)
    try:
        trajectories = record_rollout(env, n_steps=9, seed=0)
    finally:
        env.close()
    assert [tr.n_frames for tr in trajectories] == [6, 6]  # reset + 5 steps
