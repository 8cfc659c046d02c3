"""rliable's stratified bootstrap, drawn as rliable draws it and computed many draws at a time.

rliable 1.2 (Agarwal et al., "Deep RL at the Edge of the Statistical Precipice", NeurIPS 2021,
arXiv:2108.13264) builds each interval with arch's ``conf_int``: a Python loop of ``reps``
draws, each resampling the runs of every task (``StratifiedBootstrap.update_indices``:
``np.random.choice(num_runs, scores.shape)`` from NumPy's global generator) and calling the
statistic on one resampled array. :func:`bootstrap_statistics` makes the same draws from the
same generator in the same order, but many at a time, and calls a *batched* statistic once
per chunk of draws; :func:`percentile_interval` takes arch's percentile interval of them.

**Why the numbers are the same.** The legacy generator's bounded integers are drawn one after
the other from the same stream (``randint`` by masked rejection, one 32-bit word at a time),
so one call for ``k`` draws gives the values of ``k`` calls in a row. A batched statistic
must give, for each draw, the float that the one-draw statistic gives on it: the same NumPy
reductions over the same axes of a C-contiguous array (a resampled array is one), so that
each sum is taken in the same order. The tests check every statistic of the report against
rliable's own loop, bit for bit, on many shapes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

__all__ = ["CHUNK_VALUES", "bootstrap_statistics", "percentile_interval"]

CHUNK_VALUES = 2**21
"""About how many resampled values one chunk of draws holds (16 MiB of float64): bounds the
memory of a bootstrap of many runs or many evaluation points."""

Batched = Callable[..., np.ndarray]
"""A statistic of one or more score arrays, each with a leading axis of draws
``(draws, num_runs, num_tasks, ...)``, returning ``(draws, k)``."""


def bootstrap_statistics(arrays: Sequence[np.ndarray], statistic: Batched, reps: int) -> np.ndarray:
    """``(reps, k)``: ``statistic`` of each of ``reps`` stratified resamples of ``arrays``.

    With one array, as ``rliable.library.StratifiedBootstrap`` resamples it: each draw picks,
    for every cell ``(task, ...)`` of ``scores (num_runs, num_tasks, ...)``, ``num_runs`` runs
    with replacement (``np.random.choice(num_runs, scores.shape)``). With several, as
    ``StratifiedIndependentBootstrap`` does: each array on its own, in order, within a draw.
    Draws come from NumPy's global generator, as rliable's do; seed it around the call
    (:func:`~collabmarl.stats.metrics.seeded_global_numpy`).
    """
    shapes = [a.shape for a in arrays]
    sizes = [math.prod(s) for s in shapes]
    chunk = max(1, CHUNK_VALUES // max(1, sum(sizes)))
    strata = [_strata(s) for s in shapes]
    parts = []
    for start in range(0, reps, chunk):
        count = min(chunk, reps - start)
        indices = _draw(shapes, sizes, count)
        resampled = [a[(i, *s)] for a, i, s in zip(arrays, indices, strata, strict=True)]
        parts.append(np.asarray(statistic(*resampled), dtype=float).reshape(count, -1))
    return np.concatenate(parts)


def percentile_interval(results: np.ndarray, confidence: float) -> np.ndarray:
    """``(2, k)``: arch's two-sided percentile interval of bootstrap ``results (reps, k)``,
    the lower and upper ``100 (1 - confidence) / 2`` percentiles of each column, as
    ``IIDBootstrap.conf_int(method="percentile")`` computes them (column by column).

    >>> percentile_interval(np.arange(101.0)[:, None], 0.5).ravel().tolist()
    [25.0, 75.0]
    """
    alpha = (1.0 - confidence) / 2
    q = [100 * p for p in np.array([alpha, 1.0 - alpha])]
    k = results.shape[1]
    lower, upper = np.zeros(k), np.zeros(k)
    for i in range(k):
        lower[i], upper[i] = np.percentile(results[:, i], q)
    return np.vstack((lower, upper))


def _strata(shape: tuple[int, ...]) -> list[np.ndarray]:
    """The fixed indices of every axis but the runs' (``np.ogrid``, as rliable builds them),
    which broadcast against a leading axis of draws."""
    return list(np.ogrid[tuple(slice(x) for x in (0, *shape[1:]))][1:])


def _draw(shapes: list[tuple[int, ...]], sizes: list[int], count: int) -> list[np.ndarray]:
    """The run indices of ``count`` draws, ``(count, *shape)`` per array, taken from the global
    generator in rliable's order: within a draw, each array's indices in turn."""
    runs = {s[0] for s in shapes}
    if len(runs) == 1:
        # one bound for all: the draws in a row are one call of count x sum(sizes) values
        flat = np.random.choice(shapes[0][0], (count, sum(sizes)), replace=True)  # noqa: NPY002
        bounds = np.cumsum([0, *sizes])
        return [
            flat[:, lo:hi].reshape(count, *shape)
            for lo, hi, shape in zip(bounds[:-1], bounds[1:], shapes, strict=True)
        ]
    # other bounds interleave within each draw: one call per array and draw, as rliable makes
    draws = [[np.random.choice(s[0], s, replace=True) for s in shapes] for _ in range(count)]  # noqa: NPY002
    return [np.stack([d[i] for d in draws]) for i in range(len(shapes))]
