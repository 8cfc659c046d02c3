"""The ``coalition`` config group: what COLLAB appends to each agent's observation."""

from __future__ import annotations

import contextlib
import copy
import json
from collections.abc import Iterator, Mapping
from dataclasses import asdict, dataclass, field, fields
from functools import cache
from importlib import resources
from typing import Any

import numpy as np
import yaml

from collabmarl.entropy.graph_config import GraphConfig
from collabmarl.errors import CollabError
from collabmarl.labeling.spec import (
    DYNAMIC_LAYOUTS,
    MAX_LABEL,
    Layout,
    parse_layout,
    resolve_labels,
)

__all__ = ["ENCODINGS", "CoalitionConfig", "DynamicConfig", "coalition_groups"]

ENCODINGS = ("scalar", "onehot")

_GRAPH_DEFAULTS = GraphConfig(alpha=100.0, tau=0.5, window=25)
"""The interaction graph a dynamic layout measures: the gaussian kernel at a length scale of
0.1 (alpha=100, about VMAS agents' spacing), edges above 0.5, aggregated over the last 25 frames
of each measuring episode. Tuned on label-off policies (``docs/paper-notes.md`` §14)."""


@dataclass(frozen=True)
class DynamicConfig:
    """How a dynamic layout (``se``, ``shuffle``) relabels during training, the twin of the
    ``dynamic`` block of ``conf/coalition/se.yaml`` (``docs/paper-notes.md`` §14)."""

    start: Any = "single"
    """Labels until the first update: any static layout (``single``, ``contiguous:K``, a
    list...), within the ``max_coalitions`` labels."""

    interval: int = 5
    """Relabel after every ``interval`` training iterations."""

    episodes: int = 4
    """Episodes rolled out (in parallel) to measure the interaction graph."""

    steps: int | None = None
    """Steps of each measuring episode; None: the task's ``max_steps``."""

    deterministic: bool = True
    """Roll out the policy's deterministic actions (its mode); false: sample, as in
    collection."""

    max_coalitions: int = 4
    """K, the most coalitions: labels lie in 0..K-1 and the one-hot width is K for the whole
    run."""

    graph: Any = _GRAPH_DEFAULTS
    """The interaction graph (:class:`~collabmarl.entropy.GraphConfig`, or a mapping of its
    fields): kernel, alpha, beta, gamma, eps, tau, window (frames at the end of each episode),
    reduce."""

    def __post_init__(self) -> None:
        where = "coalition.dynamic"
        with _as_start():
            start = parse_layout(self.start)
        if start[0] in ("none", *DYNAMIC_LAYOUTS):
            raise CollabError(
                f"{where}.start={self.start!r} is not a static layout; start from single, "
                "contiguous:K, roundrobin:K, individual or a list such as [0,0,1,1]."
            )
        for key in ("interval", "episodes", "max_coalitions"):
            _check_count(f"{where}.{key}", getattr(self, key))
        if self.max_coalitions > MAX_LABEL + 1:
            raise CollabError(
                f"{where}.max_coalitions={self.max_coalitions} is above {MAX_LABEL + 1}, the "
                "most labels a layout has; use fewer coalitions."
            )
        if self.steps is not None:
            _check_count(f"{where}.steps", self.steps)
        if not isinstance(self.deterministic, bool):
            raise CollabError(
                f"{where}.deterministic={self.deterministic!r} is not a boolean; use true or false."
            )
        object.__setattr__(self, "graph", _graph_config(self.graph))
        if self.steps is not None:
            self.rollout_steps(self.steps)

    @classmethod
    def from_value(cls, value: Any) -> DynamicConfig:
        """A DynamicConfig from None (the defaults), itself, or a mapping of its fields."""
        if value is None:
            return cls()
        if isinstance(value, DynamicConfig):
            return value
        return cls(**_options(cls, value, "coalition.dynamic", "a dynamic-layout", "interval: 5"))

    def rollout_steps(self, max_steps: int) -> int:
        """Steps of each measuring episode for a task of ``max_steps``, checked against the
        graph's window (frames at the end of the episode).

        >>> DynamicConfig(steps=30).rollout_steps(100)
        30
        """
        steps = max_steps if self.steps is None else self.steps
        if self.graph.window > steps:
            given = "coalition.dynamic.steps" if self.steps is not None else "the task's max_steps"
            raise CollabError(
                f"coalition.dynamic.graph.window={self.graph.window} is longer than the "
                f"rollout's {steps} steps ({given}); use a window of at most {steps} frames or "
                "more steps."
            )
        return steps


