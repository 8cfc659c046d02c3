"""What acts in a rollout: a trained run's policy, or uniform random actions, on a COLLAB task;
and what it scores (:func:`episode_returns` of a run, :func:`random_return` of a task).

A :class:`PolicySource` carries the task, the policy and the coalition labels of its first
group, and builds the env the policy was trained on (:meth:`PolicySource.env`): the task's
env with the task's transforms, labels included.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from collabmarl.entropy.trajectory import Trajectory
from collabmarl.errors import CollabError
from collabmarl.experiment.build import load_run
from collabmarl.experiment.collab import CollabExperiment
from collabmarl.experiment.task import (
    CollabTask,
    default_layout,
    make_task,
    n_agents_per_group,
    task_env,
)
from collabmarl.labeling import CoalitionConfig, resolve_labels
from collabmarl.labeling.history import LabelUpdate, labels_in_force, read_history
from collabmarl.rollout import env_returns, record_rollout
from collabmarl.runs import checkpoints, find_runs
from collabmarl.scenarios.registry import task_configs

__all__ = [
    "RUN_LABELS",
    "PolicySource",
    "dynamic_labels_set",
    "episode_returns",
    "latest_checkpoint",
    "load_trained",
    "policy_returns",
    "policy_rollout",
    "random_return",
    "random_source",
    "run_source",
]

RUN_LABELS = "the run's labels"
"""``label_origin`` of a source whose policy saw its labels in training."""


@dataclass
class PolicySource:
    """Who acts: a trained run's policy or uniform random actions, on a COLLAB task."""

    title: str
    """Panel title and caption, e.g. ``random``, ``mappo``, ``c-mappo``."""
    task_name: str
    """BenchMARL task name, e.g. ``vmas/balance``."""
    task: Any
    """The task (a :class:`~collabmarl.experiment.task.CollabTask`)."""
    policy: Callable[[Any], Any] | None
    """A TensorDict policy; None: uniform random actions from a local generator."""
    continuous_actions: bool
    labels: np.ndarray | None
    """Coalition label per agent of the first group (colours), or None."""
    label_origin: str
    """Where the labels come from, shown on every frame."""
    max_steps: int
    experiment: CollabExperiment | None = None
    """The trained run, when the policy is one."""
    device: str = "cpu"
    """Where the env runs: the run's sampling device, where its policy lives."""
    labels_set: str = ""
    """For a dynamic layout, when the labels were set (:func:`dynamic_labels_set`); shown on
    every frame after :attr:`label_origin`."""
    label_update: LabelUpdate | None = None
    """For a dynamic layout, the update of ``coalitions.jsonl`` that set the labels."""

    def env(self, n_envs: int, seed: int) -> Any:
        """``n_envs`` vectorised copies of the task's env, seeded, with the task's transforms
        (the coalition label among them), as BenchMARL builds them for training
        (:func:`~collabmarl.experiment.task.task_env`)."""
        return task_env(
            self.task, n_envs, continuous_actions=self.continuous_actions, seed=seed,
            device=self.device,
        )  # fmt: skip

    def close(self) -> None:
        if self.experiment is not None:
            self.experiment.close()


def random_source(
    task_name: str,
    *,
    labels: list[int] | None = None,
    task_config: dict[str, Any] | None = None,
) -> PolicySource:
    """Uniform random actions on ``task_name`` with BenchMARL's settings for it (updated by
    ``task_config``); labels: ``labels``, else the task's default coalition layout
    (``conf/task_coalitions.yaml``)."""
    if task_name not in task_configs():
        raise CollabError(
            f"task {task_name!r} is not a BenchMARL task; use e.g. vmas/balance, "
            "vmas/discovery, vmas/football or vmas/drones."
        )
    config = dict(task_configs()[task_name].get_from_yaml().config)
    config.update(task_config or {})
    task = make_task(task_name, config, CoalitionConfig())
    (group, n_agents), *_ = n_agents_per_group(task_name, config).items()
    if labels is not None:
        if len(labels) != n_agents:
            raise CollabError(
                f"--labels={','.join(map(str, labels))} has {len(labels)} labels but group "
                f"{group!r} of {task_name} has {n_agents} agents; give {n_agents}."
            )
        lab: np.ndarray | None = np.asarray(labels, dtype=np.int64)
        origin = "given"
    else:
        lab = task.labels(group, n_agents)
        origin = "task default"
    return PolicySource("random", task_name, task, None, True, lab, origin,
                        task.episode_limit())  # fmt: skip


