"""collab-marl's own VMAS scenarios as BenchMARL tasks (``vmas/drones``).

BenchMARL finds a task by name in ``task_config_registry`` and builds its env with
``VmasEnv(scenario=name)``, which only knows VMAS's built-in scenarios. :func:`register` adds
our names to the registry (their configs are read from ``collabmarl/conf/task/vmas``) and
:func:`scenario_for` gives the scenario object that ``CollabVmasTask.get_env_fun`` passes to
``VmasEnv`` instead of the name.
"""

from __future__ import annotations

from importlib import resources
from typing import Any

import yaml
from benchmarl.environments import VmasClass, task_config_registry
from benchmarl.environments.common import Task, TaskClass

__all__ = ["CollabScenarios", "SCENARIOS", "register", "scenario_for"]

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


def register() -> None:
    """Put ``vmas/drones`` (and any other of :data:`SCENARIOS`) in BenchMARL's registry."""
    for task in list(CollabScenarios.__members__.values()):
        task_config_registry.setdefault(f"vmas/{task.name.lower()}", task)


def scenario_for(name: str) -> Any | None:
    """A fresh VMAS scenario object for one of our task names (``DRONES``), else None."""
    import importlib

    module = SCENARIOS.get(name.lower())
    return None if module is None else importlib.import_module(module).Scenario()