@contextlib.contextmanager
def _as_start() -> Iterator[None]:
    """Layout errors, which name ``coalition.layout``, renamed for ``coalition.dynamic.start``."""
    try:
        yield
    except CollabError as err:
        raise CollabError(
            str(err).replace("coalition.layout=", "coalition.dynamic.start=", 1)
        ) from None


def _options(cls: type, value: Any, where: str, what: str, example: str) -> dict[str, Any]:
    """``value`` as keyword arguments of the dataclass ``cls``: a mapping of its fields only."""
    if not isinstance(value, Mapping):
        raise CollabError(f"{where}={value!r} must be a mapping such as {{{example}}}.")
    known = {f.name for f in fields(cls)}
    unknown = sorted(str(k) for k in value if k not in known)
    if unknown:
        raise CollabError(
            f"{where}.{unknown[0]} is not {what} option; use one of {', '.join(sorted(known))}."
        )
    return {str(k): v for k, v in value.items()}


def _check_count(where: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise CollabError(f"{where}={value!r} must be an integer of at least 1.")


def _graph_config(value: Any) -> GraphConfig:
    if isinstance(value, GraphConfig):
        return value
    given = _options(GraphConfig, value, "coalition.dynamic.graph", "a graph", "tau: 0.1")
    try:  # GraphConfig's messages start with the field, e.g. "tau=-1 must be ..."
        return GraphConfig(**{**asdict(_GRAPH_DEFAULTS), **given})
    except CollabError as err:
        raise CollabError(f"coalition.dynamic.graph.{err}") from None


@dataclass
class CoalitionConfig:
    """COLLAB settings, the twin of ``conf/coalition/*.yaml``."""

    layout: Any = "auto"
    """Coalition per agent: a list such as ``[0,0,1,1]``, ``contiguous:K``, ``roundrobin:K``,
    ``single``, ``individual``, ``none``, ``auto`` for the task's default
    (``conf/task_coalitions.yaml``), a dynamic layout: ``se`` (structural-entropy
    communities, updated during training) or ``shuffle`` (its random control), or a mapping
    of agent group to static layout, such as ``{agent: contiguous:2, adversary: single}``."""

    encoding: str = "scalar"
    """``scalar``: the raw integer label, eq. 3.1 of the paper. ``onehot``: one column per
    coalition."""

    label: bool = True
    """Append the coalition label (the paper's "Lbl.")."""

    aggregate: bool = False
    """Append the mean observation of the agent's coalition (the paper's Table 2 "Aggr.")."""

    name: str | None = None
    """Algorithm name in every output; None derives it from the variant, e.g. ``c-mappo``."""

    dynamic: Any = None
    """How a dynamic layout relabels: a :class:`DynamicConfig` or a mapping of its fields
    (``conf/coalition/se.yaml``); None with a dynamic layout takes its defaults. Static layouts
    take none."""

    _parsed: Layout | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.encoding not in ENCODINGS:
            raise CollabError(
                f"coalition.encoding={self.encoding!r} is unknown; use one of {list(ENCODINGS)}."
            )
        for key in ("label", "aggregate"):
            if not isinstance(getattr(self, key), bool):
                raise CollabError(
                    f"coalition.{key}={getattr(self, key)!r} is not a boolean; use true or false."
                )
        if self.layout != "auto":
            self._parsed = parse_layout(self.layout)
        if self.is_dynamic:
            self.dynamic = DynamicConfig.from_value(self.dynamic)
        elif self.dynamic is not None:
            raise CollabError(
                f"coalition.dynamic is set but coalition.layout={self.layout!r} is static; use "
                f"coalition.layout={DYNAMIC_LAYOUTS[0]} or {DYNAMIC_LAYOUTS[1]} (coalition=se, "
                "coalition=shuffle), or drop coalition.dynamic."
            )

    @property
    def parsed_layout(self) -> Layout:
        if self._parsed is None:
            raise CollabError("coalition.layout=auto has not been resolved for a task yet.")
        return self._parsed

    @property
    def is_dynamic(self) -> bool:
        """Whether the labels change during training (``layout=se`` or ``shuffle``)."""
        return self._kind in DYNAMIC_LAYOUTS

    @property
    def dynamic_config(self) -> DynamicConfig:
        """The settings of a dynamic layout."""
        if not isinstance(self.dynamic, DynamicConfig):
            raise CollabError(f"coalition.layout={self.layout!r} is not a dynamic layout.")
        return self.dynamic

    @property
    def start_layout(self) -> Layout:
        """The layout the labels start from: ``dynamic.start`` for a dynamic layout, else the
        layout itself."""
        if self.is_dynamic:
            return parse_layout(self.dynamic_config.start)
        return self.parsed_layout

    @property
    def n_coalitions(self) -> int | None:
        """The one-hot width when it is fixed (K of a dynamic layout), else None (the largest
        label + 1)."""
        return self.dynamic_config.max_coalitions if self.is_dynamic else None

    def initial_labels(self, n_agents: int, *, group: str = "agents") -> np.ndarray | None:
        """Labels ``[n_agents]`` a run starts from (None for ``layout=none``).

        >>> CoalitionConfig(layout="contiguous:2").initial_labels(4).tolist()
        [0, 0, 1, 1]
        >>> CoalitionConfig(layout="se").initial_labels(3).tolist()
        [0, 0, 0]
        """
        with _as_start() if self.is_dynamic else contextlib.nullcontext():
            labels = resolve_labels(self.start_layout, n_agents, group=group)
        k = self.n_coalitions
        if labels is not None and k is not None and int(labels.max()) >= k:
            raise CollabError(
                f"coalition.dynamic.start={self.dynamic_config.start!r} gives label "
                f"{int(labels.max())} for group '{group}', but coalition.dynamic.max_coalitions="
                f"{k} allows labels 0..{k - 1}; raise max_coalitions or start from fewer "
                "coalitions."
            )
        return labels

    @property
    def enabled(self) -> bool:
        """Whether COLLAB changes the observation at all."""
        return self._kind != "none" and (self.label or self.aggregate)

    @property
    def _kind(self) -> str:
        # layout=auto stands for a task's default, which is never none or individual, nor holds
        # them (conf/task_coalitions.yaml; a test checks it), so the variant is known before
        # the task. A per-group layout ("groups") is a c variant.
        return "auto" if self.layout == "auto" else self.parsed_layout[0]

    @property
    def variant(self) -> str:
        """The variant prefix: ``""``, ``c``, ``a``, ``ca`` or ``id`` (one-hot agent ID); for a
        dynamic layout its name stands for the label: ``se`` (label), ``sea`` (label and
        aggregate), ``ase`` (aggregate only), and the same with ``shuffle``.

        >>> CoalitionConfig(label=False).variant, CoalitionConfig(aggregate=True).variant
        ('', 'ca')
        >>> CoalitionConfig(layout="se").variant, CoalitionConfig(layout="shuffle").variant
        ('se', 'shuffle')
        """
        if not self.enabled:
            return ""
        if self.is_dynamic:
            kind = self._kind
            return (
                (kind if self.label else "")
                + ("a" if self.aggregate else "")
                + ("" if self.label else kind)
            )
        if self.label and self._kind == "individual" and self.encoding == "onehot":
            return "ida" if self.aggregate else "id"
        return ("c" if self.label else "") + ("a" if self.aggregate else "")

    def hparams(
        self, n_agents: Mapping[str, int] | None = None
    ) -> dict[str, bool | int | float | str]:
        """The settings as flat ``coalition_*`` scalars, which every logger takes as
        hyper-parameters (TensorBoard's hparams, MLflow's params, wandb's config); a layout, a
        label list or None is written as JSON. With ``n_agents`` (agents per group) and a
        layout resolved for the task (not ``auto``), the labels each group starts from too.

        >>> CoalitionConfig(layout="contiguous:2").hparams({"agents": 4})
        ... # doctest: +NORMALIZE_WHITESPACE
        {'coalition_variant': 'c', 'coalition_layout': 'contiguous:2',
         'coalition_encoding': 'scalar', 'coalition_label': True, 'coalition_aggregate': False,
         'coalition_labels_agents': '[0, 0, 1, 1]'}
        >>> CoalitionConfig(layout="se").hparams()["coalition_dynamic_graph_tau"]
        0.5
        """
        values: dict[str, Any] = {
            "variant": self.variant or "none",
            "layout": self.layout,
            "encoding": self.encoding,
            "label": self.label,
            "aggregate": self.aggregate,
        }
        if self.name is not None:
            values["name"] = self.name
        if self.is_dynamic:
            dynamic = asdict(self.dynamic_config)
            graph = dynamic.pop("graph")
            values.update({f"dynamic_{k}": v for k, v in dynamic.items()})
            values.update({f"dynamic_graph_{k}": v for k, v in graph.items()})
        for group, n in (n_agents or {}).items() if self.layout != "auto" else ():
            labels = self.initial_labels(n, group=group)
            if labels is not None:
                values[f"labels_{group}"] = labels.tolist()
        return {
            f"coalition_{key}": value
            if isinstance(value, bool | int | float | str)
            else json.dumps(value)
            for key, value in values.items()
        }

    def algorithm_name(self, base: str) -> str:
        """Name that every output carries, e.g. ``c-mappo`` for base ``mappo``.

        >>> CoalitionConfig(layout="contiguous:2").algorithm_name("mappo")
        'c-mappo'
        >>> CoalitionConfig(layout="none").algorithm_name("mappo")
        'mappo'
        """
        if self.name:
            return self.name
        return f"{self.variant}-{base}" if self.variant else base

    @classmethod
    def from_group(cls, group: str, **settings: Any) -> CoalitionConfig:
        """The config of a ``coalition=`` group (``conf/coalition/<group>.yaml``), then
        ``settings``, as ``collab train coalition=GROUP coalition.KEY=VALUE`` composes it; a
        dotted key such as ``dynamic.interval`` sets one field of a nested block.

        >>> CoalitionConfig.from_group("se", **{"dynamic.interval": 5}).dynamic_config.interval
        5
        """
        if group not in coalition_groups():
            raise CollabError(
                f"coalition={group!r} is not a coalition group; use one of "
                f"{', '.join(coalition_groups())}."
            )
        values = copy.deepcopy(_group_values(group))
        for key, value in settings.items():
            *parents, last = key.split(".")
            node = values
            for part in parents:
                if not isinstance(node.get(part), dict):
                    node[part] = {}
                node = node[part]
            node[last] = value
        return cls(**values)


@cache
def coalition_groups() -> tuple[str, ...]:
    """The ``coalition=`` groups: the files of ``conf/coalition/``."""
    folder = resources.files("collabmarl.conf") / "coalition"
    return tuple(sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml")))


@cache
def _group_values(group: str) -> dict[str, Any]:
    text = (resources.files("collabmarl.conf") / "coalition" / f"{group}.yaml").read_text()
    values = yaml.safe_load(text) or {}
    merged: dict[str, Any] = {}
    for parent in values.pop("defaults", []):  # Hydra's defaults list: parents, then _self_
        merged.update(values if parent == "_self_" else _group_values(parent))
    return merged if merged else values
