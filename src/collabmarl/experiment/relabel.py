"""Relabeling during training, for the dynamic layouts (``coalition.layout=se``, ``shuffle``).

:class:`Relabel` is the BenchMARL callback that :class:`~collabmarl.experiment.collab.
CollabExperiment` adds to a run whose layout is dynamic. After every ``coalition.dynamic.
interval`` iterations (at the end of the iteration's training, before its evaluation) it

1. rolls out the current policy on a fresh env built as BenchMARL builds the training env (the
   task's env with the task's transforms, so with the current labels:
   :func:`~collabmarl.experiment.task.task_env`), recording positions and velocities from the
   VMAS state (:func:`~collabmarl.rollout.record_rollout`), without touching training's random
   numbers (:func:`~collabmarl.rollout.kept_random_state`);
2. turns each group's window-aggregated interaction graph into labels
   (:func:`~collabmarl.labeling.coalition_update`);
3. puts the labels in every live copy of the transform (:func:`set_labels`): the collector's
   env, the evaluation env, and the task's :attr:`~collabmarl.experiment.task.CollabTask.
   current_labels`, from which any env built later starts. The observation that the collector
   carries into its next batch was labeled before the update; it is re-encoded too, so that
   every frame of the next batch shows the new labels;
4. logs ``coalitions/<group>/{n_coalitions,changed,nmi_previous,h2}`` beside BenchMARL's
   scalars and appends one line to ``RUN/coalitions.jsonl``
   (:data:`~collabmarl.runs.COALITIONS_FILE`).

The labels are saved with every checkpoint under :data:`STATE_KEY`, and a restored run goes on
with them. BenchMARL's own checkpoint holds the collector env's transform buffers too
(``collector`` -> ``env_state_dict``), but neither the evaluation env's nor the task's, so the
callback restores all three from its own entry.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from benchmarl.experiment.callback import Callback
from torchrl.envs import Compose, TransformedEnv

from collabmarl.entropy import Trajectory
from collabmarl.errors import CollabError
from collabmarl.experiment.task import CollabTask, task_env
from collabmarl.labeling import CoalitionLabel, CoalitionUpdate, coalition_update, window_graph
from collabmarl.rollout import kept_random_state, record_rollout, vmas_env
from collabmarl.runs import COALITIONS_FILE, append_jsonl

__all__ = ["STATE_KEY", "Relabel", "coalition_transforms", "live_envs", "set_labels"]

STATE_KEY = "coalition_labels"
"""The checkpoint entry holding the current labels: group -> int64 tensor [n_agents]."""


class Relabel(Callback):
    """Set a dynamic layout's labels from the current policy's behaviour during training."""

    @property
    def task(self) -> CollabTask:
        task = self.experiment.task
        if not isinstance(task, CollabTask) or not task.coalition.is_dynamic:
            raise CollabError("Relabel needs a task with a dynamic coalition layout (se, shuffle).")
        return task

    def on_train_end(self, training_td: Any, group: str) -> None:
        experiment = self.experiment
        if group != list(experiment.train_group_map)[-1]:
            return  # once per iteration, after every group has trained
        if (experiment.n_iters_performed + 1) % self.task.coalition.dynamic_config.interval == 0:
            self.update()

    def update(self) -> dict[str, CoalitionUpdate]:
        """Relabel now: roll out, build the graphs, set the new labels, log them."""
        experiment, task = self.experiment, self.task
        settings = task.coalition.dynamic_config
        iteration = int(experiment.n_iters_performed)
        graphs = self.graphs(iteration)
        updates = {}
        for index, (group, w) in enumerate(graphs.items()):
            shuffle = None
            if task.coalition.layout == "shuffle":
                shuffle = np.random.default_rng([_entropy(experiment.seed), iteration, index])
            previous = task.labels(group, w.shape[0])
            updates[group] = coalition_update(w, previous, settings.max_coalitions, shuffle=shuffle)
        set_labels(experiment, {group: u.labels for group, u in updates.items()})
        scalars: dict[str, float] = {}
        for group, u in updates.items():
            scalars[f"coalitions/{group}/n_coalitions"] = u.n_coalitions
            scalars[f"coalitions/{group}/changed"] = u.changed
            scalars[f"coalitions/{group}/nmi_previous"] = u.nmi
            scalars[f"coalitions/{group}/h2"] = u.h2
        experiment.logger.log(scalars, step=iteration)
        record = {
            "iteration": iteration,
            "frames": int(experiment.total_frames),
            "layout": task.coalition.layout,
            "groups": {group: u.as_dict() for group, u in updates.items()},
        }
        append_jsonl(Path(experiment.folder_name) / COALITIONS_FILE, record)
        return updates

    def graphs(self, iteration: int) -> dict[str, np.ndarray]:
        """Each group's window-aggregated interaction graph over a rollout of the current
        policy, seeded from the run's seed and ``iteration``."""
        experiment, task = self.experiment, self.task
        settings = task.coalition.dynamic_config
        seed = int(
            np.random.SeedSequence([_entropy(experiment.seed), iteration]).generate_state(1)[0]
        )
        with kept_random_state():
            env = task_env(
                task,
                settings.episodes,
                continuous_actions=experiment.continuous_actions,
                seed=seed,
                device=experiment.config.sampling_device,
            )
            try:
                names = [agent.name for agent in vmas_env(env).agents]
                trajectories = record_rollout(
                    env,
                    experiment.policy,
                    n_steps=settings.rollout_steps(int(experiment.max_steps)),
                    seed=seed,
                    deterministic=settings.deterministic,
                )
            finally:
                env.close()
        graphs = {}
        for group, agents in experiment.group_map.items():
            missing = [a for a in agents if a not in names]
            if missing:
                raise CollabError(
                    f"agents {missing} of group '{group}' are not among the VMAS agents {names}; "
                    "their positions are unknown."
                )
            index = [names.index(a) for a in agents]
            episodes = [
                Trajectory(
                    t.positions[:, index],
                    None if t.velocities is None else t.velocities[:, index],
                    None,
                    t.dt,
                )
                for t in trajectories
            ]
            graphs[group] = window_graph(episodes, settings.graph)
        return graphs

    def on_state_dict(self, state_dict: dict[str, Any]) -> None:
        state_dict[STATE_KEY] = {
            group: torch.as_tensor(labels, dtype=torch.long)
            for group, labels in self.task.current_labels.items()
        }

    def on_load_state_dict(self, state_dict: dict[str, Any]) -> None:
        saved = state_dict.get(STATE_KEY) or {}
        if saved:
            set_labels(self.experiment, {g: np.asarray(v.cpu()) for g, v in saved.items()})


