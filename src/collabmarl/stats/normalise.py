"""Per-task normalisation of returns: min-max over the report (``marl-eval``, ``minmax``) or
``fixed`` bounds.

marl-eval scales each task by the least and the greatest value of its metric over every
algorithm, run, evaluation step and episode in the data (``marl-eval``), so adding an algorithm
rescales the others (``docs/paper-notes.md`` §11). ``minmax`` spans the runs' final scores and
evaluation means instead, the rule of the reports drawn before ``marl-eval`` existed. ``fixed``
bounds from a YAML file, e.g. a random policy as 0 and a reference return as 1, do not move.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import yaml

from collabmarl.errors import CollabError

__all__ = ["DEFAULT_MODE", "MODES", "Normalisation", "marl_eval_bounds", "minmax_bounds",
           "read_bounds"]  # fmt: skip

MODES = ("marl-eval", "minmax", "fixed")
"""``marl-eval``: :func:`marl_eval_bounds`; ``minmax``: :func:`minmax_bounds`; ``fixed``:
:func:`read_bounds`."""
DEFAULT_MODE = "marl-eval"


@dataclass(frozen=True)
class Normalisation:
    """Per-task bounds: return ``r`` on task ``t`` becomes ``(r - low[t]) / (high[t] - low[t])``."""

    mode: str
    """One of :data:`MODES`."""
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


def marl_eval_bounds(ranges: pd.DataFrame) -> Normalisation:
    r"""marl-eval's min-max: per task :math:`t`, the least and the greatest value of every
    episode of every run in the report, ``ranges`` holding each run's (``task, low, high``,
    :attr:`~collabmarl.report.loading.Results.ranges`).

    .. math:: \mathrm{low}_t = \min_{r \in t} \min_e x_{r,e}, \quad
              \mathrm{high}_t = \max_{r \in t} \max_e x_{r,e}

    where :math:`x_{r,e}` runs over every value of run :math:`r`'s ``return`` lists, as
    marl-eval's ``data_process_pipeline`` finds its ``global_min`` and ``global_max`` per task
    (Gorsane et al., NeurIPS 2022, arXiv:2209.10485). Since the bounds are the same for every
    value of a task, the mean of the normalised values of a list (marl-eval's
    ``mean_norm_return``) is the normalised mean of the list. A task whose values are all equal
    gets the range ``(v - 0.5, v + 0.5)``, where marl-eval adds ``1e-6`` to every denominator.

    >>> ranges = pd.DataFrame({"task": ["a", "a", "b"], "low": [0.0, -2.0, 5.0],
    ...                        "high": [9.0, 3.0, 5.0]})
    >>> marl_eval_bounds(ranges).bounds
    {'a': (-2.0, 9.0), 'b': (4.5, 5.5)}
    """
    bounds: dict[str, tuple[float, float]] = {}
    for task, group in ranges.groupby("task", sort=True):
        bounds[str(task)] = _spread(float(group["low"].min()), float(group["high"].max()))
    return Normalisation("marl-eval", bounds, "per task over every episode of every run in the "
                         "report, as marl-eval normalises")  # fmt: skip


def minmax_bounds(runs: pd.DataFrame, curves: pd.DataFrame) -> Normalisation:
    """Min-max per task over the final scores and evaluation-step means of every run in the
    report: not marl-eval's rule (:func:`marl_eval_bounds` is), whose range spans single
    episodes, but the one the reports drawn before it used, kept so they redraw as they were.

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
        bounds[str(task)] = _spread(float(group["return"].min()), float(group["return"].max()))
    return Normalisation("minmax", bounds, "per task over every run and evaluation in the report")


def _spread(low: float, high: float) -> tuple[float, float]:
    """``(low, high)``, or ``(v - 0.5, v + 0.5)`` when both are ``v``."""
    return (low, high) if high > low else (low - 0.5, high + 0.5)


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
