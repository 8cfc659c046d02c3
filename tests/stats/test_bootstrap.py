"""The headline gain and the correlation CI against brute force: every resample enumerated."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.stats

from collabmarl.errors import CollabError
from collabmarl.stats.bootstrap import correlation, headline_gain, percentile_interval

RETURNS = {
    "t1": {"c-x": [3.0, 5.0, 4.5], "c-y": [4.0, 6.5], "x": [2.0, 4.0, 2.5]},
    "t2": {"c-x": [-1.0, -3.0, -1.5], "x": [-2.0, -1.5, -2.5], "y": [-4.0, -3.0, -2.0]},
}
TREATED, BASELINES = ["c-x", "c-y"], ["x", "y"]


def _all_resample_means(values: list[float]) -> np.ndarray:
    """The mean of every ordered resample with replacement: the exact bootstrap distribution."""
    v = np.asarray(values)
    return np.array([v[list(i)].mean() for i in itertools.product(range(len(v)), repeat=len(v))])


def _exact_task_gains(cells: dict[str, list[float]], relative: bool) -> np.ndarray:
    """Every value of g_t over the product of the cells' resamples, equally likely."""
    ours = [a for a in TREATED if a in cells]
    theirs = [a for a in BASELINES if a in cells]
    grids = np.meshgrid(*[_all_resample_means(cells[a]) for a in (*ours, *theirs)], indexing="ij")
    c_star = np.max(grids[: len(ours)], axis=0).ravel()
    b_star = np.max(grids[len(ours) :], axis=0).ravel()
    return (c_star - b_star) / (np.abs(b_star) if relative else 1.0)


@pytest.mark.parametrize("relative", [True, False])
def test_headline_gain_point_and_interval_match_exhaustive_enumeration(relative):
    gain = headline_gain(RETURNS, TREATED, BASELINES, relative=relative, reps=200_000, seed=3)
    # t1: C* = c-y (5.25 > 4.17), B* = x (2.83); t2: C* = c-x (-1.83), B* = x (-2.0).
    assert gain.best_treated == {"t1": "c-y", "t2": "c-x"}
    assert gain.strongest_baseline == {"t1": "x", "t2": "x"}
    hand = {"t1": (5.25 - 17 / 6), "t2": (-11 / 6 + 2.0)}
    if relative:
        hand = {"t1": hand["t1"] / (17 / 6), "t2": hand["t2"] / 2.0}
    for task, value in hand.items():
        assert gain.per_task[task].point == pytest.approx(value)
    assert gain.overall.point == pytest.approx(np.mean(list(hand.values())))

    exact = {t: _exact_task_gains(cells, relative) for t, cells in RETURNS.items()}
    overall = (exact["t1"][:, None] + exact["t2"][None, :]).ravel() / 2
    for task, draws in [*exact.items(), ("overall", overall)]:
        estimate = gain.overall if task == "overall" else gain.per_task[task]
        low, high = np.percentile(draws, [2.5, 97.5])
        spread = draws.std()
        assert estimate.low == pytest.approx(low, abs=0.03 * spread), task
        assert estimate.high == pytest.approx(high, abs=0.03 * spread), task


def test_headline_gain_is_seeded_and_skips_tasks_without_both_roles():
    returns = {**RETURNS, "t3": {"x": [1.0, 2.0]}}
    a = headline_gain(returns, TREATED, BASELINES, relative=False, reps=500, seed=1)
    b = headline_gain(returns, TREATED, BASELINES, relative=False, reps=500, seed=1)
    c = headline_gain(returns, TREATED, BASELINES, relative=False, reps=500, seed=2)
    assert a == b and a.overall != c.overall
    assert a.tasks == ["t1", "t2"]


def test_headline_gain_of_a_task_does_not_move_when_other_tasks_grow():
    # A study committed in stages adds runs task by task: a finished task's interval must stay.
    before = headline_gain(RETURNS, TREATED, BASELINES, relative=True, reps=500, seed=0)
    grown = {
        "t0": {"c-x": [1.0, 2.0], "x": [1.5, 1.0]},  # a new task, sorted before the others
        "t1": RETURNS["t1"],
        "t2": {**RETURNS["t2"], "c-y": [-0.5, -2.0, -1.0]},  # a new algorithm on t2
    }
    after = headline_gain(grown, TREATED, BASELINES, relative=True, reps=500, seed=0)
    assert after.per_task["t1"] == before.per_task["t1"]
    assert after.per_task["t2"] != before.per_task["t2"]


