"""collab-marl's own VMAS scenarios as BenchMARL tasks (``vmas/drones``), and what a task
brings beside its env (:func:`extras_for`: football's goals callback).

BenchMARL finds a task by name in ``task_config_registry`` and builds its env with
``VmasEnv(scenario=name)``, which only knows VMAS's built-in scenarios. :func:`register` adds
our names to the registry (their configs are read from ``collabmarl/conf/task/vmas``) and
:func:`scenario_for` gives the scenario object that ``CollabVmasTask.get_env_fun`` passes to
``VmasEnv`` instead of the name.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from typing import Any

import yaml
from benchmarl.environments import VmasClass, task_config_registry
from benchmarl.environments.common import Task, TaskClass

from collabmarl.scenarios import football

__all__ = [
    "EXTRAS",
    "SCENARIOS",
    "CollabScenarios",
    "TaskExtras",
    "extras_for",
    "scenario_for",
    "task_configs",
]

SCENARIOS = {"drones": "collabmarl.scenarios.drones"}
"""Task name (``vmas/<name>``) to the module holding its VMAS ``Scenario`` class."""


class CollabScenarios(Task):
    """BenchMARL task enum of our VMAS scenarios; configs come from our package."""

    DRONES = None

    @staticmethod
    def associated_class() -> type[TaskClass]:
        return VmasClass

    def get_from_yaml(self, path: str | None = None) -> TaskClass:
        if path is None:
            text = resources.files("collabmarl").joinpath(
                f"conf/task/vmas/{self.name.lower()}.yaml"
            )
            config = yaml.safe_load(text.read_text())
        else:
            with open(path) as f:
                config = yaml.safe_load(f)
        return self.get_task(config=config)


def task_configs() -> dict[str, Task]:
    """BenchMARL's task registry (name to task), with ours (``vmas/drones``, and any other of
    :data:`SCENARIOS`) added: every lookup of a task by name goes through here."""
    for task in list(CollabScenarios.__members__.values()):
        task_config_registry.setdefault(f"vmas/{task.name.lower()}", task)
    return task_config_registry


@dataclass(frozen=True)
class TaskExtras:
    """What a task brings beside its env."""

    callbacks: tuple[type[Any], ...] = ()
    """BenchMARL callbacks that every experiment on the task gets (one instance each)."""
    agents: Callable[[dict[str, Any]], dict[str, int]] | None = None
    """Agents per group read from the task config; None: ``n_agents`` or a 1-env probe."""


EXTRAS = {
    "vmas/football": TaskExtras(
        callbacks=(football.FootballGoals,), agents=football.agents_per_group
    )
}
"""Tasks that bring more than their env, by BenchMARL task name."""


def extras_for(task_name: str) -> TaskExtras:
    """The :class:`TaskExtras` of ``task_name`` (such as ``vmas/football``); none for others."""
    return EXTRAS.get(task_name.lower(), TaskExtras())


def scenario_for(name: str) -> Any | None:
    """A fresh VMAS scenario object for one of our task names (``DRONES``), else None."""
    import importlib

    module = SCENARIOS.get(name.lower())
    return None if module is None else importlib.import_module(module).Scenario()
