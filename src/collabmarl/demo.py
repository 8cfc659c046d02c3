"""``collab demo``: MAPPO and C-MAPPO on balance with the ``cpu`` preset, side by side.

The two runs train in parallel, one thread each, as separate ``collab train`` processes.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from collabmarl.errors import CollabError
from collabmarl.experiment.sources import random_return
from collabmarl.runs import find_runs, read_scalar

VARIANTS = {"mappo": "coalition=none", "c-mappo": "coalition=c"}
VERDICT = (
    "One seed of each is no evidence either way. The studies' verdicts, over 3 to 5 seeds a "
    "variant, are on the Results page (docs/results.md) and in results/*/README.md."
)
"""What the demo prints beside its table: its two runs are one seed each, which a reader must
not take for a verdict."""
DESCRIPTION = (
    "Train MAPPO and C-MAPPO on vmas/balance with the cpu preset, one seed each, two at a time, "
    f"and plot both learning curves. {VERDICT}"
)
RETURN = "collection_reward_episode_reward_mean"
EVAL_RETURN = "eval_reward_episode_reward_mean"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``collab demo``."""
    parser = argparse.ArgumentParser(prog="collab demo", description=DESCRIPTION)
    parser.add_argument("--out", default="demo", help="output folder (default: demo)")
    parser.add_argument("--frames", type=int, default=180_000, help="frames per run")
    parser.add_argument("--seed", type=int, default=0)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.frames < 6000 or args.frames % 6000:
        raise CollabError(f"--frames={args.frames} must be a positive multiple of 6000.")

    out = Path(args.out).resolve()
    runs_dir = out / "runs"
    shutil.rmtree(runs_dir, ignore_errors=True)
    runs_dir.mkdir(parents=True)
    n_iters = args.frames // 6000
    print(f"collab demo: MAPPO and C-MAPPO on vmas/balance, {args.frames} frames each, in {out}")

    procs = {}
    for name, variant in VARIANTS.items():
        cmd = [
            sys.executable,
            "-m",
            "collabmarl.cli",
            "train",
            "algorithm=mappo",
            "task=vmas/balance",
            "experiment=cpu",
            variant,
            f"seed={args.seed}",
            "threads=1",
            f"experiment.max_n_frames={args.frames}",
            f"experiment.save_folder={runs_dir / name}",
        ]
        log = open(runs_dir / f"{name}.log", "w")  # noqa: SIM115 (closed below)
        procs[name] = (subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT), log)

    with tqdm(total=n_iters * len(procs), desc="training", unit="iter") as bar:
        while any(p.poll() is None for p, _ in procs.values()):
            time.sleep(2)
            bar.n = sum(_iterations_done(runs_dir / name) for name in procs)
            bar.refresh()
        bar.n = sum(_iterations_done(runs_dir / name) for name in procs)
        bar.refresh()
    for name, (proc, log) in procs.items():
        log.close()
        if proc.returncode != 0:
            raise CollabError(f"the {name} run failed; see {runs_dir / (name + '.log')}")

    summary = summarise({name: runs_dir / name for name in procs}, out, seed=args.seed)
    print()
    print(summary.table)
    print(f"\n{VERDICT}")
    print(f"\nlearning curves: {summary.png}")
    for name in procs:
        print(f"{name} run folder: {find_runs(runs_dir / name)[0]}")
    return 0


@dataclass(frozen=True)
class Summary:
    table: str
    """Markdown: first and final returns of each run, beside the random policy's."""
    png: Path
    title: str


def summarise(runs: dict[str, Path], out: Path, *, seed: int, episodes: int = 60) -> Summary:
    """The demo's table and learning-curve figure for its run folders (name to folder), with
    the return of uniform random actions over ``episodes`` episodes as the floor."""
    curves = {name: _curve(folder) for name, folder in runs.items()}
    floor = random_return("vmas/balance", episodes=episodes, seed=seed)
    title = (
        f"vmas/balance, cpu preset, seed {seed}\n"
        "one seed is no evidence: the verdicts are in docs/results.md"
    )
    png = out / "learning_curves.png"
    _plot(curves, floor, png, title=title)
    return Summary(_table(curves, floor), png, title)


def _iterations_done(folder: Path) -> int:
    runs = find_runs(folder)
    try:
        return len(read_scalar(runs[0], RETURN)[0]) if runs else 0
    except CollabError:
        return 0


def _curve(folder: Path) -> dict[str, np.ndarray]:
    run = find_runs(folder)[0]
    _, frames = read_scalar(run, "counters_total_frames")
    _, returns = read_scalar(run, RETURN)
    eval_iters, eval_returns = read_scalar(run, EVAL_RETURN)
    return {
        "frames": frames,
        "return": returns,
        "eval_frames": frames[np.minimum(eval_iters, len(frames) - 1)],
        "eval_return": eval_returns,
    }


def _table(curves: dict[str, dict[str, np.ndarray]], floor: float) -> str:
    lines = [
        "| policy | first-iteration return | final return (mean of last 3 iterations) "
        "| final evaluation return |",
        "| --- | ---: | ---: | ---: |",
        f"| random | {floor:.2f} | | |",
    ]
    for name, c in curves.items():
        lines.append(
            f"| {name} | {c['return'][0]:.2f} | {c['return'][-3:].mean():.2f} "
            f"| {c['eval_return'][-1]:.2f} |"
        )
    return "\n".join(lines)


def _plot(
    curves: dict[str, dict[str, np.ndarray]], floor: float, path: Path, *, title: str
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=150)
    for (name, c), colour in zip(curves.items(), ("tab:blue", "tab:orange"), strict=False):
        ax.plot(c["frames"], c["return"], color=colour, label=f"{name} (collection)")
        ax.plot(
            c["eval_frames"],
            c["eval_return"],
            "o--",
            color=colour,
            ms=4,
            lw=1,
            label=f"{name} (evaluation)",
        )
    ax.axhline(floor, color="grey", ls=":", label="random policy")
    ax.set_xlabel("frames")
    ax.set_ylabel("mean episode return")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
