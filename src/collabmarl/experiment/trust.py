"""What a stored run config may select: a check of ``collab_config.yaml`` before anything in it
is imported, composed or built.

A run folder can come from anyone. Its config is read with ``yaml.safe_load``, so the YAML
itself runs nothing, but several of its values choose code further down:

- BenchMARL's ``parse_model_config`` imports the class named by every model key that ends in
  ``class`` (``activation_class``, ``norm_class``, ``layer_class``, ``gnn_class``, ...; at any
  depth, since a ``sequence`` model nests model configs) and calls it with the matching
  ``*_kwargs``. Importing a module can itself run code, so the check must come first.
- OmegaConf resolves ``${...}`` interpolations (``${oc.env:NAME}`` reads the environment),
  and a resolved value can name a class or an algorithm.
- ``_target_`` is Hydra's key for "instantiate this".
- ``choices`` names the task and the algorithm, which pick config groups and registries.
- ``experiment.loggers`` picks logger classes, and ``experiment.wandb_extra_kwargs`` goes to
  ``wandb.init``, whose settings can send the logged data to another host.

:func:`check_stored_config` refuses every value outside what the package ships: the classes of
:data:`ALLOWED_CLASSES`, the registries' names, no interpolation and no ``_target_``. A user who
trusts the run's author opts in with ``--trust-run`` (:data:`collabmarl.runs.TRUST_FLAG`), which
also lets the run's pickles load. What a user types on the command line is theirs and is not
checked here.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import torch

from collabmarl.errors import CollabError, brief
from collabmarl.runs import TRUST_FLAG

__all__ = [
    "ALLOWED_CLASSES",
    "ALLOWED_LOGGERS",
    "ALLOWED_WANDB_KWARGS",
    "check_stored_config",
    "stored_config_problems",
]


_TORCH_NN = (
    # layers
    "Linear",
    "Bilinear",
    "Identity",
    "Conv1d",
    "Conv2d",
    "Conv3d",
    "GRU",
    "LSTM",
    "RNN",
    # activations
    "CELU",
    "ELU",
    "GELU",
    "GLU",
    "Hardsigmoid",
    "Hardswish",
    "Hardtanh",
    "LeakyReLU",
    "LogSigmoid",
    "Mish",
    "PReLU",
    "ReLU",
    "ReLU6",
    "RReLU",
    "SELU",
    "SiLU",
    "Sigmoid",
    "Softplus",
    "Softsign",
    "Tanh",
    "Tanhshrink",
    # norms
    "BatchNorm1d",
    "BatchNorm2d",
    "GroupNorm",
    "InstanceNorm1d",
    "InstanceNorm2d",
    "LayerNorm",
    "RMSNorm",
    # regularisation
    "Dropout",
    "AlphaDropout",
)
_NAMED_ON_PURPOSE = {
    # BenchMARL's gnn model defaults to it (benchmarl/conf/model/layers/gnn.yaml); it needs
    # torch_geometric, which collab-marl does not install.
    "torch_geometric.nn.conv.GraphConv": "BenchMARL's gnn default",
}


def _torch_nn_paths() -> frozenset[str]:
    """``torch.nn.X`` and its defining module's path (``torch.nn.modules.activation.Tanh``)
    for every name of :data:`_TORCH_NN`; each is checked to be a ``torch.nn.Module``."""
    paths = set()
    for name in _TORCH_NN:
        cls = getattr(torch.nn, name)
        assert isinstance(cls, type) and issubclass(cls, torch.nn.Module), name
        paths |= {f"torch.nn.{name}", f"{cls.__module__}.{cls.__qualname__}"}
    return frozenset(paths)


ALLOWED_CLASSES: frozenset[str] = _torch_nn_paths() | frozenset(_NAMED_ON_PURPOSE)
"""Every class a stored model config may name: torch.nn layers, activations and norms, and
BenchMARL's defaults. One list, for every ``*class`` key of every model and critic model."""

ALLOWED_LOGGERS = frozenset({"csv", "tensorboard", "wandb", "mlflow"})
"""The loggers a stored ``experiment.loggers`` may name (docs/loggers.md)."""
ALLOWED_WANDB_KWARGS = frozenset({"entity", "group", "job_type", "name", "notes", "tags", "mode"})
"""Keys a stored ``experiment.wandb_extra_kwargs`` may set: labels of the run, never where it
is sent (``base_url``, ``settings``, ``host``) or what runs."""

_MODEL_GROUPS = ("model", "critic_model")


