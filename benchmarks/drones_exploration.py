"""Does exploration survive on ``vmas/drones``? Episode length and crashes under random actions,
for the ``attitude`` (default) and ``motor`` control modes, side by side on the same seeds.

Policies: zero actions (hover), Gaussian noise of std 0.3 and 1.0 of the action range (clipped;
PPO's early exploration looks like this), and uniform actions over the range. Each row is
``--envs`` episodes of at most 100 steps, one torch thread.

Usage: .venv/bin/python benchmarks/drones_exploration.py [--envs 400]
"""

from __future__ import annotations

import argparse

import torch
import vmas

from collabmarl.scenarios.drones import Scenario

POLICIES = {"zero": 0.0, "gauss 0.3": 0.3, "gauss 1.0": 1.0, "uniform": None}


def episodes(control: str, scale: float | None, n_envs: int, seed: int) -> dict[str, float]:
    scenario = Scenario()
    env = vmas.make_env(scenario, num_envs=n_envs, device="cpu", continuous_actions=True,
                        seed=seed, control=control)  # fmt: skip
    env.reset()
    generator = torch.Generator().manual_seed(seed)
    alive = torch.ones(n_envs, dtype=torch.bool)
    total, length = torch.zeros(n_envs), torch.zeros(n_envs)
    for _ in range(100):
        actions = []
        for agent in env.agents:
            if scale is None:
                x = torch.rand(n_envs, 4, generator=generator) * 2 - 1
            else:
                x = (torch.randn(n_envs, 4, generator=generator) * scale).clamp(-1, 1)
            actions.append(x * agent.action.u_range_tensor)
        _, rewards, dones, _ = env.step(actions)
        total += rewards[0] * alive
        length += alive
        alive &= ~dones
    return {
        "return": float(total.mean()),
        "length": float(length.mean()),
        "crashed": int((~alive).sum()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=400)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"vmas/drones, {args.envs} episodes of <= 100 steps per row, seed {args.seed}")
    print(f"{'control':9} {'policy':10} {'return':>8} {'mean length':>12} {'crashed':>10}")
    for policy, scale in POLICIES.items():
        for control in ("attitude", "motor"):
            r = episodes(control, scale, args.envs, args.seed)
            print(f"{control:9} {policy:10} {r['return']:8.2f} {r['length']:12.1f} "
                  f"{r['crashed']:>5}/{args.envs}")  # fmt: skip


if __name__ == "__main__":
    main()
