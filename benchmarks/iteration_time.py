"""What the coalition label costs per training iteration, phase by phase (the paper's Figure 6).

The paper says labeled variants have higher iteration times, "primarily due to increased
training time". This trains each variant (``coalition=none``, the label ``c``, label and
aggregate ``ca``) for a few iterations under the preset that the ``paper-cpu`` grid gives the
algorithm (``cpu``, or ``cpu-offpolicy`` for MADDPG, IDDPG and MASAC; ``--grid`` names another
grid), 1 torch thread, with evaluation off, and reads BenchMARL's own per-iteration timers
(``timers/collection_time``, ``timers/training_time``) from the run's csv. The first iteration
of each run is left out (warm-up). The variants take turns within a round, in an order that
rotates from round to round, so that load from other processes and the position in a round hit
every variant alike. Ratios are paired within a round, then the median over rounds is given.

Usage: .venv/bin/python benchmarks/iteration_time.py [--algorithms mappo qmix] [--rounds 3]
[--variants none c ca] [--grid paper-cpu]
"""

from __future__ import annotations

import argparse
import logging
import statistics
import tempfile
from pathlib import Path

import torch

from collabmarl.experiment.build import build_experiment, compose_config
from collabmarl.runs import find_runs, read_scalar
from collabmarl.sweep.grid import load_grid

VARIANTS = ["none", "c", "ca"]
PHASES = ["collection", "training"]


def time_one(
    algorithm: str, preset: str, task: str, variant: str, iters: int, folder: Path
) -> dict[str, float]:
    """Mean seconds per iteration of each phase, over iterations 2..iters of one fresh run."""
    folder.mkdir(parents=True)
    spec = compose_config(
        [
            f"algorithm={algorithm}",
            f"task=vmas/{task}",
            f"experiment={preset}",
            f"coalition={variant}",
            f"experiment.max_n_iters={iters}",
            "experiment.max_n_frames=null",
            "experiment.evaluation=false",
            "experiment.checkpoint_interval=0",
            "experiment.checkpoint_at_end=false",
            f"experiment.save_folder={folder}",
        ]
    )
    build_experiment(spec).run()
    (run,) = find_runs(folder)
    return {p: float(read_scalar(run, f"timers_{p}_time")[1][1:].mean()) for p in PHASES}


def paired_change(
    own: list[dict[str, float]], base: list[dict[str, float]], phase: str | None
) -> float:
    """Median over rounds of own / base - 1, for one phase's seconds or (``None``) their sum;
    paired within a round, so that a load spike hits both sides of the ratio."""

    def seconds(t: dict[str, float]) -> float:
        return sum(t.values()) if phase is None else t[phase]

    return statistics.median(seconds(t) / seconds(b) for t, b in zip(own, base, strict=True)) - 1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algorithms", nargs="+", default=["mappo", "qmix"])
    parser.add_argument("--tasks", nargs="+", default=["balance"])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--variants", nargs="+", default=VARIANTS, choices=VARIANTS)
    parser.add_argument("--grid", default="paper-cpu", help="the grid that gives each preset")
    parser.add_argument(
        "--iters", type=int, default=3, help="iterations a run; the first is warm-up"
    )
    args = parser.parse_args()
    if args.iters < 2:
        parser.error(f"--iters {args.iters}: needs at least 2, the first is left out as warm-up")
    if "none" not in args.variants:
        parser.error(f"--variants {' '.join(args.variants)}: add none, the one the others face")
    variants = list(dict.fromkeys(args.variants))
    grid = load_grid(args.grid)
    torch.set_num_threads(1)
    # torchrl's INFO lines (one per replay buffer) would land in the table on stdout.
    logging.getLogger("torchrl").setLevel(logging.WARNING)
    print(f"torch threads: 1, {args.rounds} rounds, {args.iters - 1} timed iterations a run")
    presets = ", ".join(f"{a} {grid.preset(a)}" for a in args.algorithms)
    print(f"presets (from the {args.grid} grid): {presets}")
    header = "| task | algorithm | variant | collection s | training s | vs none: collection"
    print(f"{header} | vs none: training | vs none: both |")
    print("| --- | --- | --- | ---: | ---: | ---: | ---: | ---: |")
    with tempfile.TemporaryDirectory() as tmp:
        for task in args.tasks:
            for algorithm in args.algorithms:
                preset = grid.preset(algorithm)
                times: dict[str, list[dict[str, float]]] = {v: [] for v in variants}
                for r in range(args.rounds):
                    order = variants[r % len(variants) :] + variants[: r % len(variants)]
                    for variant in order:
                        folder = Path(tmp) / f"{task}-{algorithm}-{variant}-{r}"
                        times[variant].append(
                            time_one(algorithm, preset, task, variant, args.iters, folder)
                        )
                for variant in variants:
                    own = times[variant]
                    med = {p: statistics.median(t[p] for t in own) for p in PHASES}
                    paired = {p: paired_change(own, times["none"], p) for p in PHASES}
                    both = paired_change(own, times["none"], None)
                    print(
                        f"| {task} | {algorithm} | {variant} | {med['collection']:.2f} | "
                        f"{med['training']:.2f} | {paired['collection']:+.1%} | "
                        f"{paired['training']:+.1%} | {both:+.1%} |",
                        flush=True,
                    )


if __name__ == "__main__":
    main()
