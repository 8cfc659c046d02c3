"""The wrappers give exactly rliable's numbers, seeded; score normalisation."""

# rliable 1.2 draws from the legacy global generator, so these tests seed it directly.
# ruff: noqa: NPY002
from __future__ import annotations

import numpy as np
import pytest
from rliable import library as rly
from rliable import metrics as rmetrics

from collabmarl.errors import CollabError
from collabmarl.stats.metrics import (
    METRICS,
    aggregate_metrics,
    interval_estimates,
    iqm_difference,
    key_seed,
    performance_profiles,
    probability_of_improvement,
    sample_efficiency,
)
from collabmarl.stats.normalise import minmax_bounds, read_bounds

REPS = 200


@pytest.fixture
def scores():
    rng = np.random.default_rng(11)
    return {
        "x": rng.uniform(0, 1, (5, 3)),
        "y": rng.uniform(0.2, 1.1, (7, 3)),
    }


def _rliable_direct(key, data, func, seed):
    np.random.seed(key_seed(seed, key))
    return rly.get_interval_estimates({key: data}, func, reps=REPS)


def test_aggregates_and_cis_equal_rliable_with_the_same_seed(scores):
    ours = aggregate_metrics(scores, reps=REPS, seed=5)

    def func(s):
        fs = (rmetrics.aggregate_median, rmetrics.aggregate_iqm, rmetrics.aggregate_mean,
              rmetrics.aggregate_optimality_gap)  # fmt: skip
        return np.array([f(s) for f in fs])

    for key, data in scores.items():
        point, ci = _rliable_direct(key, data, func, 5)
        for i, name in enumerate(METRICS):
            est = ours[key][name]
            assert (est.point, est.low, est.high) == (
                point[key][i], ci[key][0, i], ci[key][1, i]
            )  # fmt: skip
            assert est.low <= est.point <= est.high
    assert ours["x"]["mean"].point == pytest.approx(scores["x"].mean())


def test_probability_of_improvement_equals_rliable(scores):
    ours = probability_of_improvement({"y > x": (scores["y"], scores["x"])}, reps=REPS, seed=1)
    np.random.seed(key_seed(1, "y > x"))
    point, ci = rly.get_interval_estimates(
        {"y > x": [scores["y"], scores["x"]]},
        lambda a, b: np.array([rmetrics.probability_of_improvement(a, b)]),
        reps=REPS,
    )
    est = ours["y > x"]
    assert (est.point, est.low, est.high) == (point["y > x"][0], *ci["y > x"][:, 0])
    assert 0.5 < est.point <= 1  # y is drawn from a higher range


def test_iqm_difference_equals_rliables_iqms_subtracted_under_the_same_bootstrap(scores):
    ours = iqm_difference({"y > x": (scores["y"], scores["x"])}, reps=REPS, seed=3)["y > x"]
    np.random.seed(key_seed(3, "y > x"))
    point, ci = rly.get_interval_estimates(
        {"y > x": [scores["y"], scores["x"]]},
        lambda a, b: np.array([rmetrics.aggregate_iqm(a) - rmetrics.aggregate_iqm(b)]),
        reps=REPS,
    )
    assert ours.point == pytest.approx(point["y > x"][0], abs=1e-12)
    assert (ours.low, ours.high) == pytest.approx(tuple(ci["y > x"][:, 0]), abs=1e-12)
    assert ours.low <= ours.point <= ours.high
    # Shifting one side's scores shifts the difference and both bounds by as much.
    shifted = iqm_difference({"y > x": (scores["y"] + 0.25, scores["x"])}, reps=REPS, seed=3)
    moved = shifted["y > x"]
    assert (moved.point, moved.low, moved.high) == pytest.approx(
        (ours.point + 0.25, ours.low + 0.25, ours.high + 0.25), abs=1e-12
    )


def test_probability_of_improvement_equals_rliable_with_ties_and_identical_columns():
    rng = np.random.default_rng(5)
    x = rng.integers(0, 4, (6, 3)).astype(float)  # few values: many ties within and across
    y = rng.integers(0, 4, (4, 3)).astype(float)
    y_same = x.copy()
    for a, b in ((x, y), (y, x), (x, y_same)):
        ours = probability_of_improvement({"k": (a, b)}, reps=REPS, seed=0)["k"]
        np.random.seed(key_seed(0, "k"))
        point, ci = rly.get_interval_estimates(
            {"k": [a, b]}, lambda p, q: np.array([rmetrics.probability_of_improvement(p, q)]),
            reps=REPS,
        )  # fmt: skip
        assert (ours.point, ours.low, ours.high) == (point["k"][0], *ci["k"][:, 0])


def test_performance_profiles_equal_rliable(scores):
    taus = np.linspace(0, 1.1, 23)
    ours = performance_profiles(scores, taus, reps=REPS, seed=2)
    for key, data in scores.items():
        np.random.seed(key_seed(2, key))
        profile, cis = rly.create_performance_profile({key: data}, taus, reps=REPS)
        np.testing.assert_array_equal(ours[key][0], profile[key])
        np.testing.assert_array_equal(ours[key][1], cis[key][0])
        np.testing.assert_array_equal(ours[key][2], cis[key][1])
    assert ours["x"][0][0] == 1.0 and ours["x"][0][-1] == 0.0


