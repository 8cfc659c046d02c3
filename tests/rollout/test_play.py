"""The step loop, random actions and the VMAS state a rollout records."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from collabmarl.errors import CollabError
from collabmarl.experiment.sources import policy_returns, random_source
from collabmarl.rollout import (
    agent_states,
    kept_random_state,
    play,
    random_policy,
    record_rollout,
    vmas_env,
)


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


def test_a_policy_acts_deterministically_unless_asked_to_sample(balance):
    from torchrl.envs.utils import ExplorationType, exploration_type

    env = balance.env(1, seed=0)
    for deterministic, expected in [(True, ExplorationType.DETERMINISTIC),
                                    (False, ExplorationType.RANDOM)]:  # fmt: skip
        modes = []
        act = random_policy(env, torch.Generator().manual_seed(0))

        def policy(td, act=act, modes=modes):
            modes.append(exploration_type())
            return act(td)

        list(play(env, policy, steps=2, deterministic=deterministic))
        assert modes == [expected, expected]


def _random_states():
    """torch's, NumPy's and Python's global states, and the state VMAS shares between envs, as
    comparable values."""
    import random

    from vmas.simulator.environment import Environment

    shared = Environment.vmas_random_state
    legacy = np.random.get_state()[1]  # noqa: NPY002 (VMAS seeds the legacy global state)
    return [torch.random.get_rng_state().tolist(), legacy.tolist(), random.getstate(),
            shared[0].tolist(), shared[1][1].tolist(), shared[2]]  # fmt: skip


def test_a_side_rollout_keeps_every_random_state(balance):
    before = _random_states()
    with kept_random_state():
        record_rollout(balance.env(2, seed=123), n_steps=3, seed=123)
        torch.rand(3)
    assert _random_states() == before
    record_rollout(balance.env(2, seed=123), n_steps=3, seed=123)  # without: VMAS reseeds them
    assert _random_states() != before
