"""Speed of the structural-entropy toolkit, side by side in one run (issue 3).

Run: ``.venv/bin/python benchmarks/entropy_speed.py [--full10]``. Numba compile time is measured
first and reported apart; every timing after it is warm. ``--full10`` times the exhaustive
enumeration at n = 10 in full (about a minute); without it n = 10 is extrapolated from n = 9 by
the ratio of tree counts, and the table says so.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from collabmarl.entropy import (  # noqa: E402
    Trajectory,
    count_encoding_trees,
    entropy_timeline,
    exhaustive_minimum,
    greedy_tree,
    optimal_tree,
    proximity_graph,
)


def _graph(rng: np.random.Generator, n: int) -> np.ndarray:
    w = np.triu(rng.random((n, n)), 1)
    return w + w.T


def _best_of(fn, repeat: int) -> float:  # type: ignore[no-untyped-def]
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--full10", action="store_true", help="time n=10 exhaustively in full")
    args = parser.parse_args()
    rng = np.random.default_rng(0)

    t0 = time.perf_counter()
    w4 = _graph(rng, 4)
    for h in (1, 2, 3, None):
        optimal_tree(w4, h)
    exhaustive_minimum(w4)
    print(f"numba first call (compile or cache load): {time.perf_counter() - t0:.2f} s\n")

    print("Exact H^inf: binary-split subset DP vs exhaustive enumeration of all a(n) trees")
    print(f"{'n':>3} {'trees a(n)':>12} {'exhaustive s':>14} {'DP s':>10} {'speed-up':>10}  agree")
    last = None
    for n in range(6, 11):
        w = _graph(rng, n)
        dp = _best_of(lambda w=w: optimal_tree(w), 5)
        h_dp = optimal_tree(w).entropy
        note = ""
        if n <= 9 or args.full10:
            t0 = time.perf_counter()
            best, count = exhaustive_minimum(w)
            ex = time.perf_counter() - t0
            assert count == count_encoding_trees(n)
            agree = f"{abs(best.entropy - h_dp):.1e}"
            last = (n, ex)
        else:
            assert last is not None
            ex = last[1] * count_encoding_trees(n) / count_encoding_trees(last[0])
            agree = "n/a"
            note = f"  <- EXTRAPOLATED from n={last[0]} x a({n})/a({last[0]}), not measured"
        print(
            f"{n:>3} {count_encoding_trees(n):>12} {ex:>14.4f} {dp:>10.6f} {ex / dp:>10.0f}  "
            f"{agree}{note}"
        )

    print("\nExact solvers at n = 16 (dense random weights)")
    w16 = _graph(rng, 16)
    for label, h in (("H^inf", None), ("H^2", 2)):
        t = _best_of(lambda h=h: optimal_tree(w16, h), 3)
        print(f"  {label:<6} {t:.3f} s  (H = {optimal_tree(w16, h).entropy:.4f} bits)")
    w12 = _graph(rng, 12)
    t = _best_of(lambda: optimal_tree(w12, 3), 1)
    print(f"  H^3 at n = 12 (O(4^n) DP): {t:.3f} s")

    print("\nGreedy H^2 on a sparse random geometric graph, n = 1000, average degree ~10")
    n = 1000
    x = rng.random((n, 2)) * np.sqrt(n * np.pi / 10)
    t0 = time.perf_counter()
    w = proximity_graph(x, radius=1.0, beta=0, gamma=0)
    build = time.perf_counter() - t0
    t = _best_of(lambda: greedy_tree(w), 3)
    g = greedy_tree(w)
    print(f"  graph (cKDTree radius): {build:.3f} s, mean degree {w.nnz / n:.1f}")
    print(f"  greedy H^2: {t:.3f} s per frame, {g.communities().max() + 1} communities, "
          f"H^2 = {g.entropy:.4f} bits")  # fmt: skip
    tb = _best_of(lambda: greedy_tree(w, None), 3)
    print(f"  greedy binary hierarchy (H^inf upper bound): {tb:.3f} s")

    print("\nTimeline: 500 frames, 5 agents (graphs, H^1, H^2, H^inf, communities, NMI/ARI)")
    pos = np.cumsum(rng.normal(size=(500, 5, 2)) * 0.05, axis=0)
    tr = Trajectory(pos, dt=0.1, labels=[0, 0, 1, 1, 1])
    t = _best_of(lambda: entropy_timeline(tr, progress=False), 3)
    print(f"  {t:.3f} s")

    print("\nGreedy vs exact on random graphs (gap in bits, 50 graphs per n)")
    print(f"{'n':>3} {'H^2 mean gap':>13} {'H^2 max gap':>12} {'H^2 exact hits':>15} "
          f"{'H^inf mean gap':>15} {'H^inf max gap':>14}")  # fmt: skip
    for n in (6, 10, 14):
        gaps2, gapsi = [], []
        for _ in range(50):
            a = rng.random((n, n)) * (rng.random((n, n)) < 0.4)
            w = np.triu(a, 1)
            w = w + w.T
            gaps2.append(greedy_tree(w, 2).entropy - optimal_tree(w, 2).entropy)
            gapsi.append(greedy_tree(w, None).entropy - optimal_tree(w).entropy)
        g2, gi = np.array(gaps2), np.array(gapsi)
        print(f"{n:>3} {g2.mean():>13.4f} {g2.max():>12.4f} {np.mean(g2 < 1e-9):>15.0%} "
              f"{gi.mean():>15.4f} {gi.max():>14.4f}")  # fmt: skip


def pursuit_speed(steps: int = 50, seed: int = 0) -> None:
    """Time per structural-entropy frame on ``magent/adversarial_pursuit`` (issue 13): 75 agents
    (25 predators, 50 prey) of a random policy, positions in grid cells and velocities one-step
    differences (``collabmarl.rollout.states``). The rollout is timed apart; each graph setting
    is timed warm (after a 2-frame warm-up) over all ``steps + 1`` frames, with the solver mix.
    Run: ``.venv/bin/python benchmarks/entropy_speed.py --pursuit [--steps N]``."""
    from collabmarl.entropy import GraphConfig
    from collabmarl.experiment.sources import random_source
    from collabmarl.rollout import record_rollout

    env = random_source("magent/adversarial_pursuit").env(1, seed)
    t0 = time.perf_counter()
    try:
        (tr,) = record_rollout(env, n_steps=steps, seed=seed)
    finally:
        env.close()
    print(f"adversarial_pursuit: {tr.n_agents} agents, {tr.n_frames} frames; random rollout "
          f"{(time.perf_counter() - t0) / steps * 1e3:.1f} ms per step")  # fmt: skip
    for alpha in (1.0, 0.01):
        graph = GraphConfig(alpha=alpha, tau=0.05)
        entropy_timeline(Trajectory(tr.positions[:2], tr.velocities[:2], dt=tr.dt), graph=graph,
                         progress=False)  # fmt: skip
        t0 = time.perf_counter()
        table = entropy_timeline(tr, graph=graph, progress=False)
        per = (time.perf_counter() - t0) / tr.n_frames
        mix = ", ".join(f"{k} {v}" for k, v in table["method"].value_counts().items())
        print(f"  alpha {alpha:<5} tau 0.05: {per * 1e3:8.2f} ms per SE frame ({mix}; mean "
              f"{table['n_edges'].mean():.0f} edges, {table['n_communities'].mean():.1f} "
              "communities)")  # fmt: skip


def _pursuit_main() -> None:
    parser = argparse.ArgumentParser(description=pursuit_speed.__doc__)
    parser.add_argument("--pursuit", action="store_true", help="time SE on adversarial_pursuit")
    parser.add_argument("--steps", type=int, default=50, help="rollout steps (frames - 1)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    pursuit_speed(args.steps, args.seed)


if __name__ == "__main__":
    import sys

    _pursuit_main() if "--pursuit" in sys.argv else main()
