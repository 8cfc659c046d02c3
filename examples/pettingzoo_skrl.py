"""COLLAB outside BenchMARL: skrl MAPPO on MPE simple_spread with coalition labels.

    python examples/pettingzoo_skrl.py            # 5,000 steps
    python examples/pettingzoo_skrl.py --smoke    # 25 steps: one update

skrl_env gives skrl's PettingZoo wrapper the wrapped env's spaces (skrl's own reads the raw
env's): 18 + 3 observation columns per policy, 54 + 9 state columns per centralised critic.
"""

from __future__ import annotations

import argparse
import warnings

from skrl.memories.torch import RandomMemory
from skrl.multi_agents.torch.mappo import MAPPO
from skrl.trainers.torch import SequentialTrainer
from skrl.utils.model_instantiators.torch import deterministic_model, gaussian_model

from collabmarl.pettingzoo import coalition_labels_v0
from collabmarl.trainers import skrl_env

with warnings.catch_warnings():  # PettingZoo 1.25 warns that MPE moves to mpe2
    warnings.simplefilter("ignore", DeprecationWarning)
    from pettingzoo.mpe import simple_spread_v3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="25 steps: one update")
    steps = 25 if parser.parse_args().smoke else 5000
    raw = simple_spread_v3.parallel_env(N=3, max_cycles=25, continuous_actions=True)
    env = skrl_env(coalition_labels_v0(raw, "roundrobin:3", "onehot"))
    agents, obs, state, act = (env.possible_agents, env.observation_spaces, env.state_spaces,
                               env.action_spaces)  # fmt: skip
    net = [{"name": "net", "input": "OBSERVATIONS", "layers": [64, 64], "activations": "tanh"}]
    models = {a: {"policy": gaussian_model(observation_space=obs[a], action_space=act[a],
                                           clip_actions=True, network=net, output="ACTIONS"),
                  "value": deterministic_model(state_space=state[a], action_space=act[a],
                                               network=[{**net[0], "input": "STATES"}],
                                               output="ONE")} for a in agents}  # fmt: skip
    memories = {a: RandomMemory(memory_size=25) for a in agents}
    # skrl 2.1 reads an empty dict in MAPPO's configuration as a mapping missing every agent
    kwargs = ("learning_rate_scheduler", "observation_preprocessor", "state_preprocessor",
              "value_preprocessor")  # fmt: skip
    cfg = {f"{k}_kwargs": {a: {} for a in agents} for k in kwargs}
    cfg |= {"rollouts": 25, "learning_epochs": 2, "mini_batches": 1,
            "experiment": {"write_interval": 0, "checkpoint_interval": 0}}  # fmt: skip
    mappo = MAPPO(possible_agents=agents, models=models, memories=memories, cfg=cfg,
                  observation_spaces=obs, state_spaces=state, action_spaces=act)  # fmt: skip
    trainer = {"timesteps": steps, "disable_progressbar": True}
    SequentialTrainer(env=env, agents=mappo, cfg=trainer).train()
    print(f"observation {obs['agent_0'].shape[0]} columns, state {state['agent_0'].shape[0]}")
    reward = memories["agent_0"].get_tensor_by_name("rewards").sum().item()
    print(f"{steps} steps; agent_0's reward over the last rollout: {reward:.2f}")


if __name__ == "__main__":
    main()
