"""Share of training time spent relabeling (coalition=se), at a given relabel interval.

Trains MAPPO on the cpu preset (60 vectorised envs, 6000 frames a batch, 1 torch thread,
no evaluation, no checkpoints) with ``coalition=se`` relabeling after every iteration, and
times each :meth:`Relabel.update` (the measuring rollout, the interaction graphs, the H^2
communities, setting the labels, logging) against the whole run. With ``N`` iterations, an
update time ``u`` and an iteration time ``t`` (collection + training, without updates), an
interval of ``k`` iterations spends

    share(k) = u / (k t + u)

of training time on relabeling. Both ``u`` and ``t`` are medians over the run, so one slow
iteration does not decide the answer.

Usage: .venv/bin/python benchmarks/relabel_cost.py [--iterations 6] [--intervals 1 5 10]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from typing import Any

import torch
from benchmarl.experiment.callback import Callback

from collabmarl.experiment.build import build_experiment, compose_config
from collabmarl.experiment.relabel import Relabel


class _IterationClock(Callback):
    """Wall time between the end of consecutive training iterations."""

    def __init__(self) -> None:
        super().__init__()
        self.stamps: list[float] = []

    def on_batch_collected(self, batch: Any) -> None:
        self.stamps.append(time.perf_counter())


def measure(task: str, iterations: int, folder: str) -> tuple[float, float]:
    """Median seconds of one relabel update and of one iteration without it."""
    spec = compose_config(
        [
            "algorithm=mappo",
            f"task=vmas/{task}",
            "experiment=cpu",
            "coalition=se",
            "coalition.dynamic.interval=1",
            f"experiment.max_n_frames={6000 * iterations}",
            "experiment.checkpoint_at_end=false",
            "experiment.checkpoint_interval=0",
            "experiment.evaluation=false",
            "experiment.loggers=[]",
            f"experiment.save_folder={folder}",
        ]
    )
    experiment = build_experiment(spec)
    clock = _IterationClock()
    clock.experiment = experiment
    experiment.callbacks.append(clock)
    updates: list[float] = []
    original = Relabel.update

    def timed(self: Relabel) -> Any:
        start = time.perf_counter()
        try:
            return original(self)
        finally:
            updates.append(time.perf_counter() - start)

    Relabel.update = timed  # type: ignore[method-assign]
    try:
        experiment.run()
    finally:
        Relabel.update = original  # type: ignore[method-assign]
    # Consecutive collections bracket one training step, one update and the next collection;
    # the first batch (env warm-up) is outside every gap.
    gaps = [b - a for a, b in zip(clock.stamps, clock.stamps[1:], strict=False)]
    per_update = statistics.median(updates)
    per_iteration = statistics.median(gaps) - per_update
    return per_update, per_iteration


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=6)
    parser.add_argument("--intervals", type=int, nargs="+", default=[1, 5, 10])
    parser.add_argument("--tasks", nargs="+", default=["balance", "discovery"])
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"torch threads: {torch.get_num_threads()}, iterations: {args.iterations}")
    header = " | ".join(f"share at k={k}" for k in args.intervals)
    print(f"| task | update (s) | iteration (s) | {header} |")
    print("| --- | ---: | ---: |" + " ---: |" * len(args.intervals))
    with tempfile.TemporaryDirectory() as tmp:
        for task in args.tasks:
            u, t = measure(task, args.iterations, tmp)
            shares = " | ".join(f"{u / (k * t + u):.1%}" for k in args.intervals)
            print(f"| {task} | {u:.2f} | {t:.2f} | {shares} |")


if __name__ == "__main__":
    main()