def stored_config_problems(data: Mapping[str, Any]) -> list[str]:
    """Every value of a parsed ``collab_config.yaml`` that would select code the package does
    not ship, as ``key: value (reason)``; empty when the config only uses what it ships.

    >>> stored_config_problems({"model": {"name": "mlp", "activation_class": "torch.nn.Tanh"}})
    []
    >>> stored_config_problems({"model": {"name": "mlp", "activation_class": "os.system"}})
    ["model.activation_class: 'os.system' (not a class collab-marl allows)"]
    """
    from benchmarl.algorithms import algorithm_config_registry
    from benchmarl.models import model_config_registry

    from collabmarl.scenarios.registry import task_configs

    problems = []
    for key, value in _leaves(data):
        last = key.rsplit(".", 1)[-1]
        if last == "_target_":
            problems.append(f"{key}: {brief(value)} (Hydra would instantiate it)")
        elif isinstance(value, str) and "${" in value:
            problems.append(f"{key}: {brief(value)} (an interpolation, resolved when read)")
        elif (
            last.endswith("class")
            and value is not None
            and not (isinstance(value, str) and value in ALLOWED_CLASSES)
        ):
            problems.append(f"{key}: {brief(value)} (not a class collab-marl allows)")
    for group in _MODEL_GROUPS:
        for key, name in _model_names(data.get(group), group):
            if not isinstance(name, str) or name not in model_config_registry:
                problems.append(f"{key}: {brief(name)} (not a BenchMARL model)")
    choices = data.get("choices")
    if isinstance(choices, Mapping):
        algorithm, task = choices.get("algorithm"), choices.get("task")
        if algorithm is not None and (
            not isinstance(algorithm, str) or algorithm not in algorithm_config_registry
        ):
            problems.append(f"choices.algorithm: {brief(algorithm)} (not a BenchMARL algorithm)")
        if task is not None and (not isinstance(task, str) or task not in task_configs()):
            problems.append(f"choices.task: {brief(task)} (not a task collab-marl builds)")
    experiment = data.get("experiment")
    if isinstance(experiment, Mapping):
        loggers = experiment.get("loggers") or []
        for i, logger in enumerate(loggers if isinstance(loggers, list) else [loggers]):
            if not isinstance(logger, str) or logger not in ALLOWED_LOGGERS:
                problems.append(f"experiment.loggers[{i}]: {brief(logger)} (not a logger)")
        extra = experiment.get("wandb_extra_kwargs") or {}
        if not isinstance(extra, Mapping):
            problems.append(f"experiment.wandb_extra_kwargs: {brief(extra)} (not a mapping)")
        for name, value in extra.items() if isinstance(extra, Mapping) else ():
            if name not in ALLOWED_WANDB_KWARGS:
                problems.append(
                    f"experiment.wandb_extra_kwargs.{name}: {brief(value)} (a wandb.init "
                    "setting beyond the run's labels)"
                )
    return problems


def check_stored_config(data: Mapping[str, Any], path: str | Path, *, trust: bool) -> None:
    """Refuse a stored config that selects code the package does not ship, unless ``trust``.

    Raises:
        CollabError: naming the file, each key and value, and ``--trust-run``.
    """
    if trust:
        return
    problems = stored_config_problems(data)
    if not problems:
        return
    more = f"; and {len(problems) - 8} more" if len(problems) > 8 else ""
    shown = "; ".join(problems[:8]) + more
    raise CollabError(
        f"{path} selects code that collab-marl does not ship, and a run folder may come from "
        f"anyone, so nothing in it was imported or run: {shown}. If you trust whoever made "
        f"this run, pass {TRUST_FLAG} to load it as it is."
    )


def _leaves(data: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """``(dotted.key, value)`` for every mapping entry at any depth, lists indexed as ``[i]``;
    mappings and lists are yielded too, so that a ``_target_`` holding a mapping is seen."""
    if isinstance(data, Mapping):
        for key, value in data.items():
            name = f"{prefix}.{key}" if prefix else str(key)
            yield name, value
            yield from _leaves(value, name)
    elif isinstance(data, list):
        for i, value in enumerate(data):
            name = f"{prefix}[{i}]"
            if not isinstance(value, Mapping | list):
                yield name, value
            yield from _leaves(value, name)


def _model_names(model: Any, prefix: str) -> Iterator[tuple[str, Any]]:
    """``(key, name)`` of a model config's ``name``, or of every layer's for a sequence model
    (``layers: {l1: {...}, l2: {...}}``), as BenchMARL's ``load_model_config_from_hydra``
    reads them."""
    if not isinstance(model, Mapping):
        return
    layers = model.get("layers")
    if isinstance(layers, Mapping):
        for key, layer in layers.items():
            yield from _model_names(layer, f"{prefix}.layers.{key}")
    elif "name" in model:
        yield f"{prefix}.name", model["name"]
