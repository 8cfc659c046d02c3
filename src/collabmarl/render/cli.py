"""``collab render``: behaviour videos of a run, a random policy, or several side by side.

Forms::

    collab render RUN_DIR --out DIR                 # a trained run (folder or checkpoint)
    collab render --random --task vmas/balance --out DIR
    collab render --compare random RUN_MAPPO RUN_C_MAPPO --out DIR   # Figure 1 of the paper

Single sources write ``render.gif``, ``render.mp4``, ``still.png``, ``trajectory.npz`` and
``render.json``; ``--compare`` writes ``compare.gif``, ``compare.mp4``, ``compare.png`` and
``compare.json``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from collabmarl.errors import CollabError
from collabmarl.labeling import parse_labels
from collabmarl.runs import add_trust_run, check_writable

__all__ = ["build_parser", "main", "render"]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``collab render``."""
    p = argparse.ArgumentParser(
        prog="collab render",
        description="GIF and MP4 of agents coloured by coalition label, with trails, the return "
        "so far and optional structural-entropy communities (paper Figure 1).",
    )
    p.add_argument("source", nargs="?", help="a collab train run folder or checkpoint")
    p.add_argument("--random", action="store_true", help="uniform random actions on --task")
    p.add_argument("--task", default=None, help="task for --random, e.g. vmas/balance")
    p.add_argument("--compare", nargs="+", metavar="SRC", default=None,
                   help="2-4 sources side by side: run folders, or 'random'")  # fmt: skip
    p.add_argument("--titles", default=None, help="comma-separated panel titles for --compare")
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.add_argument("--episodes", type=int, default=1, help="episodes (default 1)")
    p.add_argument("--steps", type=int, default=None, help="steps per episode (task max_steps)")
    p.add_argument("--seed", type=int, default=0, help="seed of initial states and random actions")
    p.add_argument("--fps", type=float, default=20.0, help="video frames per second")
    p.add_argument("--trail", type=int, default=12, help="trail length in frames (0: none)")
    p.add_argument("--size", type=int, default=420, help="longest side of a panel, pixels")
    p.add_argument("--communities", action="store_true", help="halos of entropy communities")
    p.add_argument("--labels", default=None, help="colours for --random, e.g. 0,0,1,1")
    add_trust_run(p)
    p.add_argument("--still", type=int, default=-1, help="--compare still frame step (-1: last)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Run ``collab render``; 0 on success, 2 with a message on bad input."""
    args = build_parser().parse_args(argv)
    try:
        paths = render(args)
    except CollabError as exc:
        print(f"collab render: error: {exc}", file=sys.stderr)
        return 2
    for kind, path in paths.items():
        print(f"  {kind:>10}: {path}")
    return 0


def render(args: argparse.Namespace) -> dict[str, Path]:
    """Build the sources and the config from parsed arguments, render, write; returns paths."""
    check_writable(args.out, "--out")
    import torch

    from collabmarl.experiment.sources import random_source, run_source
    from collabmarl.render.episodes import RenderConfig
    from collabmarl.render.output import render_sources, write_compare, write_single

    torch.set_num_threads(1)
    config = RenderConfig(
        episodes=args.episodes, steps=args.steps, seed=args.seed, fps=args.fps,
        trail=args.trail, communities=args.communities, size=args.size,
    )  # fmt: skip
    labels = parse_labels(args.labels)
    if args.compare is not None:
        if args.source is not None or args.random:
            raise CollabError("--compare takes its sources itself; drop the positional source "
                              "and --random, e.g. --compare random RUN_A RUN_B")  # fmt: skip
        if not 2 <= len(args.compare) <= 4:
            raise CollabError(f"--compare takes 2 to 4 sources, got {len(args.compare)}")
        titles = args.titles.split(",") if args.titles else [None] * len(args.compare)
        if len(titles) != len(args.compare):
            raise CollabError(f"--titles has {len(titles)} names for {len(args.compare)} sources")
        runs: dict[int, Any] = {
            i: run_source(s, title=titles[i], trust_run=args.trust_run, label_history=True)
            for i, s in enumerate(args.compare)
            if s != "random"
        }
        task_name = args.task or (next(iter(runs.values())).task_name if runs else None)
        if task_name is None:
            raise CollabError("--compare with only 'random' sources needs --task")
        # Random panels take a run's scenario config, so that one seed gives one initial state.
        task_config = next(iter(runs.values())).task.config if runs else None
        sources = [
            runs[i] if i in runs else random_source(task_name, labels=labels or (
                runs[min(runs)].labels.tolist() if runs and runs[min(runs)].labels is not None
                else None), task_config=task_config)
            for i in range(len(args.compare))
        ]  # fmt: skip
        for i, title in enumerate(titles):
            if title:
                sources[i].title = title
        return write_compare(render_sources(sources, config), args.out, config, still=args.still)
    if args.random:
        if args.source is not None:
            raise CollabError(f"give either --random or a run folder, not both ({args.source})")
        if args.task is None:
            raise CollabError("--random needs --task, e.g. --task vmas/balance")
        source = random_source(args.task, labels=labels)
    elif args.source is None:
        raise CollabError("nothing to render: pass a run folder, --random --task T, or --compare")
    else:
        if labels is not None:
            raise CollabError("--labels is for --random; a run is coloured by its own labels")
        source = run_source(args.source, trust_run=args.trust_run, label_history=True)
    (rendered,) = render_sources([source], config)
    return write_single(rendered, args.out, config)


if __name__ == "__main__":
    raise SystemExit(main())
