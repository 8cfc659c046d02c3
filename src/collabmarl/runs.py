"""Reading what BenchMARL writes into a run folder (csv scalars, marl-eval json), and writing
JSON beside it atomically."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from collabmarl.errors import CollabError

__all__ = ["find_runs", "read_scalar", "atomic_write_json"]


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


def atomic_write_json(path: str | Path, data: Any) -> None:
    """Write JSON to ``path`` through a temporary file and :func:`os.replace`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=1)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
