"""Structural entropy of your own trajectories: positions from any simulator, as a NumPy array.

    python examples/entropy_of_trajectory.py            # 200 frames of 12 agents
    python examples/entropy_of_trajectory.py --smoke    # 20 frames

Two flocks of six agents start side by side and fly apart; agent 11, launched in the second
flock, flies with the first. Each frame's interaction graph (paper eq. 3.5) gives
H^1 >= H^2 >= H^inf and the H^2 communities. Once the flocks have parted, the communities put
agent 11 with agents of the first flock, so their NMI with the launch flocks stays below 1: they
follow who flies with whom. (The exact H^2 optimum also splits the group of seven into 3 + 4
while it keeps the five together: on a near-clique of seven, splitting lowers H^2.)
"""

from __future__ import annotations

import argparse

import numpy as np

from collabmarl.entropy import GraphConfig, Trajectory, entropy_timeline


def two_flocks(n_frames: int, *, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Positions [T, 12, 2] of two flocks that start side by side and fly apart, with a small
    wobble per agent, and the flock each agent was launched in."""
    rng = np.random.default_rng(seed)
    launched = np.repeat([0, 1], 6)
    heading = np.where(launched == 0, -1.0, 1.0)
    heading[11] = -1.0  # launched in flock 1, flies with flock 0
    frame = np.arange(n_frames)[:, None]
    phase = rng.uniform(0, 2 * np.pi, 12)[None, :]
    x = heading[None, :] * 0.02 * frame + 0.03 * np.sin(0.1 * frame + phase)
    y = np.tile(np.linspace(-0.15, 0.15, 6), 2)[None, :] + 0.03 * np.cos(0.1 * frame + phase)
    return np.stack([x, y], axis=-1), launched


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="20 frames")
    args = parser.parse_args()

    positions, launched = two_flocks(20 if args.smoke else 200)
    trajectory = Trajectory(positions, dt=0.1, labels=launched)  # velocities: finite differences
    graph = GraphConfig(alpha=4.0, beta=0.1, tau=0.05, window=5)  # pairs closer than about 0.9
    table = entropy_timeline(trajectory, graph=graph, progress=False)
    columns = ["frame", "H1", "H2", "Hinf", "n_communities", "nmi"]
    print(table[columns].iloc[:: max(1, len(table) // 10)].to_string(index=False))
    launch = " ".join(map(str, launched))
    print(f"last frame: communities {table['communities'].iloc[-1]} (launched in {launch})")


if __name__ == "__main__":
    main()
