"""Reading what BenchMARL writes into a run folder (csv scalars, marl-eval json), and writing
JSON beside it atomically."""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from collabmarl.errors import CollabError

__all__ = [
    "RUN_CONFIG",
    "add_trust_pickles",
    "atomic_write_json",
    "check_writable",
    "checkpoints",
    "find_runs",
    "read_scalar",
]

RUN_CONFIG = "collab_config.yaml"
"""The composed config that ``collab train`` writes into every run folder: plain YAML, read with
``yaml.safe_load``, from which a run is rebuilt without reading BenchMARL's pickles."""


def add_trust_pickles(parser: argparse.ArgumentParser) -> None:
    """The ``--trust-pickles`` flag of every command that loads a run's policy."""
    parser.add_argument(
        "--trust-pickles",
        action="store_true",
        help="also load runs made by plain BenchMARL, whose only config is config.pkl, and "
        "their checkpoints as full pickles: only for runs from someone you trust, since a "
        "pickle can run any code",
    )


def checkpoints(run: str | Path) -> list[Path]:
    """A run's ``checkpoints/checkpoint_<frames>.pt`` files, newest (most frames) first.

    >>> checkpoints("no/such/run")
    []
    """
    found = []
    for path in (Path(run) / "checkpoints").glob("checkpoint_*.pt"):
        frames = path.stem.removeprefix("checkpoint_")
        if frames.isdigit():
            found.append((int(frames), path))
    return [path for _, path in sorted(found, reverse=True)]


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
    try:
        text = path.read_bytes().decode("utf-8").strip()
    except UnicodeDecodeError as err:
        raise CollabError(f"scalar file {path} is not UTF-8 text ({err}).") from None
    if not text:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    try:
        rows = np.loadtxt(text.splitlines(), delimiter=",", ndmin=2)
    except ValueError as err:
        raise CollabError(
            f"scalar file {path} is not rows of step,value numbers ({err})."
        ) from None
    if rows.shape[1] != 2:
        raise CollabError(
            f"scalar file {path} has {rows.shape[1]} column(s) per row; it needs step,value."
        )
    steps = rows[:, 0]
    bad = ~(np.isfinite(steps) & (steps >= 0) & (steps < 2**53) & (steps == np.round(steps)))
    if bad.any():
        raise CollabError(
            f"scalar file {path}: step {steps[bad][0]!r} in row {int(np.argmax(bad)) + 1} is "
            "not a whole number >= 0."
        )
    return steps.astype(np.int64), rows[:, 1]


def check_writable(path: str | Path, what: str) -> Path:
    """Check, before any work starts, that folder ``path`` can be written or created.

    Creates nothing: it probes the nearest existing folder with an unnamed temporary file.
    Raises CollabError naming ``what`` (e.g. ``--out``) and the folder; returns ``Path(path)``.
    """
    path = Path(path)
    probe = path
    try:
        if "\0" in str(path):
            raise ValueError("embedded null byte")
        while not probe.exists() and probe.parent != probe:
            probe = probe.parent
    except (OSError, ValueError) as err:
        raise CollabError(f"{what} {str(path)!r} is not a usable path ({err}).") from None
    if not probe.is_dir():
        raise CollabError(
            f"{what} {path} cannot be written: {probe} is a file, not a folder; choose another "
            "folder."
        )
    try:
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as err:
        raise CollabError(
            f"{what} {path} cannot be written ({err.strerror or err} in {probe}); choose a "
            "folder you can write to."
        ) from None
    return path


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
