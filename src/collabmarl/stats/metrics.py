"""Aggregate metrics with stratified-bootstrap CIs: thin, seeded wrappers over rliable.

The statistics are rliable's own (Agarwal et al., "Deep RL at the Edge of the Statistical
Precipice", NeurIPS 2021, arXiv:2108.13264): S1 median, S2 IQM, S3 mean and S4 optimality gap
of normalised scores, the probability of improvement, and performance profiles. This module
validates inputs, seeds the bootstrap and labels the output. Where rliable's statistic is slow
inside a bootstrap of 2,000 draws (a scipy call per draw, or ``np.vectorize``), it computes
the same number another way: the IQM (:func:`_iqm`), the probability of improvement
(:func:`_probability_of_improvement`) and the profiles (:func:`_score_distribution`). Each
statistic of the report also has a batched twin, which :mod:`~collabmarl.stats.stratified`
calls on many draws of rliable's own bootstrap at once instead of arch's loop of one call per
draw. The tests compare each with rliable's, bit for bit, and ``benchmarks/report_speed.py``
times them.

**Seeding.** rliable 1.2 accepts a ``random_state`` but draws its bootstrap indices from NumPy's
global generator (``np.random.choice`` in ``StratifiedBootstrap.update_indices``), so the
argument has no effect. Each call here therefore seeds the global generator with
:func:`key_seed` ``(seed, key)`` and restores its previous state afterwards
(:func:`seeded_global_numpy`), so the caller's global state is untouched and each algorithm's
CI does not depend on which other algorithms are in the report.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
from rliable import metrics

from collabmarl.errors import CollabError
from collabmarl.stats.stratified import Batched, bootstrap_statistics, percentile_interval

__all__ = [
    "METRICS",
    "Estimate",
    "aggregate_metrics",
    "check_settings",
    "interval_estimates",
    "iqm_difference",
    "key_seed",
    "mean_batched",
    "performance_profiles",
    "probability_of_improvement",
    "run_mean_batched",
    "sample_efficiency",
    "seeded_global_numpy",
]


def _iqm(scores: np.ndarray, axis: int | None = None) -> Any:
    """The interquartile (25%-trimmed) mean: ``scipy.stats.trim_mean(scores, 0.25, axis)``,
    which ``rliable.metrics.aggregate_iqm`` is, without scipy's per-call argument handling.

    The same ``np.partition`` leaves the kept values in the same order, so their mean is the
    same float.

    >>> float(_iqm(np.array([[4.0, 1.0], [3.0, 100.0]])))
    3.5
    """
    a = np.asarray(scores, dtype=float)
    if axis is None:
        a, axis = a.ravel(), 0
    low = int(0.25 * a.shape[axis])
    high = a.shape[axis] - low
    kept = [slice(None)] * a.ndim
    kept[axis] = slice(low, high)
    return np.mean(np.partition(a, (low, high - 1), axis)[tuple(kept)], axis=axis)


METRICS: dict[str, Callable[[np.ndarray], float]] = {
    "median": metrics.aggregate_median,
    "iqm": _iqm,
    "mean": metrics.aggregate_mean,
    "optimality_gap": metrics.aggregate_optimality_gap,
}
"""The paper's S1-S4, in order; all higher-is-better except the optimality gap."""


def _metrics_batched(draws: np.ndarray) -> np.ndarray:
    """:data:`METRICS` of each of ``draws (n, num_runs, num_tasks)``, ``(n, 4)``: per draw the
    same reductions over the same axes as rliable's functions, so the same floats."""
    n = draws.shape[0]
    task_means = np.mean(draws, axis=1)
    flat = draws.reshape(n, -1)
    return np.stack(
        [
            np.median(task_means, axis=1),
            _iqm(flat, axis=1),
            np.mean(task_means, axis=1),
            1 - np.mean(np.minimum(flat, 1), axis=1),
        ],
        axis=1,
    )


