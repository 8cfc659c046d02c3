"""Every batched statistic of the report, on rliable's draws made many at a time, gives the
bytes of rliable's own loop of one call per draw: the point and both ends of the interval."""

from __future__ import annotations

import numpy as np
import pytest

from collabmarl.stats import stratified
from collabmarl.stats.metrics import (
    METRICS,
    _iqm,
    _iqm_difference_batched,
    _metrics_batched,
    _probability_of_improvement,
    _probability_of_improvement_batched,
    _score_distribution,
    _score_distribution_batched,
    interval_estimates,
    mean_batched,
    run_mean_batched,
)

REPS = 100


def _same_as_rliable(scores, func, batched) -> None:
    """``interval_estimates`` through rliable's loop and through the batched draws agree bit
    for bit on every key."""
    theirs = interval_estimates(scores, func, reps=REPS, seed=3)
    ours = interval_estimates(scores, func, reps=REPS, seed=3, batched=batched)
    for key in scores:
        (p, ci), (q, cj) = theirs[key], ours[key]
        assert p.tobytes() == q.tobytes() and ci.tobytes() == cj.tobytes(), key


def _aggregates(s: np.ndarray) -> np.ndarray:
    return np.array([f(s) for f in METRICS.values()])


@pytest.mark.parametrize("runs", [1, 3, 8, 13])
@pytest.mark.parametrize("tasks", [1, 4, 9])
def test_aggregates_profiles_and_means_equal_rliables_loop(runs, tasks):
    rng = np.random.default_rng([runs, tasks])
    x = rng.normal(size=(runs, tasks))
    ties = rng.integers(0, 3, (runs, tasks)).astype(float)
    # a Fortran-ordered copy, as a pandas pivot can give, and values with ties
    _same_as_rliable({"a": x, "f": np.asfortranarray(x), "t": ties}, _aggregates, _metrics_batched)
    taus = np.linspace(-1, 1, 101)
    on_values = np.unique(np.round(x, 1))  # taus equal to scores: > is strict
    for t in (taus, on_values, np.array([0.5, 0.0, 0.0])):  # the last one not increasing
        _same_as_rliable(
            {"a": np.round(x, 1)},
            lambda s, t=t: _score_distribution(s, t),
            lambda d, t=t: _score_distribution_batched(d, t),
        )
    _same_as_rliable({"a": x[:, :1]}, lambda s: np.array([s.mean()]), mean_batched)
    _same_as_rliable({"a": rng.uniform(size=(runs, 4))}, lambda s: s.mean(axis=0), run_mean_batched)


@pytest.mark.parametrize("frames", [1, 7, 40])
def test_learning_curves_equal_rliables_loop(frames):
    rng = np.random.default_rng(frames)
    for runs, tasks in ((3, 1), (9, 4)):
        _same_as_rliable(
            {"a": rng.normal(size=(runs, tasks, frames))},
            lambda s: np.asarray(_iqm(s.reshape(-1, s.shape[-1]), axis=0)),
            lambda d: np.asarray(_iqm(d.reshape(d.shape[0], -1, d.shape[-1]), axis=1)),
        )


@pytest.mark.parametrize(("runs_x", "runs_y", "tasks"), [(3, 3, 4), (5, 2, 3), (1, 1, 1),
                                                        (60, 41, 2)])  # fmt: skip
def test_pairs_equal_rliables_loop_whether_or_not_the_run_counts_match(runs_x, runs_y, tasks):
    """Equal run counts draw in one call, others per draw in rliable's order; ties (rounded
    scores) count half in the probability of improvement."""
    rng = np.random.default_rng([runs_x, runs_y])
    x = np.round(rng.normal(size=(runs_x, tasks)), 1)
    y = np.round(rng.normal(0.2, 1, size=(runs_y, tasks)), 1)
    pairs = {"x > y": [x, y]}
    _same_as_rliable(
        pairs, lambda a, b: np.array([_probability_of_improvement(a, b)]),
        _probability_of_improvement_batched,
    )  # fmt: skip
    _same_as_rliable(pairs, lambda a, b: np.array([_iqm(a) - _iqm(b)]), _iqm_difference_batched)


def test_draws_in_many_chunks_are_the_draws_in_one(monkeypatch):
    """A bootstrap too big for one chunk draws chunk after chunk from the same stream."""
    x = np.random.default_rng(0).normal(size=(5, 3))
    monkeypatch.setattr(stratified, "CHUNK_VALUES", 40)  # 2 draws a chunk
    _same_as_rliable({"a": x}, _aggregates, _metrics_batched)
    _same_as_rliable({"p": [x, x[:4] + 0.1]}, lambda a, b: np.array([_iqm(a) - _iqm(b)]),
                     _iqm_difference_batched)  # fmt: skip


def test_the_global_generator_is_left_as_it_was():
    np.random.seed(9)  # noqa: NPY002
    expected = np.random.random()  # noqa: NPY002
    np.random.seed(9)  # noqa: NPY002
    interval_estimates({"a": np.ones((3, 2))}, _aggregates, reps=10, seed=0,
                       batched=_metrics_batched)  # fmt: skip
    assert np.random.random() == expected  # noqa: NPY002