def test_sample_efficiency_equals_rliables_iqm_per_point():
    curves = np.random.default_rng(4).normal(size=(6, 2, 9))

    def per_point(s):
        return np.array([rmetrics.aggregate_iqm(s[..., j]) for j in range(s.shape[-1])])

    ours = sample_efficiency({"a": curves}, reps=REPS, seed=9)["a"]
    point, ci = _rliable_direct("a", curves, per_point, 9)
    np.testing.assert_allclose(ours[0], point["a"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours[1], ci["a"][0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours[2], ci["a"][1], rtol=0, atol=1e-12)


def test_same_seed_same_numbers_and_global_state_untouched(scores):
    np.random.seed(123)
    expected_next = np.random.random()
    np.random.seed(123)
    a = aggregate_metrics(scores, reps=REPS, seed=0)
    b = aggregate_metrics(scores, reps=REPS, seed=0)
    assert np.random.random() == expected_next
    assert a == b
    c = aggregate_metrics(scores, reps=REPS, seed=1)
    assert c["x"]["iqm"].point == a["x"]["iqm"].point
    assert (c["x"]["iqm"].low, c["x"]["iqm"].high) != (a["x"]["iqm"].low, a["x"]["iqm"].high)
    # One algorithm's CI does not depend on which others are in the report.
    alone = aggregate_metrics({"y": scores["y"]}, reps=REPS, seed=0)
    assert alone["y"] == a["y"]


def test_rliable_ignores_random_state_hence_the_global_seeding(scores):
    """Regression: rliable 1.2 draws from np.random whatever random_state says."""
    data = {"x": scores["x"]}
    out = []
    for global_seed in (0, 1):
        np.random.seed(global_seed)
        _, ci = rly.get_interval_estimates(
            data, rmetrics.aggregate_iqm, reps=REPS, random_state=np.random.RandomState(7)
        )
        out.append(ci["x"])
    assert not np.array_equal(out[0], out[1])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"reps": 0}, r"reps=0 must be a positive integer"),
        ({"reps": 2.5}, r"reps=2.5 must be a positive integer"),
        ({"confidence": 1.0}, r"confidence=1.0 must lie strictly between 0 and 1"),
        ({"data": np.ones(4)}, r"scores of 'k' have shape \(4,\); rliable needs"),
        ({"data": np.array([[1.0], [np.nan]])}, r"scores of 'k' contain NaN or inf"),
    ],
)
def test_bad_metric_inputs(kwargs, match):
    data = kwargs.pop("data", np.ones((3, 2)))
    settings = {"reps": 10, "seed": 0, "confidence": 0.95, **kwargs}
    with pytest.raises(CollabError, match=match):
        interval_estimates({"k": data}, rmetrics.aggregate_mean, **settings)


def test_minmax_bounds_cover_finals_and_curves_and_survive_a_constant_task():
    import pandas as pd

    runs = pd.DataFrame({"task": ["a", "a", "b"], "return": [2.0, 4.0, 7.0]})
    curves = pd.DataFrame({"task": ["a", "b"], "return": [-1.0, 7.0]})
    norm = minmax_bounds(runs, curves)
    assert norm.bounds == {"a": (-1.0, 4.0), "b": (6.5, 7.5)}
    assert norm.apply("a", 4.0) == 1.0 and norm.apply("b", 7.0) == 0.5
    with pytest.raises(CollabError, match=r"no bounds for task 'c'"):
        norm.apply("c", 1.0)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (None, r"--bounds '.*missing.yaml' does not exist"),
        ("balance: [0, 1\n", r"is not valid YAML"),
        ("- 1\n- 2\n", r"must map each task to \{low: L, high: H\}"),
        ("balance: {low: 0}\n", r"task 'balance' has \{'low': 0\}; give"),
        ("balance: [zero, 1]\n", r"task 'balance' has non-numeric bounds"),
        ("balance: [1, 1]\n", r"low=1.0 and high=1.0; high must exceed low"),
        ("balance: [0, 1]\n", r"no bounds for task\(s\) \['wheel'\]"),
    ],
)
def test_bad_bounds_files(tmp_path, text, match):
    path = tmp_path / ("missing.yaml" if text is None else "b.yaml")
    if text is not None:
        path.write_text(text)
    with pytest.raises(CollabError, match=match):
        read_bounds(path, ["balance", "wheel"])


def test_fixed_bounds_read_both_forms(tmp_path):
    path = tmp_path / "b.yaml"
    path.write_text("balance: {low: -6.5, high: 60}\nwheel: [-5, 0]\n")
    norm = read_bounds(path, ["balance", "wheel"])
    assert norm.mode == "fixed" and norm.bounds == {"balance": (-6.5, 60.0), "wheel": (-5.0, 0.0)}
    assert norm.apply("wheel", -2.5) == 0.5
