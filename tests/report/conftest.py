"""Fake BenchMARL run folders, written in the exact layout and formats a real run writes.

- ``RUN/config.pkl``: the 8 pickled objects of BenchMARL's ``Experiment._save_config``
  (task, task config, algorithm config, model config, seed, experiment config, critic model
  config, callbacks), built from BenchMARL's own config classes;
- ``RUN/collab_config.yaml``: the composed config ``collab train`` writes beside it (the
  experiment settings, the coalition flags and the task and algorithm under ``choices``), which
  is what the report reads;
- ``RUN/RUN.json``: marl-eval json, ``env/task/algorithm/seed_N`` with ``step_K`` entries
  (``step_count``, ``return`` and ``agents_return`` lists) and ``absolute_metrics`` = the best
  episode so far, as ``benchmarl.experiment.logger.JsonWriter`` writes it;
- ``RUN/RUN/scalars/*.csv``: rows ``iteration,value`` as TorchRL's csv logger writes them,
  ``timers_evaluation_time`` only at evaluation iterations.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import pickle
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

FRAMES_PER_ITER = 600
TASKS = ("balance", "discovery", "wheel")
ALGORITHMS = ("mappo", "c-mappo", "a-mappo", "ca-mappo", "qmix")
SEEDS = (0, 1, 2)
SKILL = {"mappo": 0.3, "c-mappo": 0.6, "a-mappo": 0.4, "ca-mappo": 0.5, "qmix": 0.2, "c-qmix": 0.35,
         "se-mappo": 0.45, "shuffle-mappo": 0.4}  # fmt: skip


@functools.cache  # the same objects for every seed: only pickled and read, never changed
def _configs(algorithm: str, task: str, n_iters: int):
    from benchmarl.algorithms import MappoConfig, QmixConfig
    from benchmarl.environments import VmasTask
    from benchmarl.experiment import ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    experiment = ExperimentConfig.get_from_yaml()
    experiment.max_n_frames = None
    experiment.max_n_iters = n_iters
    experiment.on_policy_collected_frames_per_batch = FRAMES_PER_ITER
    experiment.off_policy_collected_frames_per_batch = FRAMES_PER_ITER
    experiment.evaluation_interval = FRAMES_PER_ITER
    algo = (QmixConfig if algorithm.endswith("qmix") else MappoConfig).get_from_yaml()
    vmas_task = getattr(VmasTask, task.upper()).get_from_yaml()
    return vmas_task, algo, MlpConfig.get_from_yaml(), experiment


def write_fake_run(
    root: Path,
    *,
    task: str,
    algorithm: str,
    seed: int,
    n_iters: int = 5,
    n_written: int | None = None,
    episodes: int = 3,
) -> Path:
    """One run folder under ``root``; ``n_written < n_iters`` makes a partial (stopped) run."""
    n_written = n_iters if n_written is None else n_written
    rng = np.random.default_rng([seed, len(task), len(algorithm)])
    name = f"{algorithm}_{task}_mlp__{seed:08x}_26_01_01-00_00_00"
    run = root / name
    scalars = run / name / "scalars"
    scalars.mkdir(parents=True)
    (run / "checkpoints").mkdir()
    vmas_task, algo, model, experiment = _configs(algorithm, task, n_iters)
    with open(run / "config.pkl", "wb") as f:
        for obj in (vmas_task, vmas_task.config, algo, model, seed, experiment, model, []):
            pickle.dump(obj, f)
    variant, _, base = algorithm.rpartition("-")
    coalition = {
        "layout": "contiguous:2" if variant else "none",
        "label": "c" in variant,
        "aggregate": "a" in variant,
    }
    config = {
        "experiment": dataclasses.asdict(experiment),
        "coalition": coalition,
        "seed": seed,
        "choices": {"task": f"vmas/{task}", "algorithm": base},
    }
    (run / "collab_config.yaml").write_text(yaml.safe_dump(config))

    base, span = {"balance": (-6.5, 60.0), "discovery": (0.25, 3.0), "wheel": (-5.0, 4.5)}[task]
    run_data: dict = {"absolute_metrics": {}}
    best = -np.inf
    for i in range(n_written):
        progress = (i + 1) / n_iters
        returns = base + span * (SKILL[algorithm] * progress + rng.normal(0, 0.08, episodes))
        best = max(best, float(returns.max()))
        run_data[f"step_{i + 1}"] = {
            "step_count": (i + 1) * FRAMES_PER_ITER,
            "agents_return": returns.tolist(),
            "return": returns.tolist(),
        }
        run_data["absolute_metrics"] = {"agents_return": [best], "return": [best]}
    data = {"vmas": {task: {algorithm: {f"seed_{seed}": run_data}}}}
    (run / f"{name}.json").write_text(json.dumps(data, indent=4))

    slow = 1.3 if "a" in algorithm.split("-")[0] and "-" in algorithm else 1.0
    series = {
        "timers_collection_time": rng.uniform(0.9, 1.1, n_written),
        "timers_training_time": slow * rng.uniform(1.8, 2.2, n_written),
        "timers_evaluation_time": rng.uniform(0.4, 0.6, n_written),
        "counters_total_frames": FRAMES_PER_ITER * np.arange(1, n_written + 1),
        "eval_reward_episode_reward_mean": rng.normal(0, 1, n_written),
    }
    series["timers_iteration_time"] = (
        series["timers_collection_time"]
        + series["timers_training_time"]
        + series["timers_evaluation_time"]
        + 0.01
    )
    for key, values in series.items():
        rows = "".join(f"{i},{float(v)}\n" for i, v in enumerate(values))
        (scalars / f"{key}.csv").write_text(rows)
    (run / "checkpoints" / f"checkpoint_{n_written * FRAMES_PER_ITER}.pt").write_bytes(b"fake")
    return run


def write_fake_set(
    root: Path, tasks=TASKS, algorithms=ALGORITHMS, seeds=SEEDS, **kwargs
) -> list[Path]:
    return [
        write_fake_run(root, task=t, algorithm=a, seed=s, **kwargs)
        for t in tasks
        for a in algorithms
        for s in seeds
    ]


@pytest.fixture(scope="session")
def fakes() -> SimpleNamespace:
    """The fake-run writers and the grid of the shared fake set (tests cannot import conftest)."""
    return SimpleNamespace(
        write_run=write_fake_run, write_set=write_fake_set, TASKS=TASKS, ALGORITHMS=ALGORITHMS,
        SEEDS=SEEDS,
    )  # fmt: skip


@pytest.fixture(scope="session")
def fake_root(tmp_path_factory) -> Path:
    """A sweep-like folder: 3 tasks x 6 algorithms x 3 seeds, nested one level deep."""
    root = tmp_path_factory.mktemp("fake") / "sweep"
    write_fake_set(root / "part1", tasks=TASKS[:2])
    write_fake_set(root / "part2", tasks=TASKS[2:])
    return root
