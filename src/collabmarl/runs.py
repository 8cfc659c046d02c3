"""Reading what BenchMARL writes into a run folder (csv scalars, marl-eval json)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from collabmarl.errors import CollabError

__all__ = ["find_runs", "read_scalar"]


def find_runs(folder: str | Path) -> list[Path]:
    """Run folders under ``folder``: those holding a BenchMARL ``config.pkl``, sorted."""
    return sorted(p.parent for p in Path(folder).rglob("config.pkl"))


def read_scalar(run: str | Path, name: str) -> tuple[np.ndarray, np.ndarray]:
    """``(iterations, values)`` of one csv scalar, e.g. ``collection_reward_episode_reward_mean``.

    BenchMARL's csv logger writes ``RUN/RUN_NAME/scalars/<name>.csv`` with rows ``step,value``.
    A file that exists but is still empty (a run that just started) gives empty arrays.
    """
    run = Path(run)
    path = run / run.name / "scalars" / f"{name}.csv"
    if not path.is_file():
        raise CollabError(f"run {run} has no scalar {name!r} (looked for {path}).")
    text = path.read_text().strip()
    if not text:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    rows = np.loadtxt(text.splitlines(), delimiter=",", ndmin=2)
    return rows[:, 0].astype(np.int64), rows[:, 1]
