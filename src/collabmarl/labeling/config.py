"""The ``coalition`` config group: what COLLAB appends to each agent's observation."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from typing import Any

import yaml

from collabmarl.errors import CollabError
from collabmarl.labeling.spec import Layout, parse_layout

__all__ = ["ENCODINGS", "CoalitionConfig", "coalition_groups"]

ENCODINGS = ("scalar", "onehot")


@dataclass
class CoalitionConfig:
    """COLLAB settings, the twin of ``conf/coalition/*.yaml``."""

    layout: Any = "auto"
    """Coalition per agent: a list such as ``[0,0,1,1]``, ``contiguous:K``, ``roundrobin:K``,
    ``single``, ``individual``, ``none``, or ``auto`` for the task's default
    (``conf/task_coalitions.yaml``)."""

    encoding: str = "scalar"
    """``scalar``: the raw integer label, eq. 3.1 of the paper. ``onehot``: one column per
    coalition."""

    label: bool = True
    """Append the coalition label (the paper's "Lbl.")."""

    aggregate: bool = False
    """Append the mean observation of the agent's coalition (the paper's Table 2 "Aggr.")."""

    name: str | None = None
    """Algorithm name in every output; None derives it from the variant, e.g. ``c-mappo``."""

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

    @property
    def parsed_layout(self) -> Layout:
        if self._parsed is None:
            raise CollabError("coalition.layout=auto has not been resolved for a task yet.")
        return self._parsed

    @property
    def enabled(self) -> bool:
        """Whether COLLAB changes the observation at all."""
        return self._kind != "none" and (self.label or self.aggregate)

    @property
    def _kind(self) -> str:
        # layout=auto stands for a task's default, which is never none or individual
        # (conf/task_coalitions.yaml; a test checks it), so the variant is known before the task.
        return "auto" if self.layout == "auto" else self.parsed_layout[0]

    @property
    def variant(self) -> str:
        """The variant prefix: ``""``, ``c``, ``a``, ``ca`` or ``id`` (one-hot agent ID).

        >>> CoalitionConfig(label=False).variant, CoalitionConfig(aggregate=True).variant
        ('', 'ca')
        """
        if not self.enabled:
            return ""
        if self.label and self._kind == "individual" and self.encoding == "onehot":
            return "ida" if self.aggregate else "id"
        return ("c" if self.label else "") + ("a" if self.aggregate else "")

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
        ``settings``, as ``collab train coalition=GROUP coalition.KEY=VALUE`` composes it."""
        if group not in coalition_groups():
            raise CollabError(
                f"coalition={group!r} is not a coalition group; use one of "
                f"{', '.join(coalition_groups())}."
            )
        return cls(**{**_group_values(group), **settings})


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
