"""COLLAB outside BenchMARL: Stable-Baselines3 PPO, one policy shared by the agents of MPE
simple_spread, with coalition labels and the cooperation monitor.

    python examples/pettingzoo_sb3.py            # 30,000 steps
    python examples/pettingzoo_sb3.py --smoke    # 300 steps, one epoch

The wrapper appends each agent's one-hot label to its observation (18 -> 21 columns); SuperSuit
turns the 3 agents of each env copy into rows of one vector env (row r is agent r mod 3); the
callback reads each agent's position from its observation's columns 2:4 and logs what
collab entropy gives per episode (H2, communities, NMI against the labels) to SB3's logger.
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np
from stable_baselines3 import PPO

from collabmarl.pettingzoo import coalition_labels_v0
from collabmarl.trainers import sb3_callback, sb3_vec_env

with warnings.catch_warnings():  # PettingZoo 1.25 warns that MPE moves to mpe2
    warnings.simplefilter("ignore", DeprecationWarning)
    from pettingzoo.mpe import simple_spread_v3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="300 steps")
    args = parser.parse_args()

    raw = simple_spread_v3.parallel_env(N=3, max_cycles=25, continuous_actions=True)
    env = coalition_labels_v0(raw, "roundrobin:3", "onehot")
    vec = sb3_vec_env(env, 4)  # SuperSuit's parameter sharing, seedable: PPO(seed=...) works
    # MPE: an agent's own velocity and position are its observation's columns 0:2 and 2:4
    monitor = sb3_callback(env, positions=slice(2, 4), velocities=slice(0, 2), dt=0.1)
    epochs = 1 if args.smoke else 10
    model = PPO("MlpPolicy", vec, n_steps=25, batch_size=100, n_epochs=epochs, seed=0, device="cpu")
    model.learn(total_timesteps=300 if args.smoke else 30_000, callback=monitor)

    print(f"labels {env.labels}, observation {model.observation_space.shape[0]} columns")
    readings = monitor.readings
    h2 = np.array([r.scalars()["H2"] for r in readings])
    nmi = np.array([r.scalars()["nmi"] for r in readings])
    print(f"{len(readings)} episodes: mean H2 {h2.mean():.3f} bits, NMI vs labels {nmi.mean():.3f}")
    print(f"last episode's communities: {readings[-1].communities.tolist()}")


if __name__ == "__main__":
    main()