def latest_checkpoint(source: str | Path) -> Path:
    """The newest checkpoint of a run: ``source`` is a checkpoint, a run folder, or a folder
    holding exactly one run (such as an ``experiment.save_folder``). The file is checked against
    its record where it is loaded (:func:`~collabmarl.experiment.resume.load_checkpoint`), so a
    damaged newest checkpoint is refused by name, not passed over for an older one."""
    source = Path(source)
    if source.is_file():
        return source
    if not source.is_dir():
        raise CollabError(f"run folder {str(source)!r} does not exist.")
    runs = find_runs(source)
    if not runs:
        raise CollabError(
            f"{source} holds no run: expected a config.pkl written by collab train or BenchMARL."
        )
    if len(runs) > 1:
        names = ", ".join(r.name for r in runs[:4])
        raise CollabError(f"{source} holds {len(runs)} runs ({names}, ...); pass one run folder.")
    found = checkpoints(runs[0])
    if not found:
        raise CollabError(
            f"run {runs[0]} has no checkpoint; train it with experiment.checkpoint_at_end=true "
            "or experiment.checkpoint_interval=N."
        )
    return found[0]


def load_trained(source: str | Path, *, trust_run: bool = False) -> CollabExperiment:
    """Rebuild a trained run for inference: its checkpoint loaded, its loggers off and the
    experiment read-only, so that nothing in the run folder changes. ``trust_run``: see
    :func:`~collabmarl.experiment.build.load_run`."""
    return load_run(
        latest_checkpoint(source),
        patch={"loggers": [], "create_json": False},
        trust_run=trust_run,
        read_only=True,
    )


def run_source(
    path: str | Path,
    *,
    title: str | None = None,
    trust_run: bool = False,
    label_history: bool = False,
) -> PolicySource:
    """The trained policy of a run folder (or checkpoint), acting deterministically.

    Labels: the run's own when it trained with them (for a dynamic layout, those of its
    checkpoint); else the task's default layout, for colours only (``label_origin`` says
    which). ``label_history``: for a dynamic layout, also say when the labels were set
    (``labels_set``, ``label_update``: :func:`dynamic_labels_set`, which reads the run's
    ``coalitions.jsonl``; ``collab render`` does, evaluation needs no history).
    """
    checkpoint = latest_checkpoint(path)
    experiment = load_trained(checkpoint, trust_run=trust_run)
    task = experiment.task
    (group, agents), *_ = experiment.group_map.items()
    task_name = f"{experiment.environment_name}/{experiment.task_name}"
    labels, origin = None, "none: the run has no labels"
    labels_set, update = "", None
    if isinstance(task, CollabTask) and task.coalition.enabled:
        labels = task.labels(group, len(agents))
        origin = RUN_LABELS
        if label_history and task.coalition.is_dynamic:
            try:
                labels_set, update = dynamic_labels_set(
                    checkpoint.parent.parent, int(experiment.total_frames), group, labels,
                    task.coalition.initial_labels(len(agents), group=group),
                )  # fmt: skip
            except CollabError:
                experiment.close()
                raise
    elif isinstance(task, CollabTask):
        default = dataclasses.replace(task.coalition, layout=default_layout(task_name)[0])
        labels = resolve_labels(default.parsed_layout, len(agents), group=group)
        origin = "task default, unseen by the policy"
    return PolicySource(
        title or experiment.algorithm_name,
        task_name,
        task,
        experiment.policy,
        experiment.continuous_actions,
        labels,
        origin,
        int(experiment.max_steps),
        experiment,
        str(experiment.config.sampling_device),
        labels_set,
        update,
    )


