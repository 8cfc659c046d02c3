"""Percentile-bootstrap CIs for two statistics that rliable does not have: the paper's headline
gain (its best labeled variant against its strongest baseline) and a correlation across runs.

Both resample seeds (runs) with replacement, within each cell for the gain and as pairs for the
correlation, and take the percentile interval of the resampled statistic, as rliable's
intervals do. Each statistic draws from its own generators (one per cell for the gain),
seeded by :func:`~collabmarl.stats.metrics.key_seed` ``(seed, name)``, so the same seed gives
the same interval and no global random state is touched.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.stats

from collabmarl.errors import CollabError
from collabmarl.stats.metrics import Estimate, check_settings, key_seed

__all__ = ["CORRELATIONS", "Gain", "correlation", "headline_gain", "percentile_interval"]

CORRELATIONS = ("pearson", "spearman")
"""The correlations :func:`correlation` knows."""


@dataclass(frozen=True)
class Gain:
    """The headline gain, per task and averaged over tasks (:func:`headline_gain`)."""

    overall: Estimate
    """The mean over :attr:`tasks` of the per-task gains."""
    per_task: dict[str, Estimate]
    best_treated: dict[str, str]
    """Per task, the treated algorithm with the highest mean (on all seeds)."""
    strongest_baseline: dict[str, str]
    """Per task, the baseline with the highest mean (on all seeds)."""

    @property
    def tasks(self) -> list[str]:
        """The tasks that have a treated algorithm and a baseline, in input order."""
        return list(self.per_task)


def percentile_interval(draws: np.ndarray, confidence: float) -> tuple[float, float]:
    """The ``confidence`` percentile interval of bootstrap ``draws`` (NaN draws left out).

    >>> percentile_interval(np.arange(101.0), 0.5)
    (25.0, 75.0)
    """
    finite = np.asarray(draws, dtype=float)
    finite = finite[~np.isnan(finite)]
    if finite.size == 0:
        return float("nan"), float("nan")
    tail = 100 * (1 - confidence) / 2
    low, high = np.percentile(finite, [tail, 100 - tail])
    return float(low), float(high)


def headline_gain(
    returns: Mapping[str, Mapping[str, Sequence[float] | np.ndarray]],
    treated: Sequence[str],
    baselines: Sequence[str],
    *,
    relative: bool,
    reps: int,
    seed: int,
    confidence: float = 0.95,
) -> Gain:
    r"""The best treated algorithm against the strongest baseline, per task, then averaged.

    With :math:`\bar R_{t,a}` the mean over seeds of algorithm ``a``'s final returns on task
    ``t``, :math:`C^*_t = \max_{c \in \text{treated}} \bar R_{t,c}` and
    :math:`B^*_t = \max_{b \in \text{baselines}} \bar R_{t,b}`:

    .. math::

        g_t = \frac{C^*_t - B^*_t}{|B^*_t|} \;(\texttt{relative}) \quad\text{or}\quad
        g_t = C^*_t - B^*_t, \qquad G = \frac{1}{T} \sum_t g_t

    over the :math:`T` tasks that have both. This is how ``docs/paper-notes.md`` §13 reads the
    paper's "outperforms the strongest baselines by 8.4% on average": the paper gives no
    formula. The CI resamples the seeds of every (task, algorithm) cell independently (a
    stratified bootstrap) and recomputes the maxima in each draw, so the choice of the best
    algorithm is part of the uncertainty. Each cell draws from its own generator, keyed by task
    and algorithm, so adding runs to one cell, or a new task, leaves every other cell's draws
    (and each untouched task's interval) as they were. A relative gain with :math:`B^*_t = 0` is
    undefined (NaN, and left out of the interval).

    Args:
        returns: ``task -> algorithm -> final returns`` (one per seed).
        treated: the labeled algorithms, e.g. ``["c-mappo", "c-qmix"]``.
        baselines: the algorithms they are compared with, e.g. ``["mappo", "qmix"]``.
        relative: divide by :math:`|B^*_t|` (a fraction; times 100 for percent).
        reps: bootstrap draws.
        seed: seed of the draws.
        confidence: CI coverage, in (0, 1).

    Raises:
        CollabError: if no task has both a treated algorithm and a baseline, or a cell is
            empty or not finite.

    >>> g = headline_gain({"t": {"c-x": [3.0, 5.0], "x": [2.0, 2.0]}}, ["c-x"], ["x"],
    ...                   relative=True, reps=100, seed=0)
    >>> g.overall.point, g.best_treated["t"], g.strongest_baseline["t"]
    (1.0, 'c-x', 'x')
    """
    check_settings(reps, confidence)
    overlap = set(treated) & set(baselines)
    if overlap:
        raise CollabError(f"{sorted(overlap)} are both treated and baseline; give each one role.")
    points, draws = {}, {}
    best, strongest = {}, {}
    for task, by_algorithm in returns.items():
        cells = {a: _cell(task, a, v) for a, v in by_algorithm.items()}
        ours = [a for a in treated if a in cells]
        theirs = [a for a in baselines if a in cells]
        if not ours or not theirs:
            continue
        means = {a: float(cells[a].mean()) for a in (*ours, *theirs)}
        best[task] = max(ours, key=means.__getitem__)
        strongest[task] = max(theirs, key=means.__getitem__)
        points[task] = _gain(np.array(means[best[task]]), np.array(means[strongest[task]]),
                             relative)  # fmt: skip
        resampled = {
            a: _resampled_means(cells[a], reps, _cell_rng(seed, task, a)) for a in (*ours, *theirs)
        }
        c_star = np.max([resampled[a] for a in ours], axis=0)
        b_star = np.max([resampled[a] for a in theirs], axis=0)
        draws[task] = _gain(c_star, b_star, relative)
    if not points:
        raise CollabError(
            f"no task has both a treated algorithm ({list(treated)}) and a baseline "
            f"({list(baselines)}); the headline gain needs both on the same task."
        )
    per_task = {t: Estimate(float(points[t]), *percentile_interval(draws[t], confidence))
                for t in points}  # fmt: skip
    overall = np.mean([draws[t] for t in points], axis=0)
    return Gain(
        overall=Estimate(
            float(np.mean([points[t] for t in points])), *percentile_interval(overall, confidence)
        ),
        per_task=per_task,
        best_treated=best,
        strongest_baseline=strongest,
    )


def correlation(
    x: Sequence[float] | np.ndarray,
    y: Sequence[float] | np.ndarray,
    *,
    method: str = "pearson",
    reps: int,
    seed: int,
    confidence: float = 0.95,
) -> Estimate:
    r"""Pearson's :math:`r` (or Spearman's :math:`\rho`, Pearson's :math:`r` of the ranks)
    between paired samples, with a percentile-bootstrap CI over pairs.

    .. math:: r = \frac{\sum_i (x_i - \bar x)(y_i - \bar y)}
                       {\sqrt{\sum_i (x_i - \bar x)^2 \sum_i (y_i - \bar y)^2}}

    The point estimate is scipy's (:func:`scipy.stats.pearsonr`, :func:`scipy.stats.spearmanr`).
    Each draw resamples the pairs with replacement; a draw whose x or y is constant has no
    correlation and is left out of the interval.

    Raises:
        CollabError: on an unknown method, unequal lengths, fewer than 3 pairs, values that are
            not finite, or a constant x or y.

    >>> correlation([1, 2, 3, 4], [2, 4, 6, 8.5], reps=200, seed=0).point > 0.99
    True
    """
    check_settings(reps, confidence)
    if method not in CORRELATIONS:
        raise CollabError(f"correlation method={method!r} is unknown; use one of {CORRELATIONS}.")
    xs, ys = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if xs.ndim != 1 or xs.shape != ys.shape:
        raise CollabError(
            f"correlation needs two 1-D samples of one length, got shapes {xs.shape} and "
            f"{ys.shape}."
        )
    if xs.size < 3:
        raise CollabError(f"correlation needs at least 3 pairs, got {xs.size}.")
    if not (np.all(np.isfinite(xs)) and np.all(np.isfinite(ys))):
        raise CollabError("correlation samples contain NaN or inf; drop those runs first.")
    if np.ptp(xs) == 0 or np.ptp(ys) == 0:
        raise CollabError("correlation is undefined: one sample is constant.")
    test = scipy.stats.pearsonr if method == "pearson" else scipy.stats.spearmanr
    point = float(test(xs, ys)[0])
    rng = np.random.default_rng(key_seed(seed, f"correlation/{method}"))
    idx = rng.integers(0, xs.size, size=(reps, xs.size))
    bx, by = xs[idx], ys[idx]
    if method == "spearman":
        bx, by = scipy.stats.rankdata(bx, axis=1), scipy.stats.rankdata(by, axis=1)
    return Estimate(point, *percentile_interval(_rowwise_pearson(bx, by), confidence))


def _cell(task: str, algorithm: str, values: Sequence[float] | np.ndarray) -> np.ndarray:
    cell = np.asarray(values, dtype=float)
    if cell.ndim != 1 or cell.size == 0 or not np.all(np.isfinite(cell)):
        raise CollabError(
            f"returns of {algorithm!r} on {task!r} must be a non-empty list of finite numbers, "
            f"one per seed; got {cell.tolist()!r}."
        )
    return cell


def _cell_rng(seed: int, task: str, algorithm: str) -> np.random.Generator:
    """The generator of one (task, algorithm) cell's resamples in :func:`headline_gain`."""
    return np.random.default_rng(key_seed(seed, f"headline_gain/{task}/{algorithm}"))


def _resampled_means(values: np.ndarray, reps: int, rng: np.random.Generator) -> np.ndarray:
    """The means of ``reps`` resamples of ``values`` with replacement, shape ``(reps,)``."""
    return values[rng.integers(0, values.size, size=(reps, values.size))].mean(axis=1)


def _gain(c_star: np.ndarray, b_star: np.ndarray, relative: bool) -> np.ndarray:
    diff = c_star - b_star
    if not relative:
        return diff
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(b_star != 0, diff / np.abs(b_star), np.nan)


def _rowwise_pearson(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Pearson's r of each row pair; NaN where a row is constant (tested on the values, since
    a mean of equal floats can round away from them)."""
    dx = x - x.mean(axis=1, keepdims=True)
    dy = y - y.mean(axis=1, keepdims=True)
    denom = np.sqrt((dx * dx).sum(axis=1) * (dy * dy).sum(axis=1))
    varies = (np.ptp(x, axis=1) > 0) & (np.ptp(y, axis=1) > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(varies, (dx * dy).sum(axis=1) / denom, np.nan)
