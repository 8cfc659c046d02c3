"""The report's check that a run is complete computes BenchMARL's schedule without importing
BenchMARL; here, against BenchMARL itself."""

from __future__ import annotations

import dataclasses
import itertools

import pytest
from benchmarl.algorithms import algorithm_config_registry
from benchmarl.experiment import ExperimentConfig

from collabmarl.report.loading import ON_POLICY_ALGORITHMS, _expected_last_eval


def test_the_on_policy_set_is_benchmarls():
    on_policy = {name for name, cls in algorithm_config_registry.items() if cls.on_policy()}
    assert on_policy == ON_POLICY_ALGORITHMS


def benchmarl_last_eval(experiment: ExperimentConfig, on_policy: bool) -> int:
    total = experiment.get_max_n_iters(on_policy) * experiment.collected_frames_per_batch(on_policy)
    return total // experiment.evaluation_interval * experiment.evaluation_interval


SETTINGS = list(itertools.product(
    [None, 1000, 2_999_999, 3_000_000],  # max_n_frames
    [None, 1, 7, 500],  # max_n_iters
    [6000, 7],  # on_policy_collected_frames_per_batch
    [1000, 6000],  # off_policy_collected_frames_per_batch
    [7, 6000, 120_000],  # evaluation_interval
))  # fmt: skip


@pytest.mark.parametrize("algorithm", ["mappo", "qmix"])
def test_the_last_evaluation_is_benchmarls_for_every_schedule(algorithm):
    base = dataclasses.asdict(ExperimentConfig.get_from_yaml())
    on_policy = algorithm_config_registry[algorithm].on_policy()
    checked = 0
    for frames, iters, on, off, interval in SETTINGS:
        fields = dict(base, max_n_frames=frames, max_n_iters=iters, evaluation_interval=interval,
                      on_policy_collected_frames_per_batch=on,
                      off_policy_collected_frames_per_batch=off)  # fmt: skip
        config = {"experiment": fields, "choices": {"algorithm": algorithm}}
        ours = _expected_last_eval(config, "ignored")
        if frames is None and iters is None:
            assert ours is None
            continue
        assert ours == benchmarl_last_eval(ExperimentConfig(**fields), on_policy), fields
        checked += 1
    assert checked == sum(1 for s in SETTINGS if s[:2] != (None, None))


@pytest.mark.parametrize(
    "experiment",
    [None, "text", {}, {"max_n_frames": 100}, {"max_n_frames": 100, "evaluation_interval": 10,
     "off_policy_collected_frames_per_batch": "ten"}],
)  # fmt: skip
def test_a_config_without_a_usable_schedule_gives_none(experiment):
    assert _expected_last_eval({"experiment": experiment}, "qmix") is None
