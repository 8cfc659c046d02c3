"""From ``collab train`` overrides to a :class:`CollabExperiment`, through Hydra's compose API."""

from __future__ import annotations

import datetime as dt
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from benchmarl.hydra_config import (
    load_algorithm_config_from_hydra,
    load_experiment_config_from_hydra,
    load_model_config_from_hydra,
)
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from omegaconf import DictConfig, OmegaConf, open_dict

from collabmarl.errors import CollabError
from collabmarl.experiment.collab import CollabExperiment, load_run
from collabmarl.experiment.resume import (
    read_json_history,
    restore_json_history,
    truncate_scalars,
)
from collabmarl.experiment.task import make_task
from collabmarl.labeling import CoalitionConfig

__all__ = ["TrainSpec", "compose_config", "build_experiment", "train"]


@dataclass
class TrainSpec:
    """A composed ``collab train`` config and what Hydra chose for it."""

    cfg: DictConfig
    task_name: str
    algorithm: str
    overrides: tuple[str, ...]


def compose_config(overrides: Sequence[str]) -> TrainSpec:
    """Compose BenchMARL's config tree plus ours with Hydra override strings.

    >>> spec = compose_config(["algorithm=mappo", "task=vmas/balance", "experiment=smoke"])
    >>> spec.task_name, spec.algorithm, spec.cfg.coalition.layout
    ('vmas/balance', 'mappo', 'auto')
    """
    overrides = tuple(overrides)
    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    with initialize_config_module(config_module="collabmarl.conf", version_base=None):
        try:
            cfg = compose(config_name="config", overrides=list(overrides), return_hydra_config=True)
        except Exception as err:  # Hydra's own errors name the override; keep them whole.
            message = str(err).split("\nConfig search path")[0].strip()
            raise CollabError(f"collab train: {message}") from err
    choices = cfg.hydra.runtime.choices
    task_name, algorithm = str(choices["task"]), str(choices["algorithm"])
    with open_dict(cfg):
        del cfg["hydra"]
    return TrainSpec(cfg=cfg, task_name=task_name, algorithm=algorithm, overrides=overrides)


def coalition_config(cfg: DictConfig) -> CoalitionConfig:
    """The ``coalition`` group as a checked :class:`CoalitionConfig`."""
    values = OmegaConf.to_container(cfg.coalition, resolve=True)
    assert isinstance(values, dict)
    unknown = set(values) - set(CoalitionConfig.__dataclass_fields__) - {"_parsed"}
    if unknown:
        raise CollabError(f"coalition.{sorted(unknown)[0]} is not a coalition option.")
    return CoalitionConfig(**{str(k): v for k, v in values.items()})


def build_experiment(spec: TrainSpec) -> CollabExperiment:
    """Check every setting, then create the run folder and the BenchMARL experiment.

    Nothing is written before the coalition spec, the task and the algorithm have been checked.
    """
    cfg = spec.cfg
    set_threads(cfg.threads)
    restore_file = cfg.experiment.restore_file
    if restore_file is not None:
        return _restore(restore_file, spec)

    coalition = coalition_config(cfg)
    task_cfg = OmegaConf.to_container(cfg.task, resolve=True)
    assert isinstance(task_cfg, dict)
    task = make_task(spec.task_name, {str(k): v for k, v in task_cfg.items()}, coalition)
    experiment_config = load_experiment_config_from_hydra(cfg.experiment)
    algorithm_config = load_algorithm_config_from_hydra(cfg.algorithm)
    model_config = load_model_config_from_hydra(cfg.model)
    critic_model_config = load_model_config_from_hydra(cfg.critic_model)
    experiment_config.validate(algorithm_config.on_policy())

    if experiment_config.save_folder is None:
        stamp = dt.datetime.now().strftime("%Y-%m-%d/%H-%M-%S")
        experiment_config.save_folder = str(Path("outputs") / stamp)
    Path(experiment_config.save_folder).mkdir(parents=True, exist_ok=True)
    experiment_config.save_folder = str(Path(experiment_config.save_folder).resolve())
    experiment = CollabExperiment(
        task=task,
        algorithm_config=algorithm_config,
        model_config=model_config,
        critic_model_config=critic_model_config,
        seed=cfg.seed,
        config=experiment_config,
    )
    OmegaConf.save(cfg, Path(experiment.folder_name) / "collab_config.yaml")
    return experiment


def _restore(restore_file: str, spec: TrainSpec) -> CollabExperiment:
    """Rebuild the run of ``restore_file`` to go on training it.

    The run's own config comes from its ``config.pkl``; ``experiment.*`` overrides patch it.
    Its csv rows after the checkpoint are dropped and its marl-eval json evaluations up to the
    checkpoint are kept (see :mod:`collabmarl.experiment.resume`), so that the resumed run logs
    every iteration once.
    """
    keys = [o.split("=", 1)[0] for o in spec.overrides if o.startswith("experiment.")]
    names = [k.removeprefix("experiment.") for k in keys]
    patch = {k: spec.cfg.experiment[k] for k in names if k != "restore_file"}
    experiment = load_run(restore_file, patch=patch)  # checks the paths before anything
    run_folder = Path(experiment.folder_name)
    truncate_scalars(run_folder, experiment.n_iters_performed)  # restored from the checkpoint
    history = read_json_history(run_folder)
    if history is not None:
        restore_json_history(experiment, history)
    return experiment


def set_threads(threads: Any) -> None:
    """Set torch's intra-op threads, checking the value first."""
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise CollabError(f"threads={threads!r} must be a positive integer, e.g. threads=1.")
    torch.set_num_threads(threads)


def train(overrides: Sequence[str]) -> CollabExperiment:
    """``collab train``: compose, build and run one experiment; returns it after the run."""
    experiment = build_experiment(compose_config(overrides))
    experiment.run()
    return experiment