def mean_batched(draws: np.ndarray) -> np.ndarray:
    """``draws.mean()`` of each draw of ``draws (n, ...)``, as ``(n, 1)``: the batched twin of
    ``lambda s: np.array([s.mean()])``."""
    return np.mean(draws.reshape(draws.shape[0], -1), axis=1)[:, None]


def run_mean_batched(draws: np.ndarray) -> np.ndarray:
    """``draws.mean(axis=0)`` of each draw of ``draws (n, num_runs, k)``, ``(n, k)``."""
    return np.mean(draws, axis=1)


Tick = Callable[[], object]


@dataclass(frozen=True)
class Estimate:
    """A point estimate and its confidence interval."""

    point: float
    low: float
    high: float

    def as_dict(self) -> dict[str, float]:
        return {"point": self.point, "ci_low": self.low, "ci_high": self.high}


@contextmanager
def seeded_global_numpy(seed: int) -> Iterator[None]:
    """Seed NumPy's global generator inside the block and restore its old state after.

    >>> np.random.seed(1); before = np.random.random()
    >>> np.random.seed(1)
    >>> with seeded_global_numpy(7):
    ...     _ = np.random.random()
    >>> np.random.random() == before
    True
    """
    # Legacy global API on purpose: it is the generator rliable 1.2 draws from.
    state = np.random.get_state()  # noqa: NPY002
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


def key_seed(seed: int, key: str) -> int:
    """The bootstrap seed of one entry (an algorithm, a pair), derived from the report's seed.

    >>> key_seed(0, "mappo") == key_seed(0, "mappo") != key_seed(1, "mappo")
    True
    """
    state = np.random.SeedSequence([seed, zlib.crc32(key.encode())]).generate_state(1)
    return int(state[0])