def test_headline_gain_equal_seeds_give_a_point_interval():
    gain = headline_gain({"t": {"c-x": [2.0, 2.0], "x": [1.0, 1.0]}}, ["c-x"], ["x"],
                         relative=True, reps=100, seed=0)  # fmt: skip
    assert (gain.overall.point, gain.overall.low, gain.overall.high) == (1.0, 1.0, 1.0)


def test_headline_gain_relative_to_a_zero_baseline_is_undefined():
    gain = headline_gain({"t": {"c-x": [1.0], "x": [0.0]}}, ["c-x"], ["x"],
                         relative=True, reps=50, seed=0)  # fmt: skip
    assert np.isnan(gain.overall.point) and np.isnan(gain.overall.low)


@pytest.mark.parametrize(
    ("returns", "treated", "baselines", "match"),
    [
        ({"t": {"x": [1.0]}}, ["c-x"], ["x"], "no task has both"),
        ({"t": {"c-x": [], "x": [1.0]}}, ["c-x"], ["x"], "non-empty list of finite"),
        ({"t": {"c-x": [float("nan")], "x": [1.0]}}, ["c-x"], ["x"], "finite numbers"),
        ({"t": {"c-x": [1.0], "x": [1.0]}}, ["x"], ["x"], "both treated and baseline"),
    ],
)
def test_headline_gain_bad_input_names_the_problem(returns, treated, baselines, match):
    with pytest.raises(CollabError, match=match):
        headline_gain(returns, treated, baselines, relative=True, reps=10, seed=0)


@pytest.mark.parametrize("method", ["pearson", "spearman"])
def test_correlation_matches_scipy_and_the_exhaustive_bootstrap(method):
    x = np.array([0.3, 1.2, 0.9, 2.5, 1.7])
    y = np.array([1.0, 1.4, 0.7, 2.9, 2.2])
    est = correlation(x, y, method=method, reps=100_000, seed=4)
    scipy_r = (scipy.stats.pearsonr if method == "pearson" else scipy.stats.spearmanr)(x, y)[0]
    assert est.point == pytest.approx(scipy_r, abs=1e-12)

    idx = np.array(list(itertools.product(range(len(x)), repeat=len(x))))
    bx, by = x[idx], y[idx]
    if method == "spearman":
        bx, by = scipy.stats.rankdata(bx, axis=1), scipy.stats.rankdata(by, axis=1)
    keep = (np.ptp(bx, axis=1) > 0) & (np.ptp(by, axis=1) > 0)
    draws = [scipy.stats.pearsonr(a, b)[0] for a, b in zip(bx[keep], by[keep], strict=True)]
    low, high = np.percentile(draws, [2.5, 97.5])
    assert est.low == pytest.approx(low, abs=0.02)
    assert est.high == pytest.approx(high, abs=0.02)


def test_correlation_leaves_out_constant_resamples():
    # Two distinct pairs among three: a third of draws or so repeat one value and are dropped.
    est = correlation([0.1, 0.1, 0.7], [0.3, 0.3, 0.9], reps=2000, seed=0)
    assert est.point == pytest.approx(1.0)
    assert (est.low, est.high) == pytest.approx((1.0, 1.0))


@pytest.mark.parametrize(
    ("x", "y", "kwargs", "match"),
    [
        ([1, 2, 3], [1, 2, 3], {"method": "kendall"}, "unknown"),
        ([1, 2, 3], [1, 2], {}, "one length"),
        ([1, 2], [1, 2], {}, "at least 3"),
        ([1, 2, float("inf")], [1, 2, 3], {}, "NaN or inf"),
        ([1, 1, 1], [1, 2, 3], {}, "constant"),
    ],
)
def test_correlation_bad_input_names_the_problem(x, y, kwargs, match):
    with pytest.raises(CollabError, match=match):
        correlation(x, y, reps=10, seed=0, **kwargs)


def test_percentile_interval_ignores_nan_and_is_nan_when_empty():
    assert percentile_interval(np.array([np.nan, 1.0, 3.0]), 0.5) == (1.5, 2.5)
    assert np.isnan(percentile_interval(np.array([np.nan]), 0.9)[0])
