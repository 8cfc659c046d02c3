"""``collab entropy``: structural entropy over time for a rollout or a trajectory file.

Forms: ``collab entropy TRAJECTORY.npz|.csv --out DIR``, ``collab entropy --random --task
vmas/balance --out DIR`` and ``collab entropy RUN_DIR --out DIR`` (a ``collab train`` folder).
Outputs, written atomically: ``timeline.csv``, ``timeline.json`` (optionally
``timeline.parquet``), ``entropy.png`` and ``trajectory.npz`` (random rollouts).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from collabmarl.analysis.entropy import collect_trajectories, write_entropy
from collabmarl.entropy.graphs import GraphConfig
from collabmarl.errors import CollabError
from collabmarl.labeling import parse_labels
from collabmarl.runs import add_trust_run, check_writable

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``collab entropy``."""
    defaults = GraphConfig()
    p = argparse.ArgumentParser(
        prog="collab entropy",
        description="Structural entropy and communities over time of a run's trained policy, a "
        "random policy or a trajectory file (paper section 3.3, Figure 5).",
    )
    p.add_argument("source", nargs="?", help="trajectory .npz/.csv, or a collab train run folder")
    p.add_argument("--random", action="store_true", help="roll out a uniform random policy")
    p.add_argument("--task", default="vmas/balance",
                   help="task for --random: vmas/*, pettingzoo/simple_*, magent/*")  # fmt: skip
    p.add_argument("--n-agents", type=int, default=None, help="scenario n_agents (--random)")
    p.add_argument("--episodes", type=int, default=1, help="episodes to roll out")
    p.add_argument("--steps", type=int, default=100, help="steps per episode")
    p.add_argument("--seed", type=int, default=0, help="seed of the env and the random policy")
    p.add_argument("--dt", type=float, default=None, help="time step, overriding the file's")
    p.add_argument("--labels", default=None, help="coalition label per agent, e.g. 0,0,1,1")
    p.add_argument("--kernel", choices=["gaussian", "inverse"], default=defaults.kernel)
    for name, text in (("alpha", "eq. 3.5 scale"), ("beta", "velocity weight"),
                       ("gamma", "acceleration weight"), ("eps", "eq. 3.6 epsilon")):  # fmt: skip
        p.add_argument(f"--{name}", type=float, default=getattr(defaults, name), help=text)
    p.add_argument("--tau", type=float, default=0.05, help="edge threshold, W > tau (0.05)")
    p.add_argument("--window", type=int, default=defaults.window, help="frames per window")
    p.add_argument("--reduce", choices=["mean", "sum"], default=defaults.reduce)
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.add_argument("--parquet", action="store_true", help="also write timeline.parquet")
    add_trust_run(p)
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    return p


def main(argv: list[str] | None = None) -> int:
    """Run ``collab entropy``; returns the exit status (2 on bad input, with a message)."""
    args = build_parser().parse_args(argv)
    try:
        _run(args)
    except CollabError as exc:
        print(f"collab entropy: error: {exc}", file=sys.stderr)
        return 2
    return 0


def _run(args: argparse.Namespace) -> None:
    check_writable(args.out, "--out")
    graph = GraphConfig(
        kernel=args.kernel, alpha=args.alpha, beta=args.beta, gamma=args.gamma, eps=args.eps,
        tau=args.tau, window=args.window, reduce=args.reduce,
    )  # fmt: skip
    labels = parse_labels(args.labels)
    trajectories, origin = collect_trajectories(
        args.source, random_task=args.task if args.random else None, n_agents=args.n_agents,
        episodes=args.episodes, steps=args.steps, seed=args.seed, dt=args.dt, labels=labels,
        trust_run=args.trust_run,
    )  # fmt: skip
    table = write_entropy(
        trajectories, origin, args.out, graph=graph, labels=labels, parquet=args.parquet,
        save_rollout=args.random, progress=not args.no_progress and None,
    )  # fmt: skip
    _summary(table, origin, args.out)


def _summary(table, origin: str, out: Path) -> None:  # type: ignore[no-untyped-def]
    first, last = table.iloc[0], table.iloc[-1]
    print(f"collab entropy: {origin}, {len(table)} frames, {int(first['n_agents'])} agents")
    for col in ("H1", "H2", "Hinf"):
        print(f"  {col:>4}: mean {table[col].mean():.3f} bits (first {first[col]:.3f}, "
              f"last {last[col]:.3f})")  # fmt: skip
    print(f"  communities: mean {table['n_communities'].mean():.2f} per frame")
    if table["nmi"].notna().any():
        print(f"  vs labels: NMI {table['nmi'].mean():.3f}, ARI {table['ari'].mean():.3f}")
    print(f"  wrote {out}/timeline.csv, timeline.json, entropy.png")


if __name__ == "__main__":
    raise SystemExit(main())