def interval_estimates(
    score_dict: Mapping[str, np.ndarray | Sequence[np.ndarray]],
    func: Callable[..., np.ndarray],
    *,
    reps: int,
    seed: int,
    confidence: float = 0.95,
    tick: Tick | None = None,
    batched: Batched | None = None,
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``rly.get_interval_estimates`` per key, seeded by :func:`key_seed` ``(seed, key)``.

    Args:
        score_dict: ``key -> scores (num_runs, num_tasks, ...)``, or a list of such arrays for
            multi-array metrics (rliable's independent stratified bootstrap).
        func: aggregate returning a 1-D array, as rliable expects.
        reps: bootstrap replications.
        seed: the report's seed.
        confidence: CI coverage, in (0, 1).
        tick: called after each key (a progress bar).
        batched: ``func`` over a leading axis of draws (:data:`~collabmarl.stats.stratified.
            Batched`), giving each draw's floats as ``func`` does; with it, the same draws are
            computed many at a time (:func:`~collabmarl.stats.stratified.bootstrap_statistics`)
            instead of in rliable's loop, for the same numbers.

    Returns:
        ``key -> (point (k,), interval (2, k))``, rows of ``interval`` being lower and upper.
    """
    check_settings(reps, confidence)
    out = {}
    for key, scores in score_dict.items():
        arrays = [scores] if isinstance(scores, np.ndarray) else list(scores)
        for array in arrays:
            _check_scores(key, array)
        with seeded_global_numpy(key_seed(seed, key)):
            if batched is None:
                from rliable import library as rly  # arch, statsmodels: import on first use

                points, intervals = rly.get_interval_estimates(
                    {key: scores}, func, reps=reps, confidence_interval_size=confidence
                )
                point, interval = points[key], intervals[key]
            else:
                point = func(*arrays)
                draws = bootstrap_statistics(arrays, batched, reps)
                interval = percentile_interval(draws, confidence)
        out[key] = (np.atleast_1d(point), np.asarray(interval).reshape(2, -1))
        if tick is not None:
            tick()
    return out


def aggregate_metrics(
    score_dict: Mapping[str, np.ndarray],
    *,
    reps: int,
    seed: int,
    confidence: float = 0.95,
    tick: Tick | None = None,
) -> dict[str, dict[str, Estimate]]:
    """S1-S4 (:data:`METRICS`) of normalised ``scores (num_runs, num_tasks)`` per key.

    >>> scores = {"x": np.array([[0.1, 0.9], [0.3, 0.5], [0.2, 0.7]])}
    >>> est = aggregate_metrics(scores, reps=100, seed=0)["x"]
    >>> round(est["mean"].point, 3), est["mean"].low <= est["mean"].point <= est["mean"].high
    (0.45, True)
    """

    def func(scores: np.ndarray) -> np.ndarray:
        return np.array([f(scores) for f in METRICS.values()])

    raw = interval_estimates(
        score_dict, func, reps=reps, seed=seed, confidence=confidence, tick=tick,
        batched=_metrics_batched,
    )  # fmt: skip
    return {
        key: {
            name: Estimate(float(point[i]), float(interval[0, i]), float(interval[1, i]))
            for i, name in enumerate(METRICS)
        }
        for key, (point, interval) in raw.items()
    }


def probability_of_improvement(
    pairs: Mapping[str, tuple[np.ndarray, np.ndarray]],
    *,
    reps: int,
    seed: int,
    confidence: float = 0.95,
    tick: Tick | None = None,
) -> dict[str, Estimate]:
    """P(X > Y) averaged over tasks, for ``key -> (scores_x, scores_y)``, each
    ``(num_runs, num_tasks)`` (rliable's ``probability_of_improvement``, Mann-Whitney U, as
    :func:`_probability_of_improvement` computes it)."""
    return _pair_estimates(
        pairs, _probability_of_improvement, _probability_of_improvement_batched, reps=reps,
        seed=seed, confidence=confidence, tick=tick,
    )  # fmt: skip


def iqm_difference(
    pairs: Mapping[str, tuple[np.ndarray, np.ndarray]],
    *,
    reps: int,
    seed: int,
    confidence: float = 0.95,
    tick: Tick | None = None,
) -> dict[str, Estimate]:
    r"""IQM(X) - IQM(Y) of normalised scores, for ``key -> (scores_x, scores_y)``, each
    ``(num_runs, num_tasks)``.

    Each IQM pools its runs and tasks, as rliable's ``aggregate_iqm`` does (Agarwal et al.,
    *Deep RL at the Edge of the Statistical Precipice*, NeurIPS 2021, the paper of rliable):
    :math:`\Delta = \mathrm{IQM}(X) - \mathrm{IQM}(Y)`. The interval resamples X's and Y's runs
    independently, within each task (rliable's stratified bootstrap of two score matrices, as
    :func:`probability_of_improvement` does), so it needs no pairing of seeds.

    >>> x, y = np.array([[0.6], [0.8], [0.7]]), np.array([[0.5], [0.4], [0.6]])
    >>> d = iqm_difference({"x > y": (x, y)}, reps=200, seed=0)["x > y"]
    >>> round(d.point, 3), d.low <= d.point <= d.high
    (0.2, True)
    """
    return _pair_estimates(
        pairs, lambda x, y: _iqm(x) - _iqm(y), _iqm_difference_batched, reps=reps, seed=seed,
        confidence=confidence, tick=tick,
    )  # fmt: skip


def _iqm_difference_batched(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``_iqm(x) - _iqm(y)`` of each draw of ``x (n, ...)`` and ``y (n, ...)``."""
    n = x.shape[0]
    return _iqm(x.reshape(n, -1), axis=1) - _iqm(y.reshape(n, -1), axis=1)


def _pair_estimates(
    pairs: Mapping[str, tuple[np.ndarray, np.ndarray]],
    statistic: Callable[[np.ndarray, np.ndarray], float],
    batched: Batched,
    **boot: Any,
) -> dict[str, Estimate]:
    """``statistic(scores_x, scores_y)`` per key of ``pairs``, with its interval from
    rliable's independent stratified bootstrap of the two score matrices
    (:func:`interval_estimates`, with ``statistic``'s ``batched`` twin; ``boot``: its reps,
    seed, confidence and tick)."""
    raw = interval_estimates(
        {k: [x, y] for k, (x, y) in pairs.items()},
        lambda x, y: np.array([statistic(x, y)]),
        batched=batched,
        **boot,
    )
    return {
        k: Estimate(float(point[0]), float(interval[0, 0]), float(interval[1, 0]))
        for k, (point, interval) in raw.items()
    }


def _probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    r"""``rliable.metrics.probability_of_improvement`` without a scipy call per task.

    Per task, the Mann-Whitney statistic of X over Y is
    :math:`U = \#\{(i, j): x_i > y_j\} + \tfrac12 \#\{(i, j): x_i = y_j\}`, and
    :math:`P(X > Y) = U / (n_x n_y)`; rliable takes scipy's ``mannwhitneyu`` statistic, which
    is the same number (a multiple of 1/2, so exact in floats), and 0.5 for identical
    columns, which :math:`U` gives too. The result is the mean over tasks.

    >>> _probability_of_improvement(np.array([[1.0], [3.0]]), np.array([[2.0], [3.0]]))
    0.375
    """
    greater = (x[:, None, :] > y[None, :, :]).sum(axis=(0, 1))
    equal = (x[:, None, :] == y[None, :, :]).sum(axis=(0, 1))
    return float(np.mean((greater + 0.5 * equal) / (x.shape[0] * y.shape[0])))


def _probability_of_improvement_batched(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    r""":func:`_probability_of_improvement` of each draw of ``x (n, runs_x, tasks)`` and
    ``y (n, runs_y, tasks)``, ``(n,)``, counting without comparing every pair.

    Per task, every value is coded by its rank among the task's distinct values (equal values
    share a code, so codes compare as the values do); with ``h_y[c]`` the number of Y's values
    of code ``c`` in a draw, :math:`\#\{x_i > y_j\} = \sum_i \sum_{c < c(x_i)} h_y[c]` and
    :math:`\#\{x_i = y_j\} = \sum_i h_y[c(x_i)]`: the same whole numbers as the pairwise
    count, in :math:`O(n_x + n_y)` a draw instead of :math:`O(n_x n_y)`. The mean over tasks is
    then the same reduction per draw.
    """
    n, runs_x, tasks = x.shape
    greater = np.empty((n, tasks), dtype=np.int64)
    equal = np.empty((n, tasks), dtype=np.int64)
    for t in range(tasks):
        pooled = np.concatenate([x[:, :, t].ravel(), y[:, :, t].ravel()])
        _, codes = np.unique(pooled, return_inverse=True)
        k = int(codes.max()) + 1
        code_x = codes[: n * runs_x].reshape(n, runs_x)
        code_y = codes[n * runs_x :].reshape(n, -1)
        counts_y = np.bincount((code_y + k * np.arange(n)[:, None]).ravel(), minlength=n * k)
        counts_y = counts_y.reshape(n, k)
        below = np.cumsum(counts_y, axis=1) - counts_y
        greater[:, t] = np.take_along_axis(below, code_x, axis=1).sum(axis=1)
        equal[:, t] = np.take_along_axis(counts_y, code_x, axis=1).sum(axis=1)
    return np.mean((greater + 0.5 * equal) / (runs_x * y.shape[1]), axis=1)


def performance_profiles(
    score_dict: Mapping[str, np.ndarray],
    taus: np.ndarray,
    *,
    reps: int,
    seed: int,
    confidence: float = 0.95,
    tick: Tick | None = None,
) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Run-score distributions, ``key -> (fraction of runs with score > tau, low, high)``, each
    of shape ``taus.shape`` (``rly.create_performance_profile`` per key, seeded).

    rliable's own profile function evaluates ``mean(scores > tau)`` once per tau through
    ``np.vectorize``; :func:`_score_distribution` does all taus in one comparison. The counts
    are integers either way, so the fractions are the same floats (the tests compare them
    with rliable's default)."""
    raw = interval_estimates(
        score_dict, lambda s: _score_distribution(s, taus), reps=reps, seed=seed,
        confidence=confidence, tick=tick, batched=lambda d: _score_distribution_batched(d, taus),
    )  # fmt: skip
    return {k: (point, interval[0], interval[1]) for k, (point, interval) in raw.items()}


def _score_distribution(scores: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """The fraction of ``scores`` above each tau: ``rliable.library.score_distributions``.

    >>> _score_distribution(np.array([[0.1, 0.5], [0.9, 0.3]]), np.array([0.0, 0.4, 1.0]))
    array([1. , 0.5, 0. ])
    """
    above = np.asarray(scores)[..., None] > np.asarray(taus)
    return above.reshape(-1, above.shape[-1]).mean(axis=0)


def _score_distribution_batched(draws: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """:func:`_score_distribution` of each of ``draws (n, ...)``, ``(n, len(taus))``.

    For increasing ``taus``, a score exceeds ``tau_j`` exactly when ``j`` is below the number
    of taus under it (``searchsorted``): each draw's counts come from a histogram of those
    numbers, the same whole numbers as the comparison of every score with every tau, divided
    by the number of scores as the mean of that comparison divides them.
    """
    taus = np.asarray(taus)
    n = draws.shape[0]
    flat = draws.reshape(n, -1)
    if taus.ndim != 1 or not np.all(np.diff(taus) > 0):
        return (flat[..., None] > taus).mean(axis=1)
    below = np.searchsorted(taus, flat, side="left")  # taus under each score, 0..len(taus)
    width = len(taus) + 1
    counts = np.bincount((below + width * np.arange(n)[:, None]).ravel(), minlength=n * width)
    above = np.cumsum(counts.reshape(n, width)[:, ::-1], axis=1)[:, ::-1]  # scores over tau_j
    return above[:, 1:] / flat.shape[1]


def sample_efficiency(
    score_dict: Mapping[str, np.ndarray],
    *,
    reps: int,
    seed: int,
    confidence: float = 0.95,
    tick: Tick | None = None,
) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """IQM at each evaluation point of ``scores (num_runs, num_tasks, num_points)``, with CIs:
    ``key -> (iqm, low, high)``, each ``(num_points,)``.

    Each point's IQM is ``rliable.metrics.aggregate_iqm`` of that point's ``(runs, tasks)``
    slice; one vectorised :func:`_iqm` computes all points at once (the tests check equality
    with the per-point loop).
    """

    def func(scores: np.ndarray) -> np.ndarray:
        return np.asarray(_iqm(scores.reshape(-1, scores.shape[-1]), axis=0))

    def batched(draws: np.ndarray) -> np.ndarray:
        return np.asarray(_iqm(draws.reshape(draws.shape[0], -1, draws.shape[-1]), axis=1))

    raw = interval_estimates(
        score_dict, func, reps=reps, seed=seed, confidence=confidence, tick=tick,
        batched=batched,
    )  # fmt: skip
    return {k: (point, interval[0], interval[1]) for k, (point, interval) in raw.items()}


def check_settings(reps: int, confidence: float) -> None:
    """Raise :class:`~collabmarl.errors.CollabError` on a bad bootstrap setting."""
    if isinstance(reps, bool) or not isinstance(reps, int) or reps < 1:
        raise CollabError(f"reps={reps!r} must be a positive integer number of bootstrap draws.")
    if not 0 < confidence < 1:
        raise CollabError(
            f"confidence={confidence!r} must lie strictly between 0 and 1, e.g. 0.95."
        )


def _check_scores(key: str, scores: np.ndarray) -> None:
    if not isinstance(scores, np.ndarray) or scores.ndim < 2 or scores.shape[0] < 1:
        shape = getattr(scores, "shape", type(scores).__name__)
        raise CollabError(
            f"scores of {key!r} have shape {shape}; rliable needs an array of shape "
            "(num_runs >= 1, num_tasks, ...)."
        )
    if not np.all(np.isfinite(scores)):
        raise CollabError(f"scores of {key!r} contain NaN or inf; drop or fix those runs first.")
