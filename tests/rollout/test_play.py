"""The step loop, random actions and the VMAS state a rollout records."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from collabmarl.errors import CollabError
from collabmarl.experiment.sources import policy_returns, random_source
from collabmarl.rollout import agent_states, play, record_rollout, vmas_env


@pytest.fixture(scope="module")
def balance():
    return random_source("vmas/balance")


def _actions(env, seed: int, steps: int = 3) -> list[torch.Tensor]:
    tds = play(env, steps=steps, seed=seed)
    next(tds)  # the reset comes before any action
    return [td["agents", "action"].clone() for td in tds]


def test_random_actions_are_seeded_and_within_bounds(balance):
    env = balance.env(5, seed=0)
    spec = env.full_action_spec["agents", "action"]
    first, again, other = _actions(env, 1), _actions(env, 1), _actions(env, 2)
    for a, b in zip(first, again, strict=True):
        torch.testing.assert_close(a, b)
    assert not torch.equal(first[0], other[0])
    stacked = torch.stack(first)
    assert stacked.shape == (3, *spec.shape)
    assert (stacked >= spec.space.low).all() and (stacked <= spec.space.high).all()
    # every agent and every action dimension moves: no coordinate left at zero
    assert (stacked.abs().amax(dim=(0, 1)) > 0).all()


def test_play_yields_the_reset_then_one_td_per_step(balance):
    env = balance.env(2, seed=0)
    has_next = ["next" in td for td in play(env, steps=4, seed=0)]  # read each as it comes
    assert has_next == [False, True, True, True, True]
    with pytest.raises(CollabError, match="steps=0 must be an int >= 1"):
        next(play(env, steps=0))


def test_recorded_states_are_the_vmas_agents_states(balance):
    env = balance.env(3, seed=4)
    trajectories = record_rollout(env, n_steps=6, seed=4, labels=[0, 0, 1, 1])
    base = vmas_env(env)
    assert len(trajectories) == 3 and trajectories[0].positions.shape == (7, 4, 2)
    pos, vel = agent_states(base)
    for e, t in enumerate(trajectories):
        np.testing.assert_array_equal(t.positions[-1], pos[e])
        np.testing.assert_array_equal(t.velocities[-1], vel[e])
        assert t.labels.tolist() == [0, 0, 1, 1] and t.dt == pytest.approx(0.1)
    assert not np.array_equal(trajectories[0].positions[0], trajectories[0].positions[-1])


def test_vmas_env_refuses_what_is_not_vmas():
    with pytest.raises(CollabError, match="not a TorchRL wrapper of a VMAS environment"):
        vmas_env(object())


def test_returns_of_random_actions_equal_a_plain_loop(balance):
    # BenchMARL's definition: reward summed up to and including the first done, mean over agents
    returns, _, lengths = policy_returns(balance, episodes=6, seed=2)
    env = balance.env(6, seed=2)
    total, alive, steps = torch.zeros(6), torch.ones(6, dtype=torch.bool), torch.zeros(6)
    steps_played = play(env, steps=balance.max_steps, seed=2)
    next(steps_played)  # the reset
    for td in steps_played:
        reward = td["next", "agents", "reward"].reshape(6, -1).mean(-1)
        total += torch.where(alive, reward, torch.zeros(()))
        steps += alive
        alive &= ~td["next", "done"].reshape(6)
    torch.testing.assert_close(returns, total)
    torch.testing.assert_close(lengths.float(), steps)
