"""A BenchMARL VMAS task whose envs carry the COLLAB transform."""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable
from functools import cache
from importlib import resources
from typing import Any

import numpy as np
import yaml
from benchmarl.environments import VmasClass
from torchrl.envs import Compose, EnvBase, Transform, TransformedEnv
from torchrl.envs.libs.vmas import VmasEnv

from collabmarl.errors import CollabError
from collabmarl.labeling import CoalitionConfig, CoalitionLabel
from collabmarl.scenarios.registry import extras_for, scenario_for, task_configs

__all__ = ["CollabVmasTask", "default_layout", "make_task", "n_agents_per_group", "task_env"]


@cache
def _task_coalitions() -> dict[str, dict[str, str]]:
    text = resources.files("collabmarl").joinpath("conf/task_coalitions.yaml").read_text()
    return yaml.safe_load(text)


def default_layout(task_name: str) -> tuple[str, str]:
    """The default ``(layout, reason)`` for ``task_name`` such as ``vmas/balance``."""
    entry = _task_coalitions().get(task_name, _task_coalitions()["fallback"])
    return entry["layout"], entry["reason"]


class CollabVmasTask(VmasClass):
    """BenchMARL's VMAS task, plus one :class:`CoalitionLabel` per agent group.

    BenchMARL wraps every env it builds (training and evaluation) in
    ``Compose(*task.get_env_transforms(env))`` and reads the observation specs of the
    transformed env, so the policy, centralised critics and mixers all see the labels.
    The coalition config is an attribute, so it is pickled into ``config.pkl`` with the task.

    A dynamic layout (``se``, ``shuffle``) changes the labels during training: the run's
    current labels are :attr:`current_labels` (set by
    :class:`~collabmarl.experiment.relabel.Relabel`, saved with each checkpoint), and every env
    built from the task afterwards starts from them.
    """

    def __init__(self, name: str, config: dict[str, Any], coalition: CoalitionConfig):
        super().__init__(name=name, config=config)
        self.coalition = coalition
        self.current_labels: dict[str, np.ndarray] = {}
        """Labels per group that replace the starting ones (a dynamic layout's updates)."""

    def labels(self, group: str, n_agents: int) -> np.ndarray | None:
        """The labels of ``group`` now: its current ones, else those the layout starts from
        (None for ``layout=none``)."""
        if group in self.current_labels:
            return np.array(self.current_labels[group], dtype=np.int64)
        return self.coalition.initial_labels(n_agents, group=group)

    def get_env_fun(
        self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any
    ) -> Callable[[], EnvBase]:
        """BenchMARL's, but our own scenarios (``vmas/drones``) go to VMAS as objects."""
        if scenario_for(self.name) is None:
            return super().get_env_fun(num_envs, continuous_actions, seed, device)
        config = copy.deepcopy(self.config)
        name = self.name
        return lambda: VmasEnv(
            scenario=scenario_for(name), num_envs=num_envs, continuous_actions=continuous_actions,
            seed=seed, device=device, categorical_actions=True, clamp_actions=True, **config,
        )  # fmt: skip

    def get_env_transforms(self, env: EnvBase) -> list[Transform]:
        transforms = list(super().get_env_transforms(env))
        if not self.coalition.enabled:
            return transforms
        for group, agents in self.group_map(env).items():
            labels = self.labels(group, len(agents))
            assert labels is not None  # enabled excludes layout none
            transforms.append(
                CoalitionLabel(
                    labels,
                    group=group,
                    encoding=self.coalition.encoding,
                    label=self.coalition.label,
                    aggregate=self.coalition.aggregate,
                    n_coalitions=self.coalition.n_coalitions,
                )
            )
        return transforms

    def __eq__(self, other: object) -> bool:
        return super().__eq__(other) and self.coalition == other.coalition  # type: ignore[attr-defined]


def task_env(task: Any, n_envs: int, *, continuous_actions: bool, seed: int, device: Any) -> Any:
    """``n_envs`` vectorised copies of a task's env, seeded, with the task's transforms (the
    coalition label among them, with the task's current labels), as BenchMARL builds them for
    training."""
    env = task.get_env_fun(
        num_envs=n_envs, continuous_actions=continuous_actions, seed=seed, device=device
    )()
    return TransformedEnv(env, Compose(*task.get_env_transforms(env)))


def n_agents_per_group(task_name: str, config: dict[str, Any]) -> dict[str, int]:
    """Agents per group, read from the config where it says, else from a 1-env probe."""
    from_config = extras_for(task_name).agents
    if from_config is not None:
        return from_config(config)
    if "n_agents" in config:
        return {"agents": int(config["n_agents"])}
    probe = task_configs()[task_name].get_task(config)
    env = probe.get_env_fun(num_envs=1, continuous_actions=True, seed=0, device="cpu")()
    try:
        return {group: len(agents) for group, agents in probe.group_map(env).items()}
    finally:
        env.close()


def make_task(task_name: str, config: dict[str, Any], coalition: CoalitionConfig) -> CollabVmasTask:
    """Build the task, resolving ``layout=auto`` and checking labels before any training env.

    A dynamic layout (``se``, ``shuffle``) measures agents' positions and velocities, which a
    task has when it is a VMAS task: every VMAS agent has ``state.pos`` and ``state.vel`` (and
    a 3D scenario such as ``vmas/drones`` offers ``positions_3d()``). Its measuring rollout
    must be at least as long as its graph's window.

    Raises:
        CollabError: for a non-VMAS task, a layout that does not fit the task's groups, or
            dynamic-layout settings that do not fit the task.
    """
    if task_name not in task_configs():
        raise CollabError(
            f"task={task_name!r} is not a BenchMARL task; use e.g. vmas/balance, vmas/discovery."
        )
    base = task_configs()[task_name].get_task(config)
    if coalition.is_dynamic and not isinstance(base, VmasClass):
        raise CollabError(
            f"coalition.layout={coalition.layout} measures agents' positions and velocities from "
            f"the VMAS state, and task={task_name!r} has none; use a vmas/* task or a static "
            "layout."
        )
    if not isinstance(base, VmasClass):
        raise CollabError(f"task={task_name!r} is not a VMAS task; COLLAB supports vmas/* tasks.")
    if coalition.layout == "auto":
        coalition = dataclasses.replace(coalition, layout=default_layout(task_name)[0])
    if coalition.enabled:
        if coalition.is_dynamic:
            coalition.dynamic_config.rollout_steps(int(config["max_steps"]))
        for group, n in n_agents_per_group(task_name, config).items():
            coalition.initial_labels(n, group=group)
    return CollabVmasTask(name=base.name, config=base.config, coalition=coalition)
