"""A BenchMARL :class:`~benchmarl.experiment.Experiment` whose outputs carry the variant name."""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

from benchmarl.experiment import Experiment

from collabmarl.errors import CollabError
from collabmarl.experiment.task import CollabVmasTask

__all__ = ["CollabExperiment", "load_run"]


class CollabExperiment(Experiment):
    """BenchMARL's Experiment, unchanged but for its algorithm name.

    BenchMARL names every output (folder, csv and json, logger metadata) after
    ``algorithm_name``, which it sets from the algorithm class in ``_setup_name``. Here the
    name comes from the task's coalition config instead (``c-mappo``, ``id-qmix``...), so that
    results of different variants never collide. Training, checkpoints and evaluation are
    BenchMARL's own.
    """

    @property
    def algorithm_name(self) -> str:
        task = getattr(self, "task", None)
        if isinstance(task, CollabVmasTask):
            return task.coalition.algorithm_name(self._base_algorithm_name)
        return self._base_algorithm_name

    @algorithm_name.setter
    def algorithm_name(self, value: str) -> None:
        self._base_algorithm_name = value

    @property
    def base_algorithm_name(self) -> str:
        """The BenchMARL algorithm, e.g. ``mappo`` for ``c-mappo``."""
        return self._base_algorithm_name


def load_run(restore_file: str | Path, patch: dict[str, Any] | None = None) -> CollabExperiment:
    """Rebuild a run from its checkpoint and the ``config.pkl`` two folders above it.

    Args:
        restore_file: a ``checkpoints/checkpoint_*.pt`` file of a run.
        patch: experiment config fields to change, e.g. ``{"max_n_frames": 120_000}``.

    Raises:
        CollabError: if the checkpoint or its ``config.pkl`` is missing, or a patch key is unknown.
    """
    restore = Path(restore_file).resolve()
    if not restore.is_file():
        raise CollabError(
            f"experiment.restore_file={str(restore_file)!r} does not exist; point it at a "
            "RUN/checkpoints/checkpoint_<frames>.pt file."
        )
    config_file = restore.parent.parent / "config.pkl"
    if not config_file.is_file():
        raise CollabError(
            f"experiment.restore_file={str(restore_file)!r} has no config.pkl at {config_file}; "
            "is it inside a run folder made by collab train or BenchMARL?"
        )
    try:
        with open(config_file, "rb") as f:
            task, task_config, algorithm_config, model_config, seed, experiment_config = (
                pickle.load(f) for _ in range(6)
            )
            critic_model_config, callbacks = pickle.load(f), pickle.load(f)
    except (pickle.UnpicklingError, EOFError, AttributeError, ImportError, ValueError) as err:
        raise CollabError(
            f"{config_file} is unreadable ({type(err).__name__}: {err}); the run folder is "
            "damaged or was written by another version: train it again."
        ) from err
    task.config = task_config
    experiment_config.restore_file = str(restore)
    for key, value in (patch or {}).items():
        if not hasattr(experiment_config, key):
            raise CollabError(f"experiment.{key} is not a BenchMARL experiment setting.")
        setattr(experiment_config, key, value)
    return CollabExperiment(
        task=task,
        algorithm_config=algorithm_config,
        model_config=model_config,
        seed=seed,
        config=experiment_config,
        critic_model_config=critic_model_config,
        callbacks=callbacks,
    )
