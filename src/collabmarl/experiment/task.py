"""BenchMARL tasks whose envs carry the COLLAB transform, for each environment family that
collab-marl builds (:data:`FAMILIES`: VMAS, PettingZoo, MAgent2)."""

from __future__ import annotations

import copy
import dataclasses
import importlib.util
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from importlib import resources
from typing import Any

import numpy as np
import yaml
from benchmarl.environments import (
    MAgentClass,
    MeltingPotClass,
    PettingZooClass,
    Smacv2Class,
    TaskClass,
    VmasClass,
)
from torchrl.envs import Compose, EnvBase, SerialEnv, Transform, TransformedEnv
from torchrl.envs.libs.vmas import VmasEnv

from collabmarl.errors import CollabError
from collabmarl.labeling import CoalitionConfig, CoalitionLabel
from collabmarl.scenarios.registry import extras_for, scenario_for, task_configs

__all__ = [
    "FAMILIES",
    "REFUSED",
    "CollabMAgentTask",
    "CollabPettingZooTask",
    "CollabTask",
    "CollabVmasTask",
    "Family",
    "default_layout",
    "make_task",
    "n_agents_per_group",
    "task_env",
]


@cache
def _task_coalitions() -> dict[str, dict[str, Any]]:
    text = resources.files("collabmarl").joinpath("conf/task_coalitions.yaml").read_text()
    return yaml.safe_load(text)


def default_layout(task_name: str) -> tuple[Any, str]:
    """The default ``(layout, reason)`` for ``task_name`` such as ``vmas/balance``; the layout
    is a layout string or a mapping of agent group to layout."""
    entry = _task_coalitions().get(task_name, _task_coalitions()["fallback"])
    return entry["layout"], entry["reason"]


class CollabTask(TaskClass):
    """A BenchMARL task, plus one :class:`CoalitionLabel` per agent group: the mixin that every
    family's class (:data:`FAMILIES`) puts before BenchMARL's own task class.

    BenchMARL wraps every env it builds (training and evaluation) in
    ``Compose(*task.get_env_transforms(env))`` and reads the observation and state specs of the
    transformed env, so the policy, the centralised critics and the mixers all see the labels.
    Where the task has a global state (``task.state_spec``: PettingZoo's MPE, MAgent2), the
    critics and mixers read the state instead of the observations, so the labels of every
    agent go into the state too (:class:`CoalitionLabel`'s ``state_key``; ``docs/stack.md``).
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

    def episode_limit(self) -> int:
        """The most steps of an episode, BenchMARL's ``max_steps(env)``: every family of
        :data:`FAMILIES` reads it from the task's config (VMAS's ``max_steps``, PettingZoo's and
        MAgent2's ``max_cycles``) and never looks at the env, so none is built for it."""
        return int(self.max_steps(None))  # type: ignore[arg-type]

    def get_env_transforms(self, env: EnvBase) -> list[Transform]:
        transforms = list(super().get_env_transforms(env))
        if not self.coalition.enabled:
            return transforms
        state = self.state_spec(env)
        state_key = None if state is None else next(iter(state.keys(True, True)))
        for group, agents in self.group_map(env).items():
            labels = self.labels(group, len(agents))
            assert labels is not None  # enabled excludes layout none
            observation = env.observation_spec[group, "observation"]
            transforms.append(
                CoalitionLabel(
                    labels,
                    group=group,
                    encoding=self.coalition.encoding,
                    label=self.coalition.label,
                    aggregate=self.coalition.aggregate,
                    n_coalitions=self.coalition.n_coalitions,
                    feature_dims=len(observation.shape) - len(env.observation_spec[group].shape),
                    state_key=state_key,
                )
            )
        return transforms

    def __eq__(self, other: object) -> bool:
        return super().__eq__(other) and self.coalition == other.coalition  # type: ignore[attr-defined]


class CollabVmasTask(CollabTask, VmasClass):
    """BenchMARL's VMAS task with the COLLAB transform. The ``config.pkl`` of every VMAS run
    holds this class by name, so the name stays."""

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


class CollabPettingZooTask(CollabTask, PettingZooClass):
    """BenchMARL's PettingZoo task (MPE, SISL) with the COLLAB transform."""


class CollabMAgentTask(CollabTask, MAgentClass):
    """BenchMARL's MAgent2 task with the COLLAB transform."""


@dataclass(frozen=True)
class Family:
    """What collab-marl needs to build the tasks of one BenchMARL environment family."""

    task_class: type[CollabTask]
    """The COLLAB class of the family's tasks."""
    extra: str | None = None
    """The optional extra of collab-marl (``pyproject.toml``) that installs the family's
    simulator, which is also the module its envs import; None: a core dependency."""


