"""COLLAB outside BenchMARL: RLlib PPO (new API stack), one policy shared by the agents of MPE
simple_spread, with coalition labels and the cooperation monitor.

    python examples/pettingzoo_rllib.py            # 10 iterations of 1000 steps
    python examples/pettingzoo_rllib.py --smoke    # 1 iteration of 50 steps

The wrapper appends each agent's one-hot label to its observation (18 -> 21 columns), which
ParallelPettingZooEnv passes on to the RLModule; the callback reads each finished episode's
observations and logs what collab entropy gives into result["env_runners"]["collab"].
"""

from __future__ import annotations

import argparse
import warnings

from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
from ray.tune.registry import register_env

from collabmarl.pettingzoo import coalition_labels_v0
from collabmarl.sweep.ray_executor import RaySession  # local Ray on loopback, no dashboard
from collabmarl.trainers import rllib_callback

with warnings.catch_warnings():  # PettingZoo 1.25 warns that MPE moves to mpe2
    warnings.simplefilter("ignore", DeprecationWarning)
    from pettingzoo.mpe import simple_spread_v3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="1 iteration of 50 steps")
    steps, iterations = (50, 1) if parser.parse_args().smoke else (1000, 10)
    register_env("spread", lambda _: ParallelPettingZooEnv(coalition_labels_v0(
        simple_spread_v3.parallel_env(N=3, max_cycles=25, continuous_actions=True),
        "roundrobin:3", "onehot")))  # fmt: skip
    config = (
        PPOConfig()
        .environment("spread")
        .env_runners(num_env_runners=0)
        .multi_agent(policies={"shared"}, policy_mapping_fn=lambda agent, *_, **__: "shared")
        .training(train_batch_size_per_learner=steps, minibatch_size=50, num_epochs=1)
        # MPE: an agent's own velocity and position are its observation's columns 0:2 and 2:4
        .callbacks(rllib_callback(positions=slice(2, 4), velocities=slice(0, 2), dt=0.1))
    )
    with RaySession(num_cpus=1):
        algo = config.build_algo()
        print(f"module observation: {algo.get_module('shared').observation_space.shape[0]} columns")
        for i in range(iterations):
            runners = algo.train()["env_runners"]
            print(f"iteration {i + 1}: return {runners['episode_return_mean']:.2f}, "
                  f"H2 {runners['collab']['H2']:.3f} bits, "
                  f"NMI vs labels {runners['collab']['nmi']:.3f}")  # fmt: skip
        algo.stop()


if __name__ == "__main__":
    main()
