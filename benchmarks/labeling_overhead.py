"""Throughput cost of the coalition label: collection frames/s with and without it.

Builds the same BenchMARL MAPPO experiment (cpu preset: 60 vectorised envs, 6000 frames a
batch, 1 torch thread) twice per task, once with ``coalition=none`` and once with the scalar
label, then times collector batches in alternating rounds (A B A B ...) so that load from
other processes hits both variants alike. Reports the median frames/s and the median of the
per-round ratios to the unlabeled run.

Usage: .venv/bin/python benchmarks/labeling_overhead.py [--rounds 10] [--batches 2]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import torch

from collabmarl.experiment.build import build_experiment, compose_config

VARIANTS = {
    "none": "coalition=none",
    "label": "coalition=c",
    "label+aggregate": "coalition=ca",
}


def make_collector(task: str, variant: str, folder: str):
    spec = compose_config(
        [
            "algorithm=mappo",
            f"task=vmas/{task}",
            "experiment=cpu",
            variant,
            "experiment.checkpoint_at_end=false",
            "experiment.evaluation=false",
            f"experiment.save_folder={folder}",
        ]
    )
    experiment = build_experiment(spec)
    return iter(experiment.collector), experiment.config.on_policy_collected_frames_per_batch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--batches", type=int, default=2, help="batches timed per round")
    parser.add_argument("--tasks", nargs="+", default=["balance", "discovery"])
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"torch threads: {torch.get_num_threads()}, rounds: {args.rounds} x {args.batches}")
    print("| task | variant | frames/s (median) | min..max over rounds | vs none (paired) |")
    print("| --- | --- | ---: | ---: | ---: |")
    with tempfile.TemporaryDirectory() as tmp:
        for task in args.tasks:
            collectors = {v: make_collector(task, o, tmp) for v, o in VARIANTS.items()}
            for it, _ in collectors.values():  # warm-up batch, not timed
                next(it)
            fps: dict[str, list[float]] = {v: [] for v in VARIANTS}
            for _ in range(args.rounds):
                for variant, (it, frames) in collectors.items():
                    start = time.perf_counter()
                    for _ in range(args.batches):
                        next(it)
                    fps[variant].append(args.batches * frames / (time.perf_counter() - start))
            for variant, values in fps.items():
                # Paired within a round, so that a load spike hits both sides of the ratio.
                ratios = [v / b for v, b in zip(values, fps["none"], strict=True)]
                med = statistics.median(values)
                spread = f"{min(values):.0f}..{max(values):.0f}"
                paired = statistics.median(ratios) - 1
                print(f"| {task} | {variant} | {med:.0f} | {spread} | {paired:+.1%} |")


if __name__ == "__main__":
    main()
