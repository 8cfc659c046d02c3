"""Per-task normalisation of returns: ``minmax`` over the report (marl-eval) or ``fixed`` bounds.

marl-eval scales each task by the min and max return over every algorithm and run in the
report, so adding an algorithm rescales the others (``docs/paper-notes.md`` §11). ``fixed``
bounds from a YAML file, e.g. a random policy as 0 and a reference return as 1, do not move.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import yaml

from collabmarl.errors import CollabError

__all__ = ["MODES", "Normalisation", "minmax_bounds", "read_bounds"]

MODES = ("minmax", "fixed")


@dataclass(frozen=True)
class Normalisation:
    """Per-task bounds: return ``r`` on task ``t`` becomes ``(r - low[t]) / (high[t] - low[t])``."""

    mode: str
    """``minmax`` or ``fixed``."""
    bounds: dict[str, tuple[float, float]]
    """``task -> (low, high)``, with ``high > low``."""
    source: str
    """Where the bounds came from, in words (stated in the report)."""

    def apply(self, task: str, values: pd.Series | float) -> pd.Series | float:
        """Normalise ``values`` of ``task``.

        >>> Normalisation("fixed", {"balance": (-10.0, 30.0)}, "test").apply("balance", 10.0)
        0.5
        """
        if task not in self.bounds:
            raise CollabError(
                f"normalisation has no bounds for task {task!r}; the bounds cover "
                f"{sorted(self.bounds)}. Add {task}: {{low: ..., high: ...}} to the bounds file."
            )
        low, high = self.bounds[task]
        return (values - low) / (high - low)

    def describe(self) -> str:
        """One line for the report, e.g. ``minmax per task over every run in the report``."""
        parts = ", ".join(
            f"{t} [{lo:.4g}, {hi:.4g}]" for t, (lo, hi) in sorted(self.bounds.items())
        )
        return f"{self.mode} ({self.source}): {parts}"


def minmax_bounds(runs: pd.DataFrame, curves: pd.DataFrame) -> Normalisation:
    """marl-eval's min-max: per task, the min and max over every final score and every
    evaluation-step mean of every run in the report.

    A task whose returns are all equal gets the range ``(v - 0.5, v + 0.5)``, so its scores are
    0.5 rather than a division by zero.

    >>> runs = pd.DataFrame({"task": ["a", "a"], "return": [1.0, 3.0]})
    >>> curves = pd.DataFrame({"task": ["a"], "return": [-1.0]})
    >>> minmax_bounds(runs, curves).bounds
    {'a': (-1.0, 3.0)}
    """
    values = pd.concat([runs[["task", "return"]], curves[["task", "return"]]])
    bounds: dict[str, tuple[float, float]] = {}
    for task, group in values.groupby("task", sort=True):
        low, high = float(group["return"].min()), float(group["return"].max())
        if not high > low:
            low, high = low - 0.5, high + 0.5
        bounds[str(task)] = (low, high)
    return Normalisation("minmax", bounds, "per task over every run and evaluation in the report")


def read_bounds(path: str | Path, tasks: list[str]) -> Normalisation:
    """``fixed`` bounds from a YAML file mapping each task to ``{low: L, high: H}`` or ``[L, H]``.

    Raises:
        CollabError: if the file is missing or malformed, a task of the report has no bounds,
            or a task has ``high <= low``.
    """
    path = Path(path)
    if not path.is_file():
        raise CollabError(
            f"--bounds {str(path)!r} does not exist; give a YAML file of task bounds."
        )
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise CollabError(f"--bounds {str(path)!r} is not valid YAML: {err}") from None
    if not isinstance(data, dict):
        raise CollabError(
            f"--bounds {str(path)!r} must map each task to {{low: L, high: H}}, e.g. "
            "'balance: {low: -6.5, high: 60}'."
        )
    bounds: dict[str, tuple[float, float]] = {}
    for task, spec in data.items():
        if isinstance(spec, dict) and set(spec) == {"low", "high"}:
            low, high = spec["low"], spec["high"]
        elif isinstance(spec, list | tuple) and len(spec) == 2:
            low, high = spec
        else:
            raise CollabError(
                f"--bounds task {task!r} has {spec!r}; give {{low: L, high: H}} or [L, H]."
            )
        try:
            low, high = float(low), float(high)
        except (TypeError, ValueError):
            raise CollabError(
                f"--bounds task {task!r} has non-numeric bounds {spec!r}; give numbers."
            ) from None
        if not (math.isfinite(low) and math.isfinite(high) and high > low):
            raise CollabError(
                f"--bounds task {task!r} has low={low} and high={high}; high must exceed low."
            )
        bounds[str(task)] = (low, high)
    missing = sorted(set(tasks) - set(bounds))
    if missing:
        raise CollabError(
            f"--bounds {str(path)!r} has no bounds for task(s) {missing}; add e.g. "
            f"'{missing[0]}: {{low: L, high: H}}'."
        )
    return Normalisation("fixed", bounds, f"bounds from {path.name}")
