"""Speed and quality of the structural-entropy toolkit, side by side in one run (issues 3, 14).

Run: ``.venv/bin/python benchmarks/entropy_speed.py [--full10]``. Numba compile time is measured
first and reported apart; every timing after it is warm. ``--full10`` times the exhaustive
enumeration at n = 10 in full (about a minute); without it n = 10 is extrapolated from n = 9 by
the ratio of tree counts, and the table says so.

The greedy is compared with the exact solvers on two families of random graphs, ``er`` (each
pair an edge with probability 0.4, uniform weights) and ``swarm`` (agents uniform in a square,
edges within distance 1, Gaussian weights, mean degree up to 10): the share of graphs where the
greedy's entropy is within 1e-9 of the exact optimum ("hits") and the mean gap in bits.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402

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


def _erdos_renyi(rng: np.random.Generator, n: int) -> np.ndarray:
    """Each pair an edge with probability 0.4, weight uniform in [0, 1)."""
    a = rng.random((n, n)) * (rng.random((n, n)) < 0.4)
    w = np.triu(a, 1)
    return w + w.T


def _swarm(rng: np.random.Generator, n: int) -> sp.csr_array:
    """n agents uniform in a square sized for a mean degree of 10 at radius 1 (less near the
    edges), Gaussian weights exp(-|x_i - x_j|^2)."""
    x = rng.random((n, 2)) * np.sqrt(n * np.pi / 10)
    return proximity_graph(x, radius=1.0, beta=0, gamma=0)


FAMILIES = {"er": _erdos_renyi, "swarm": _swarm}


def _hits(gaps: list[float]) -> str:
    g = np.array(gaps)
    assert g.min() > -1e-9, "a greedy tree below the exact optimum"
    return f"{np.mean(g < 1e-9):>5.0%} {max(g.mean(), 0.0):>8.4f}"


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
        greedy_tree(w4, h)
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

    print("\nGreedy at n = 1000 (swarm): best of 5, interleaved; x = time / merges-only time")
    t0 = time.perf_counter()
    w = _swarm(rng, 1000)
    build = time.perf_counter() - t0
    print(f"  graph (cKDTree radius): {build:.3f} s, mean degree {w.nnz / 1000:.1f}")
    runs = {
        "H^2 merges only (refine=False)": lambda: greedy_tree(w, refine=False),
        "H^2 refined (default)": lambda: greedy_tree(w),
        "H^3 (default)": lambda: greedy_tree(w, 3),
        "binary hierarchy (H^inf upper bound)": lambda: greedy_tree(w, None),
    }
    fastest = dict.fromkeys(runs, np.inf)
    for _ in range(5):  # interleaved, so that a changing load hits every variant alike
        for label, fn in runs.items():
            fastest[label] = min(fastest[label], _best_of(fn, 1))
    base = fastest["H^2 merges only (refine=False)"]
    for label, fn in runs.items():
        g = fn()
        print(f"  {label:<38} {fastest[label]:.3f} s ({fastest[label] / base:.2f}x)  "
              f"H = {g.entropy:.4f} bits, {g.communities().max() + 1} root children")  # fmt: skip

    print("\nTimeline: 500 frames, 5 agents (graphs, H^1, H^2, H^inf, communities, NMI/ARI)")
    pos = np.cumsum(rng.normal(size=(500, 5, 2)) * 0.05, axis=0)
    tr = Trajectory(pos, dt=0.1, labels=[0, 0, 1, 1, 1])
    t = _best_of(lambda: entropy_timeline(tr, progress=False), 3)
    print(f"  {t:.3f} s")

    print("\nGreedy H^2 vs exact H^2, 50 graphs per family and n: hits and mean gap (bits)")
    print(f"{'family':>6} {'n':>3} | {'merges only':>14} | {'refined':>14} | binary H^inf gap")
    for family, make in FAMILIES.items():
        for n in (8, 12, 16):
            before, after, binary = [], [], []
            for _ in range(50):
                w = make(rng, n)
                h2, hinf = optimal_tree(w, 2).entropy, optimal_tree(w).entropy
                before.append(greedy_tree(w, refine=False).entropy - h2)
                after.append(greedy_tree(w).entropy - h2)
                binary.append(greedy_tree(w, None).entropy - hinf)
            print(f"{family:>6} {n:>3} | {_hits(before)} | {_hits(after)} | "
                  f"{np.mean(binary):>16.4f}")  # fmt: skip

    heights = (3, 4, 5, 6)
    print("\nGreedy H^k vs exact H^k, 50 graphs per family and n: hits and mean gap (bits)")
    print(f"{'family':>6} {'n':>3} | " + " | ".join(f"{f'k = {k}':>14}" for k in heights)
          + " | H^k rises with k | H^inf above H^6")  # fmt: skip
    for family, make in FAMILIES.items():
        for n in (8, 12):
            gaps: dict[int, list[float]] = {k: [] for k in heights}
            rises = above = 0
            for _ in range(50):
                w = make(rng, n)
                greedy = [greedy_tree(w, k).entropy for k in (2, *heights)]
                rises += any(b > a + 1e-12 for a, b in zip(greedy, greedy[1:], strict=False))
                above += greedy_tree(w, None).entropy > greedy[-1] + 1e-12
                for k, h in zip(heights, greedy[1:], strict=True):
                    gaps[k].append(h - optimal_tree(w, k).entropy)
            print(f"{family:>6} {n:>3} | " + " | ".join(_hits(gaps[k]) for k in heights)
                  + f" | {rises:>16} | {above:>15}")  # fmt: skip


if __name__ == "__main__":
    main()
