"""Performance profiles: collabmarl's one-comparison profile function against rliable's default.

``collab report`` draws a performance profile per task and over all tasks, each a stratified
bootstrap (2,000 draws by default) of the fraction of runs above each of 101 thresholds.
rliable's default profile function calls ``np.mean(scores > tau)`` once per threshold through
``np.vectorize``; ``collabmarl.stats.metrics.performance_profiles`` passes a function that
compares all thresholds at once. This times both on the same scores and the same seeded
bootstrap, side by side, and checks that they give the same numbers.

Usage: .venv/bin/python benchmarks/report_speed.py [--runs 3] [--tasks 4] [--reps 2000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from rliable import library as rly

from collabmarl.stats.metrics import key_seed, performance_profiles, seeded_global_numpy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="seeds per algorithm")
    parser.add_argument("--tasks", type=int, default=4)
    parser.add_argument("--reps", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=3, help="timings per side; the best is kept")
    args = parser.parse_args()
    scores = np.random.default_rng(0).uniform(0, 1, (args.runs, args.tasks))
    taus = np.linspace(0, 1, 101)

    def ours() -> tuple[np.ndarray, ...]:
        return performance_profiles({"x": scores}, taus, reps=args.reps, seed=0)["x"]

    def rliable_default() -> tuple[np.ndarray, ...]:
        with seeded_global_numpy(key_seed(0, "x")):
            profile, cis = rly.create_performance_profile({"x": scores}, taus, reps=args.reps)
        return profile["x"], cis["x"][0], cis["x"][1]

    timings = {}
    for name, func in (("rliable default", rliable_default), ("collabmarl", ours)):
        best = float("inf")
        for _ in range(args.repeat):
            start = time.process_time()
            result = func()
            best = min(best, time.process_time() - start)
        timings[name] = (best, result)
    (slow, a), (fast, b) = timings["rliable default"], timings["collabmarl"]
    same = all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    print(f"one profile, {args.runs} runs x {args.tasks} tasks, {len(taus)} taus, {args.reps} "
          f"bootstrap draws, CPU seconds (best of {args.repeat}):")  # fmt: skip
    print(f"  rliable default: {slow:.2f} s")
    print(f"  collabmarl:      {fast:.2f} s  ({fast / slow:.2f}x the time)")
    print(f"  same fractions and CIs: {same}")


if __name__ == "__main__":
    main()
