"""Three of collab report's bootstraps, collabmarl's functions against rliable's own.

``collab report`` draws a performance profile per task and over all tasks, each a stratified
bootstrap (2,000 draws by default) of the fraction of runs above each of 101 thresholds.
rliable's default profile function calls ``np.mean(scores > tau)`` once per threshold through
``np.vectorize``; ``collabmarl.stats.metrics.performance_profiles`` passes a function that
compares all thresholds at once. The probability of improvement of each variant on its
baseline is a bootstrap too; rliable calls ``scipy.stats.mannwhitneyu`` once per task and
draw, collabmarl counts the pairs directly. The IQM (S2, and every point of Figure 4) is
``scipy.stats.trim_mean`` in rliable and the same partition without scipy's wrapper here.
This times both sides on the same scores and the same seeded bootstrap, one after the other,
and checks that they give the same numbers.

Usage: .venv/bin/python benchmarks/report_speed.py [--runs 3] [--tasks 4] [--reps 2000]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from rliable import library as rly
from rliable import metrics as rmetrics

from collabmarl.stats.metrics import (
    METRICS,
    interval_estimates,
    key_seed,
    performance_profiles,
    probability_of_improvement,
    seeded_global_numpy,
)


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

    print(f"{args.runs} runs x {args.tasks} tasks, {args.reps} bootstrap draws, CPU seconds "
          f"(best of {args.repeat}):")  # fmt: skip
    _compare(f"performance profile, {len(taus)} taus", rliable_default, ours, args.repeat)

    other = np.random.default_rng(1).uniform(0, 1, (args.runs, args.tasks))

    def ours_poi() -> tuple[float, ...]:
        est = probability_of_improvement({"k": (scores, other)}, reps=args.reps, seed=0)["k"]
        return est.point, est.low, est.high

    def rliable_poi() -> tuple[float, ...]:
        ((point, ci),) = interval_estimates(
            {"k": [scores, other]},
            lambda x, y: np.array([rmetrics.probability_of_improvement(x, y)]),
            reps=args.reps, seed=0,
        ).values()  # fmt: skip
        return point[0], ci[0, 0], ci[1, 0]

    _compare("probability of improvement", rliable_poi, ours_poi, args.repeat)

    def iqm_with(func: Callable[[np.ndarray], Any]) -> Callable[[], tuple[float, ...]]:
        def run() -> tuple[float, ...]:
            ((point, ci),) = interval_estimates(
                {"k": scores}, lambda x: np.array([func(x)]), reps=args.reps, seed=0
            ).values()
            return point[0], ci[0, 0], ci[1, 0]

        return run

    _compare("IQM (S2)", iqm_with(rmetrics.aggregate_iqm), iqm_with(METRICS["iqm"]), args.repeat)


def _compare(what: str, theirs: Callable[[], Any], ours: Callable[[], Any], repeat: int) -> None:
    """Time rliable's way and ours (best CPU time of ``repeat``) and check the results agree."""
    timings = {}
    for name, func in (("rliable", theirs), ("collabmarl", ours)):
        best = float("inf")
        for _ in range(repeat):
            start = time.process_time()
            result = func()
            best = min(best, time.process_time() - start)
        timings[name] = (best, result)
    (slow, a), (fast, b) = timings["rliable"], timings["collabmarl"]
    same = all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    print(f"{what}:")
    print(f"  rliable:    {slow:.2f} s")
    print(f"  collabmarl: {fast:.2f} s  ({fast / slow:.2f}x the time)")
    print(f"  same point and CI: {same}")


if __name__ == "__main__":
    main()
