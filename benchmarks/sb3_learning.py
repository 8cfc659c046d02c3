"""A learning check, not a test: Stable-Baselines3 PPO, one policy shared by the 3 agents of MPE
simple_spread (SuperSuit's parameter sharing, :func:`collabmarl.trainers.sb3_vec_env`), with and
without a coalition label, over a few seeds.

Each run trains ``--steps`` agent steps (rows of the vector env: 3 a step of each env copy) and
is then scored on ``--episodes`` fresh episodes (seeds 10_000 + i, the same for every run) with
the deterministic policy: the mean over episodes of the agents' summed return; so is the same
policy before training, from which the learning is measured. The label is
``roundrobin:3`` one-hot, one coalition per agent, so on this task it is an agent id: what it can
show is whether telling a shared policy which agent it drives helps at this budget. The table
gives each run, then each variant's mean and its spread over seeds; a difference smaller than
that spread shows nothing.

Usage: .venv/bin/python benchmarks/sb3_learning.py [--seeds 0 1 2] [--steps 200000]
       [--episodes 20] [--discrete]; at the defaults, a few minutes a run on one free core.
       ``--smoke`` checks that it runs, in seconds, with no meaningful scores.
"""

from __future__ import annotations

import argparse
import statistics
import warnings
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO

from collabmarl.pettingzoo import coalition_labels_v0
from collabmarl.trainers import sb3_vec_env

with warnings.catch_warnings():  # PettingZoo 1.25 warns that MPE moves to mpe2
    warnings.simplefilter("ignore", DeprecationWarning)
    from pettingzoo.mpe import simple_spread_v3

MAX_CYCLES = 25
COPIES = 8


def make(labeled: bool, continuous: bool) -> Any:
    """simple_spread with 3 agents, bare or labeled; continuous actions, or its five moves."""
    env = simple_spread_v3.parallel_env(N=3, max_cycles=MAX_CYCLES, continuous_actions=continuous)
    return coalition_labels_v0(env, "roundrobin:3", "onehot") if labeled else env


def score(model: PPO, new_env: Callable[[], Any], episodes: int) -> float:
    """Mean over ``episodes`` fresh episodes of the agents' summed return, deterministic
    policy."""
    returns = []
    for i in range(episodes):
        env = new_env()
        obs, _ = env.reset(seed=10_000 + i)
        total = 0.0
        while env.agents:
            agents = list(env.agents)
            actions, _ = model.predict(np.stack([obs[a] for a in agents]), deterministic=True)
            obs, rewards, *_ = env.step(dict(zip(agents, actions, strict=True)))
            total += sum(rewards.values())
        returns.append(total)
    return float(np.mean(returns))


def run(new_env: Callable[[], Any], seed: int, steps: int, episodes: int) -> tuple[float, float]:
    """The scores of one run's policy before training (its seeded initial weights) and after,
    on the envs ``new_env`` makes: the first says what the budget's learning is measured from."""
    vec = sb3_vec_env(new_env(), COPIES)
    model = PPO("MlpPolicy", vec, n_steps=MAX_CYCLES * 4, batch_size=600, seed=seed, device="cpu")
    untrained = score(model, new_env, episodes)
    model.learn(total_timesteps=steps)
    vec.close()
    return untrained, score(model, new_env, episodes)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--steps", type=int, default=200_000)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument("--discrete", action="store_true", help="discrete actions")
    parser.add_argument("--smoke", action="store_true", help="one seed, one rollout, 2 episodes")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    seeds, steps, episodes = ([0], 1, 2) if args.smoke else (args.seeds, args.steps, args.episodes)

    results: dict[str, list[tuple[float, float]]] = {"bare": [], "one-hot label": []}
    print(f"PPO on simple_spread (3 agents), {steps} agent steps a run, {episodes} episodes scored")
    print(f"{'variant':<14} {'seed':>4} {'untrained':>9} {'trained':>9}")
    for seed in seeds:
        for variant in results:
            new_env = partial(make, variant != "bare", not args.discrete)
            untrained, trained = run(new_env, seed, steps, episodes)
            results[variant].append((untrained, trained))
            print(f"{variant:<14} {seed:>4} {untrained:>9.2f} {trained:>9.2f}", flush=True)
    for variant, pairs in results.items():
        before, after = zip(*pairs, strict=True)
        spread = statistics.stdev(after) if len(after) > 1 else float("nan")
        print(f"{variant:<14} mean {statistics.mean(before):9.2f} {statistics.mean(after):9.2f}"
              f"  sd of trained over seeds {spread:.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