def _entropy(seed: Any) -> int:
    """A run's seed as seed entropy for NumPy (which takes no negative numbers)."""
    return int(seed) % 2**63


def live_envs(experiment: Any) -> list[Any]:
    """The envs of a BenchMARL experiment that hold transforms: the collector's, the
    evaluation env and, when collecting with gradients, the rollout env."""
    collector = getattr(experiment, "collector", None)
    found = [getattr(collector, "env", None), getattr(experiment, "test_env", None)]
    found.append(getattr(experiment, "rollout_env", None))
    return [env for env in found if env is not None]


def coalition_transforms(env: Any) -> list[CoalitionLabel]:
    """The :class:`CoalitionLabel` transforms of a TorchRL env, at any depth of its
    ``TransformedEnv`` and ``Compose`` wrappers."""

    def flatten(transform: Any) -> list[Any]:
        if isinstance(transform, Compose):
            return [t for child in transform.transforms for t in flatten(child)]
        return [transform]

    found: list[CoalitionLabel] = []
    seen = env
    while isinstance(seen, TransformedEnv):
        found += [t for t in flatten(seen.transform) if isinstance(t, CoalitionLabel)]
        seen = seen.base_env
    return found


def set_labels(experiment: Any, labels: dict[str, np.ndarray]) -> None:
    """Give every group its new labels: in the task (for any env built later) and in every
    live copy of the transform (:func:`live_envs`).

    Raises:
        CollabError: if an env holds no transform for a group, which would go on showing the
            old labels to the policy.
    """
    task = experiment.task
    for group, value in labels.items():
        task.current_labels[group] = np.asarray(value, dtype=np.int64).copy()
    for env in live_envs(experiment):
        transforms = coalition_transforms(env)
        for group, value in labels.items():
            mine = [t for t in transforms if t.group == group]
            if not mine:
                raise CollabError(
                    f"env {type(env).__name__} has no coalition transform for group '{group}'; "
                    "its policy would keep the old labels."
                )
            for transform in mine:
                transform.set_labels(value)
    _relabel_carry(getattr(experiment, "collector", None))


def _relabel_carry(collector: Any) -> None:
    """Re-encode the observation a collector carries from one batch into the next (TorchRL
    0.11's ``SyncDataCollector._carrier``), which its env labeled before the update."""
    carry = getattr(collector, "_carrier", None)
    if carry is None:
        return
    keys = set(carry.keys(include_nested=True))
    for transform in coalition_transforms(collector.env):
        key = (transform.group, "observation")
        if key in keys:
            carry.set(key, transform.relabel(carry.get(key)))
