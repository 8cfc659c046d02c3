"""The cost of COLLAB on a PettingZoo env: coalition_labels_v0 per step, as a ratio to the bare
env, and the cooperation monitor per episode, next to the episode's own time.

MPE ``simple_spread`` (parallel API, discrete actions, 25-step episodes) with 3 and 30 agents,
side by side in one run. Each round steps every variant through the same seeded actions,
interleaved step by step (the order rotating), so that load from other processes and the CPU's
state hit them alike; the table gives the median seconds per step and the median of the
per-round ratios to the bare env. The issue's
goal: at most 1.03 for a scalar label and 1.10 with ``aggregate``.

The monitor's row: one episode's positions (observation columns 2:4), fed step by step to a
:class:`~collabmarl.labeling.CooperationMonitor` with the default graph and the labels, then its
reading (:func:`~collabmarl.entropy.entropy_timeline` over the episode's frames); its time is set
against that of the bare env stepping the same episode.

Usage: .venv/bin/python benchmarks/wrapper_overhead.py [--rounds 7] [--steps 500]
       [--agents 3 30]; ``--smoke`` runs it in seconds, for its test, with no meaningful times.
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from collabmarl.labeling import CooperationMonitor
from collabmarl.pettingzoo import coalition_labels_v0

with warnings.catch_warnings():  # PettingZoo 1.25 warns that MPE moves to mpe2
    warnings.simplefilter("ignore", DeprecationWarning)
    from pettingzoo.mpe import simple_spread_v3

MAX_CYCLES = 25
VARIANTS: dict[str, Callable[[Any], Any]] = {
    "bare": lambda env: env,
    "scalar label": lambda env: coalition_labels_v0(env, "contiguous:3"),
    "one-hot label": lambda env: coalition_labels_v0(env, "contiguous:3", "onehot"),
    "scalar + aggregate": lambda env: coalition_labels_v0(env, "contiguous:3", aggregate=True),
}


def make(n_agents: int, variant: str) -> Any:
    env = simple_spread_v3.parallel_env(N=n_agents, max_cycles=MAX_CYCLES)
    return VARIANTS[variant](env)


def seconds_per_step(envs: dict[str, Any], actions: list[dict[str, int]]) -> dict[str, float]:
    """Step every env of ``envs`` through ``actions``, interleaved: at each step each env in
    turn, the order rotating from step to step, so that a moment's load or a cache's warmth
    falls on all alike (every env resets at each episode's end, untimed; the same seed and
    actions keep them in step). Seconds per step of each."""
    for env in envs.values():
        env.reset(seed=0)
    names = list(envs)
    total = dict.fromkeys(names, 0.0)
    for i, step in enumerate(actions):
        if not envs[names[0]].agents:
            for env in envs.values():
                env.reset(seed=0)
        for name in names[i % len(names) :] + names[: i % len(names)]:
            start = time.perf_counter()
            envs[name].step(step)
            total[name] += time.perf_counter() - start
    return {name: seconds / len(actions) for name, seconds in total.items()}


def monitor_episode(n_agents: int) -> tuple[float, float]:
    """Seconds for one bare episode, and for the monitor to read it."""
    env = make(n_agents, "bare")
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    frames, start = [], time.perf_counter()
    while env.agents:
        obs, *_ = env.step({a: int(rng.integers(5)) for a in env.agents})
        frames.append(np.stack([obs[a][2:4] for a in env.possible_agents]))
    episode = time.perf_counter() - start
    labels = [int(3 * i / n_agents) for i in range(n_agents)]  # contiguous:3
    monitor = CooperationMonitor(n_agents, labels=labels, dt=0.1)
    start = time.perf_counter()
    for t, frame in enumerate(frames):
        monitor.step(frame, done=t == len(frames) - 1)
    return episode, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--steps", type=int, default=500, help="steps timed per round")
    parser.add_argument("--agents", type=int, nargs="+", default=[3, 30])
    parser.add_argument("--smoke", action="store_true", help="2 rounds of 30 steps")
    args = parser.parse_args()
    rounds, steps = (2, 30) if args.smoke else (args.rounds, args.steps)
    print(f"simple_spread, {rounds} rounds x {steps} steps, {MAX_CYCLES}-step episodes")
    print("| agents | variant | s/step (median) | vs bare (paired median) |")
    print("| ---: | --- | ---: | ---: |")
    for n in args.agents:
        envs = {v: make(n, v) for v in VARIANTS}
        rng = np.random.default_rng(n)
        agents = envs["bare"].possible_agents
        actions = [{a: int(rng.integers(5)) for a in agents} for _ in range(steps)]
        seconds_per_step(envs, actions[:MAX_CYCLES])  # warm-up, not timed
        times: dict[str, list[float]] = {v: [] for v in VARIANTS}
        for _ in range(rounds):
            for variant, seconds in seconds_per_step(envs, actions).items():
                times[variant].append(seconds)
        for variant, seen in times.items():
            ratio = statistics.median(t / b for t, b in zip(seen, times["bare"], strict=True))
            print(f"| {n} | {variant} | {statistics.median(seen):.2e} | {ratio:.3f} |")
    print()
    print("| agents | episode s (bare env) | monitor s per episode | monitor / episode |")
    print("| ---: | ---: | ---: | ---: |")
    for n in args.agents:
        monitor_episode(n)  # warm-up: numba compiles the entropy kernels once
        runs = [monitor_episode(n) for _ in range(rounds)]
        episode = statistics.median(r[0] for r in runs)
        cost = statistics.median(r[1] for r in runs)
        print(f"| {n} | {episode:.2e} | {cost:.2e} | {cost / episode:.1f} |")


if __name__ == "__main__":
    main()