FAMILIES: dict[type[TaskClass], Family] = {
    VmasClass: Family(CollabVmasTask),
    PettingZooClass: Family(CollabPettingZooTask, "pettingzoo"),
    MAgentClass: Family(CollabMAgentTask, "magent2"),
}
"""BenchMARL's task class of each family collab-marl builds, to its COLLAB class."""

REFUSED: dict[type[TaskClass], str] = {
    Smacv2Class: (
        "SMACv2 runs the StarCraft II game binary, which is not on PyPI and cannot be fetched "
        "onto the machines collab-marl is built and tested on, so it does not build SMACv2 "
        "tasks (docs/stack.md)"
    ),
    MeltingPotClass: (
        "dm-meltingpot 2.4.1 is published as source only, and building it downloads the "
        "substrates' assets from outside PyPI, which the machines collab-marl is built and "
        "tested on cannot reach, so it does not build MeltingPot tasks (docs/stack.md)"
    ),
}
"""Families collab-marl refuses, with the reason."""


def task_env(task: Any, n_envs: int, *, continuous_actions: bool, seed: int, device: Any) -> Any:
    """``n_envs`` vectorised copies of a task's env, seeded, with the task's transforms (the
    coalition label among them, with the task's current labels), as BenchMARL builds them for
    training: an env that is not vectorised itself (PettingZoo, MAgent2) runs its copies in a
    ``SerialEnv``."""
    make = task.get_env_fun(
        num_envs=n_envs, continuous_actions=continuous_actions, seed=seed, device=device
    )
    env = make()
    transforms = Compose(*task.get_env_transforms(env))
    if env.batch_size == () and n_envs > 1:
        env.close()
        env = SerialEnv(n_envs, make)
        env.set_seed(seed)
    return TransformedEnv(env, transforms)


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


def make_task(task_name: str, config: dict[str, Any], coalition: CoalitionConfig) -> CollabTask:
    """Build the task, resolving ``layout=auto`` and checking labels before any training env.

    A dynamic layout (``se``, ``shuffle``) measures agents' positions and velocities during
    training from the VMAS state, so it needs a VMAS task: every VMAS agent has ``state.pos``
    and ``state.vel`` (and a 3D scenario such as ``vmas/drones`` offers ``positions_3d()``).
    Its measuring rollout must be at least as long as its graph's window.

    Raises:
        CollabError: for a task of a family collab-marl does not build (:data:`REFUSED`, or
            none of :data:`FAMILIES`), a family whose extra is not installed, a layout that
            does not fit the task's groups, or dynamic-layout settings that do not fit the task.
    """
    if task_name not in task_configs():
        raise CollabError(
            f"task={task_name!r} is not a BenchMARL task; use e.g. vmas/balance, "
            "pettingzoo/simple_spread, magent/adversarial_pursuit."
        )
    base = task_configs()[task_name].get_task(config)
    family = _family(task_name, base)
    if coalition.is_dynamic and not isinstance(base, VmasClass):
        raise CollabError(
            f"coalition.layout={coalition.layout} relabels during training from the VMAS state, "
            f"and task={task_name!r} is not a VMAS task (collab entropy and collab render read "
            "its positions; relabeling during training does not); use a vmas/* task or a "
            "static layout."
        )
    if coalition.layout == "auto":
        coalition = dataclasses.replace(coalition, layout=default_layout(task_name)[0])
    if coalition.enabled:
        if coalition.is_dynamic:
            coalition.dynamic_config.rollout_steps(int(config["max_steps"]))
        for group, n in n_agents_per_group(task_name, config).items():
            coalition.initial_labels(n, group=group)
    return family.task_class(name=base.name, config=base.config, coalition=coalition)


def _family(task_name: str, base: TaskClass) -> Family:
    """The :class:`Family` of ``base``, its extra installed; else a CollabError that says why."""
    for refused, reason in REFUSED.items():
        if isinstance(base, refused):
            raise CollabError(
                f"task={task_name!r} is a {base.env_name()} task: {reason}. Use a task of "
                f"{_family_names()}."
            )
    family = next((f for cls, f in FAMILIES.items() if isinstance(base, cls)), None)
    if family is None:
        raise CollabError(
            f"task={task_name!r} is a {base.env_name()} task, a family collab-marl does not "
            f"build; use a task of {_family_names()}."
        )
    if family.extra is not None and importlib.util.find_spec(family.extra) is None:
        raise CollabError(
            f"task={task_name!r} needs the {family.extra} package, which is not installed; "
            f"install it with pip install 'collab-marl[{family.extra}]' (or make install)."
        )
    return family


def _family_names() -> str:
    names = [cls.env_name() for cls in FAMILIES]
    return ", ".join(f"{n}/*" for n in names[:-1]) + f" or {names[-1]}/*"
