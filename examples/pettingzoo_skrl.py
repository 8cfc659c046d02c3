"""COLLAB outside BenchMARL: skrl MAPPO on MPE simple_spread with coalition labels.

    python examples/pettingzoo_skrl.py            # 5,000 steps
    python examples/pettingzoo_skrl.py --smoke    # 25 steps: one update

skrl's own wrap_env(env, wrapper="pettingzoo") reads the raw env's spaces under any observation
wrapper; collabmarl.trainers.skrl_env gives it the wrapped ones: 18 + 3 observation columns for
each policy, 54 + 9 state columns for each centralised critic.
"""

from __future__ import annotations

import argparse
import tempfile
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
    args = parser.parse_args()

    raw = simple_spread_v3.parallel_env(N=3, max_cycles=25, continuous_actions=True)
    env = skrl_env(coalition_labels_v0(raw, "roundrobin:3", "onehot"))
    agents = env.possible_agents
    obs, state, act = env.observation_spaces, env.state_spaces, env.action_spaces
    net = [{"name": "net", "input": "OBSERVATIONS", "layers": [64, 64], "activations": "tanh"}]
    critic = [{**net[0], "input": "STATES"}]
    models = {a: {"policy": gaussian_model(observation_space=obs[a], action_space=act[a],
                                           device="cpu", clip_actions=True, network=net,
                                           output="ACTIONS"),
                  "value": deterministic_model(state_space=state[a], action_space=act[a],
                                               device="cpu", network=critic, output="ONE")}
              for a in agents}  # fmt: skip
    memories = {a: RandomMemory(memory_size=25, device="cpu") for a in agents}
    with tempfile.TemporaryDirectory() as logs:
        cfg = {
            "rollouts": 25,
            "learning_epochs": 2,
            "mini_batches": 1,
            "experiment": {"directory": logs, "write_interval": 0, "checkpoint_interval": 0},
        }
        mappo = MAPPO(possible_agents=agents, models=models, memories=memories,
                      observation_spaces=obs, state_spaces=state, action_spaces=act,
                      device="cpu", cfg=cfg)  # fmt: skip
        steps = 25 if args.smoke else 5000
        SequentialTrainer(
            env=env, agents=mappo, cfg={"timesteps": steps, "disable_progressbar": True}
        ).train()
    print(f"observation {obs['agent_0'].shape[0]} columns, state {state['agent_0'].shape[0]}")
    returns = memories["agent_0"].get_tensor_by_name("rewards").sum().item()
    print(f"{steps} steps; agent_0's reward over the last rollout: {returns:.2f}")


if __name__ == "__main__":
    main()
