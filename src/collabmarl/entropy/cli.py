"""``collab entropy``: structural entropy over time for a rollout or a trajectory file.

Forms: ``collab entropy TRAJECTORY.npz|.csv --out DIR``, ``collab entropy --random --task
vmas/balance --out DIR`` and ``collab entropy RUN_DIR --out DIR`` (a ``collab train`` folder).
Outputs, written atomically: ``timeline.csv``, ``timeline.json`` (optionally
``timeline.parquet``), ``entropy.png`` and ``trajectory.npz`` (random rollouts).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from dataclasses import asdict
from pathlib import Path
from typing import Any

from collabmarl.entropy.figure import plot_timeline
from collabmarl.entropy.graphs import GraphConfig
from collabmarl.entropy.timeline import entropy_timeline, timeline_json, write_table
from collabmarl.entropy.trajectory import (
    Trajectory,
    load_trajectory,
    random_rollout,
    save_trajectory,
)
from collabmarl.errors import CollabError
from collabmarl.runs import add_trust_pickles, check_writable

__all__ = ["main", "build_parser", "parse_labels"]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``collab entropy``."""
    defaults = GraphConfig()
    p = argparse.ArgumentParser(
        prog="collab entropy",
        description="Structural entropy and communities over time (paper section 3.3, Fig. 5).",
    )
    p.add_argument("source", nargs="?", help="trajectory .npz/.csv, or a collab train run folder")
    p.add_argument("--random", action="store_true", help="roll out a uniform random policy")
    p.add_argument("--task", default="vmas/balance", help="VMAS task for --random (vmas/NAME)")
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
    add_trust_pickles(p)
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
    trajs, origin = _inputs(args, labels)
    table = entropy_timeline(
        trajs, graph=graph, labels=labels, progress=not args.no_progress and None
    )
    # A file name is plain text in the title: "$" would start matplotlib mathtext.
    title = f"{origin}: structural entropy".replace("$", r"\$")
    fig = plot_timeline(table, trajs[0], graph=graph, title=title)
    meta = {"source": origin, "graph": asdict(graph), "episodes": len(trajs),
            "frames": int(len(table)), "n_agents": trajs[0].n_agents}  # fmt: skip
    out: Path = args.out
    if out.exists() and not out.is_dir():
        raise CollabError(f"--out {out} exists and is not a folder")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".collab-entropy-", dir=out.parent))
    try:
        write_table(table, tmp, parquet=args.parquet)
        (tmp / "timeline.json").write_text(timeline_json(table, meta))
        fig.savefig(tmp / "entropy.png", dpi=120)
        if args.random:
            save_trajectory(tmp / "trajectory.npz", trajs[0])
        out.mkdir(exist_ok=True)
        for f in sorted(tmp.iterdir()):
            os.replace(f, out / f.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    _summary(table, origin, out)


def _inputs(args: argparse.Namespace, labels: list[int] | None) -> tuple[list[Trajectory], str]:
    if args.random:
        if args.source is not None:
            raise CollabError(f"give either --random or a source, not both (source={args.source})")
        extra = _task_config(args.task)
        if args.n_agents is not None:
            extra["n_agents"] = args.n_agents
        trajs = random_rollout(args.task, scenario=_our_scenario(args.task),
                               n_episodes=args.episodes, n_steps=args.steps,
                               seed=args.seed, labels=labels, **extra)  # fmt: skip
        return trajs, f"{args.task} (random policy)"
    if args.source is None:
        raise CollabError("nothing to read: pass a trajectory file, a run folder, or --random")
    src = Path(args.source)
    if src.is_dir() or src.suffix == ".pt":
        # A trained run: the CLI is the top layer, so it may reach up to the experiment side.
        from collabmarl.experiment.rollout import policy_rollout

        runs = policy_rollout(
            src,
            n_episodes=args.episodes,
            n_steps=args.steps,
            seed=args.seed,
            trust_pickles=args.trust_pickles,
        )
        return runs, f"{src.name} (trained policy)"
    return [load_trajectory(src, dt=args.dt)], src.name


def _our_scenario(task: str) -> Any:
    """collab-marl's own VMAS scenario object for ``vmas/drones`` and the like, else None."""
    from collabmarl.scenarios.registry import scenario_for

    return scenario_for(task.removeprefix("vmas/"))


def _task_config(task: str) -> dict[str, Any]:
    """BenchMARL's scenario settings for a task it knows (so agent counts match training)."""
    from benchmarl.environments import task_config_registry

    from collabmarl.scenarios.registry import register

    register()
    if task not in task_config_registry:
        return {}
    return dict(task_config_registry[task].get_from_yaml().config)


def parse_labels(text: str | None) -> list[int] | None:
    """``--labels 0,0,1,1`` as a list (None when the option is absent); shared by the CLIs.

    >>> parse_labels("0,0,1,1")
    [0, 0, 1, 1]
    """
    if text is None:
        return None
    try:
        return [int(v) for v in text.split(",")]
    except ValueError as exc:
        raise CollabError(f"--labels={text!r} must be comma-separated ints, e.g. 0,0,1,1") from exc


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
