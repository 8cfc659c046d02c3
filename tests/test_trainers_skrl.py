"""skrl's MAPPO on a coalition-labeled MPE env through collabmarl.trainers.skrl_env: skrl's own
PettingZoo wrapper fails on any observation wrapper, the adapter gives it the wrapped spaces,
and one MAPPO update trains on observations and states that carry the labels."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch
from skrl.envs.wrappers.torch import wrap_env
from skrl.memories.torch import RandomMemory
from skrl.models.torch import DeterministicMixin, GaussianMixin, Model
from skrl.multi_agents.torch.mappo import MAPPO
from skrl.trainers.torch import SequentialTrainer

from collabmarl.errors import CollabError
from collabmarl.pettingzoo import coalition_labels_v0
from collabmarl.trainers import skrl_env

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from pettingzoo.mpe import simple_spread_v3

LABELS = [2, 0, 1]
AGENTS = ["agent_0", "agent_1", "agent_2"]
PER_AGENT_KWARGS = {
    key: {a: {} for a in AGENTS}
    for key in ("learning_rate_scheduler_kwargs", "observation_preprocessor_kwargs",
                "state_preprocessor_kwargs", "value_preprocessor_kwargs")
}  # fmt: skip
"""skrl 2.1's MAPPO reads an empty dict in its configuration as a mapping of agent to value that
misses every agent (ValueError: Specified keys (set()) do not match possible agents), and its
defaults for these keys are empty dicts: give them per agent."""


def labeled():
    raw = simple_spread_v3.parallel_env(N=3, max_cycles=25, continuous_actions=True)
    return coalition_labels_v0(raw, LABELS, "onehot")


class Policy(GaussianMixin, Model):
    def __init__(self, observation_space, state_space, action_space):
        Model.__init__(self, observation_space=observation_space, state_space=state_space,
                       action_space=action_space, device="cpu")  # fmt: skip
        GaussianMixin.__init__(self, clip_actions=True)
        self.net = torch.nn.Sequential(
            torch.nn.Linear(self.num_observations, 32), torch.nn.Tanh(),
            torch.nn.Linear(32, self.num_actions),
        )  # fmt: skip
        self.log_std = torch.nn.Parameter(torch.zeros(self.num_actions))

    def compute(self, inputs, role=""):
        return self.net(inputs["observations"]), {"log_std": self.log_std}


class Value(DeterministicMixin, Model):
    def __init__(self, observation_space, state_space, action_space):
        Model.__init__(self, observation_space=observation_space, state_space=state_space,
                       action_space=action_space, device="cpu")  # fmt: skip
        DeterministicMixin.__init__(self)
        self.net = torch.nn.Sequential(
            torch.nn.Linear(self.num_states, 32), torch.nn.Tanh(), torch.nn.Linear(32, 1)
        )

    def compute(self, inputs, role=""):
        return self.net(inputs["states"]), {}


def test_skrl_own_wrapper_breaks_on_an_observation_wrapper():
    # the reason for skrl_env: skrl reads env.unwrapped's 18-column spaces
    with pytest.raises(RuntimeError, match=r"shape '\[-1, 18\]' is invalid for input of size 21"):
        wrap_env(labeled(), wrapper="pettingzoo").reset()


def test_one_mappo_update_on_labeled_observations_and_states(tmp_path):
    env = labeled()
    senv = skrl_env(env)
    raw = simple_spread_v3.parallel_env(N=3, max_cycles=25, continuous_actions=True)
    assert senv.observation_space("agent_1").shape == (
        raw.observation_space("agent_1").shape[0] + 3,
    )
    assert senv.state_space("agent_1").shape == (raw.state_space.shape[0] + 3 * 3,)
    assert senv.state_space("agent_1") is env.state_space
    spaces = (senv.observation_spaces, senv.state_spaces, senv.action_spaces)
    models = {}
    for a in AGENTS:
        models[a] = {
            "policy": Policy(*(s[a] for s in spaces)),
            "value": Value(*(s[a] for s in spaces)),
        }
    memories = {a: RandomMemory(memory_size=25, num_envs=1, device="cpu") for a in AGENTS}
    cfg = {"rollouts": 25, "learning_epochs": 1, "mini_batches": 1,
           "experiment": {"directory": str(tmp_path), "write_interval": 0,
                          "checkpoint_interval": 0},
           **PER_AGENT_KWARGS}  # fmt: skip
    agent = MAPPO(possible_agents=AGENTS, models=models, memories=memories,
                  observation_spaces=spaces[0], state_spaces=spaces[1], action_spaces=spaces[2],
                  device="cpu", cfg=cfg)  # fmt: skip
    before = {a: [p.detach().clone() for p in models[a]["policy"].parameters()] for a in AGENTS}
    trainer = SequentialTrainer(env=senv, agents=agent,
                                cfg={"timesteps": 25, "disable_progressbar": True,
                                     "close_environment_at_exit": False})  # fmt: skip
    trainer.train()
    n_obs = raw.observation_space("agent_0").shape[0]
    for a, label in zip(AGENTS, LABELS, strict=True):
        obs = memories[a].get_tensor_by_name("observations").numpy().reshape(25, -1)
        assert (obs[:, n_obs:] == np.eye(3)[label]).all()
        states = memories[a].get_tensor_by_name("states").numpy().reshape(25, -1)
        assert (states[:, -9:] == np.eye(3)[LABELS].ravel()).all()
        after = list(models[a]["policy"].parameters())
        assert any(not torch.equal(b, p) for b, p in zip(before[a], after, strict=True)), a


def test_skrl_env_refuses_an_aec_env():
    aec = coalition_labels_v0(simple_spread_v3.env(N=3), LABELS)
    with pytest.raises(CollabError, match=r"AECCoalitionLabels; skrl steps PettingZoo's parallel"):
        skrl_env(aec)
