"""Collect trajectories (a file, a trained run, or random actions) and write their structural
entropy timeline, its JSON summary and its figure, atomically."""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import asdict
from pathlib import Path

import pandas as pd

from collabmarl.analysis.figure import plot_timeline
from collabmarl.entropy.graphs import GraphConfig
from collabmarl.entropy.timeline import entropy_timeline, timeline_json, write_table
from collabmarl.entropy.trajectory import Trajectory, load_trajectory, save_trajectory
from collabmarl.errors import CollabError
from collabmarl.experiment.sources import policy_rollout, random_source
from collabmarl.rollout import record_rollout

__all__ = ["collect_trajectories", "write_entropy"]


def collect_trajectories(
    source: str | Path | None,
    *,
    random_task: str | None = None,
    n_agents: int | None = None,
    episodes: int = 1,
    steps: int = 100,
    seed: int = 0,
    dt: float | None = None,
    labels: list[int] | None = None,
    trust_run: bool = False,
) -> tuple[list[Trajectory], str]:
    """The trajectories to measure, and a name for where they come from.

    ``source`` is a trajectory file (``.npz``/``.csv``), a run folder or checkpoint (its
    trained policy, deterministic), or None with ``random_task`` (uniform random actions on
    that BenchMARL task, with its settings and ``n_agents`` if given).
    """
    if random_task is not None:
        if source is not None:
            raise CollabError(f"give either --random or a source, not both (source={source})")
        config = {} if n_agents is None else {"n_agents": n_agents}
        task = random_source(random_task, labels=labels, task_config=config)
        env = task.env(episodes, seed)
        try:
            trajs = record_rollout(env, n_steps=steps, seed=seed, labels=labels, task=random_task)
        finally:
            env.close()
        return trajs, f"{random_task} (random policy)"
    if source is None:
        raise CollabError("nothing to read: pass a trajectory file, a run folder, or --random")
    src = Path(source)
    if src.is_dir() or src.suffix == ".pt":
        runs = policy_rollout(
            src, n_episodes=episodes, n_steps=steps, seed=seed, trust_run=trust_run
        )
        return runs, f"{src.name} (trained policy)"
    return [load_trajectory(src, dt=dt)], src.name


def write_entropy(
    trajectories: list[Trajectory],
    origin: str,
    out: Path,
    *,
    graph: GraphConfig,
    labels: list[int] | None = None,
    parquet: bool = False,
    save_rollout: bool = False,
    progress: bool | None = None,
) -> pd.DataFrame:
    """Write ``timeline.csv`` (and ``.parquet``), ``timeline.json``, ``entropy.png`` and, with
    ``save_rollout``, the first trajectory as ``trajectory.npz`` into ``out``; return the
    timeline. Files appear all at once: they are written to a temporary folder beside ``out``
    and moved in, so a failure leaves no half-written output."""
    table = entropy_timeline(trajectories, graph=graph, labels=labels, progress=progress)
    # A file name is plain text in the title: "$" would start matplotlib mathtext.
    title = f"{origin}: structural entropy".replace("$", r"\$")
    fig = plot_timeline(table, trajectories[0], graph=graph, title=title)
    meta = {"source": origin, "graph": asdict(graph), "episodes": len(trajectories),
            "frames": int(len(table)), "n_agents": trajectories[0].n_agents}  # fmt: skip
    if out.exists() and not out.is_dir():
        raise CollabError(f"--out {out} exists and is not a folder")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".collab-entropy-", dir=out.parent))
    try:
        write_table(table, tmp, parquet=parquet)
        (tmp / "timeline.json").write_text(timeline_json(table, meta))
        fig.savefig(tmp / "entropy.png", dpi=120)
        if save_rollout:
            save_trajectory(tmp / "trajectory.npz", trajectories[0])
        out.mkdir(exist_ok=True)
        for f in sorted(tmp.iterdir()):
            os.replace(f, out / f.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return table