def dynamic_labels_set(
    run: Path, frames: int, group: str, labels: Any, start: Any
) -> tuple[str, LabelUpdate | None]:
    """When a dynamic run's checkpoint labels ``labels`` of ``group`` (at ``frames`` frames)
    were set, from the run's ``coalitions.jsonl`` (:func:`~collabmarl.labeling.history.
    labels_in_force`): a description for the frames, and the update (None for the starting
    labels ``start``, or when the history disagrees with the checkpoint, which the description
    then says; the checkpoint's labels are what the policy saw, so they are kept).

    Raises:
        CollabError: if ``coalitions.jsonl`` is damaged (named with its line).
    """
    update = labels_in_force(read_history(run), frames)
    entry = None if update is None else update.groups.get(group)
    expected = start if update is None else None if entry is None else entry.labels
    if expected is None or list(expected) != [int(v) for v in labels]:
        return f"from the checkpoint; coalitions.jsonl has other labels at {frames} frames", None
    if update is None:
        return f"the starting labels: no update by {frames} frames", None
    return f"set at iteration {update.iteration}, {update.frames} frames", update


def policy_rollout(
    source: str | Path,
    *,
    n_episodes: int = 1,
    n_steps: int | None = None,
    seed: int = 0,
    trust_run: bool = False,
) -> list[Trajectory]:
    """Record ``n_episodes`` episodes of a run's trained policy, acting deterministically.

    Positions and velocities come from the state of each agent, as its environment family has
    them (:func:`~collabmarl.rollout.states.state_reader`); each trajectory carries
    the run's coalition labels (for NMI/ARI against communities) when it trained with them
    and has one agent group.
    """
    run = run_source(source, trust_run=trust_run)
    try:
        labels = None
        if run.label_origin == RUN_LABELS and len(run.experiment.group_map) == 1:  # type: ignore[union-attr]
            labels = run.labels
        env = run.env(n_episodes, seed)
        trajectories = record_rollout(
            env,
            run.policy,
            n_steps=run.max_steps if n_steps is None else n_steps,
            seed=seed,
            labels=None if labels is None else labels.tolist(),
            task=run.task_name,
        )
        env.close()
    finally:
        run.close()
    return trajectories


def policy_returns(
    source: PolicySource, *, episodes: int, seed: int
) -> tuple[torch.Tensor, dict[str, torch.Tensor], torch.Tensor]:
    """Returns, per-group returns and lengths of ``episodes`` parallel episodes of ``source``
    up to its ``max_steps`` (see :func:`~collabmarl.rollout.returns.rollout_returns`)."""
    env = source.env(episodes, seed)
    try:
        return env_returns(env, source.policy, max_steps=source.max_steps, seed=seed)
    finally:
        env.close()


def random_return(task_name: str = "vmas/balance", *, episodes: int = 60, seed: int = 0) -> float:
    """Mean episode return of uniform random actions on a BenchMARL task: the floor a trained
    policy must clear."""
    total, _, _ = policy_returns(random_source(task_name), episodes=episodes, seed=seed)
    return float(total.mean())


def episode_returns(
    run: Path, *, episodes: int, seed: int, trust_run: bool = False
) -> tuple[list[float], dict[str, list[float]], list[int], dict[str, Any]]:
    """Roll out the run's trained policy deterministically on ``episodes`` parallel episodes.

    Returns per-episode returns, per-group returns, episode lengths and the run's identity
    (``task``, ``algorithm``, ``run_seed``, ``frames``).
    """
    source = run_source(run, trust_run=trust_run)
    experiment = source.experiment
    assert experiment is not None
    try:
        total, per_group, lengths = policy_returns(source, episodes=episodes, seed=seed)
        identity = {
            "task": source.task.name.lower(),
            "algorithm": experiment.algorithm_name,
            "run_seed": int(experiment.seed),
            "frames": int(experiment.total_frames),
        }
    finally:
        source.close()
    return (
        total.tolist(),
        {g: v.tolist() for g, v in per_group.items()},
        lengths.tolist(),
        identity,
    )
