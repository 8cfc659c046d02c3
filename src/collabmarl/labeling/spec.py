"""Coalition layouts: from a spec string or list to one integer label per agent.

The paper (eq. 3.1) gives agent j of coalition C_i the label i. It never says how agents are
split, so a layout names the split:

======================  ==============================================  ======================
layout                  labels for n = 5                                 meaning
======================  ==============================================  ======================
``[0, 0, 1, 1, 2]``     as written                                       explicit
``contiguous:K``        ``contiguous:2`` -> ``[0, 0, 0, 1, 1]``          K blocks of neighbours
``roundrobin:K``        ``roundrobin:2`` -> ``[0, 1, 0, 1, 0]``          agent j in j mod K
``single``              ``[0, 0, 0, 0, 0]``                              one coalition
``individual``          ``[0, 1, 2, 3, 4]``                              one per agent
``none``                no labels                                        COLLAB off
``se``                  ``coalition.dynamic.start``, then relabeled      structural entropy
``shuffle``             ``coalition.dynamic.start``, then relabeled      its random control
``{g1: L1, g2: L2}``    layout L1 for agent group g1, L2 for g2          one per group
======================  ==============================================  ======================

A layout other than a mapping applies to every agent group of a task on its own. A mapping
gives each group its own static layout, for tasks whose groups differ in size (PettingZoo's
``simple_adversary`` has one adversary and two good agents); it must name every group.

``se`` and ``shuffle`` are the dynamic layouts: their labels change during training
(:mod:`collabmarl.labeling.dynamic`), so :func:`resolve_labels` gives none for them; a run starts
from ``coalition.dynamic.start`` (:attr:`~collabmarl.labeling.config.CoalitionConfig.start_layout`).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from collabmarl.errors import CollabError, brief

__all__ = [
    "DYNAMIC_LAYOUTS",
    "LAYOUT_NAMES",
    "MAX_AGENTS",
    "MAX_LABEL",
    "Layout",
    "parse_labels",
    "parse_layout",
    "resolve_labels",
]

MAX_LABEL = 9_999
"""Largest coalition label (the one-hot width is ``max(label) + 1``)."""
MAX_AGENTS = 1_000_000
"""Most agents a layout is resolved for."""

DYNAMIC_LAYOUTS = ("se", "shuffle")
"""Layouts whose labels change during training (``docs/paper-notes.md`` §14)."""
LAYOUT_NAMES = (
    "contiguous:K", "roundrobin:K", "single", "individual", "none", *DYNAMIC_LAYOUTS,
    "[l0, l1, ...]", "{group: layout, ...}",
)  # fmt: skip
_VALID = (
    "a list of non-negative integers such as [0,0,1,1], "
    + ", ".join(repr(name) for name in LAYOUT_NAMES[:-2])
    + ", or a layout per agent group such as {agent: 'contiguous:2', adversary: single}"
)

Layout = tuple[str, Any]
"""A parsed layout: ``(kind, arg)``, with kind one of explicit, contiguous, roundrobin, single,
individual, none, se, shuffle, groups; arg is K, the explicit labels, ``((group, Layout), ...)``
for groups, or None."""


def parse_layout(layout: object) -> Layout:
    """Parse a layout spec without knowing the number of agents.

    Catches every error that needs no env: unknown names, bad K, negative or non-integer labels.

    >>> parse_layout("contiguous:2")
    ('contiguous', 2)
    >>> parse_layout([0, 0, 1, 1])
    ('explicit', (0, 0, 1, 1))
    >>> parse_layout("[1, 0]")
    ('explicit', (1, 0))
    >>> parse_layout({"agent": "contiguous:2", "adversary": "single"})
    ('groups', (('adversary', ('single', None)), ('agent', ('contiguous', 2))))
    """
    where = f"coalition.layout={_brief(layout)}"
    if isinstance(layout, Mapping):
        return _parse_groups(layout, where)
    if isinstance(layout, str):
        text = layout.strip()
        if text.startswith("["):
            items = [s.strip() for s in text.strip("[]").split(",") if s.strip()]
            return parse_layout([_parse_int(s, where) for s in items])
        if text in ("single", "individual", "none", *DYNAMIC_LAYOUTS):
            return (text, None)
        match = re.fullmatch(r"(contiguous|roundrobin):(-?\w+)", text)
        if match is None:
            raise CollabError(f"{where} is not a known layout; use {_VALID}.")
        k = _parse_int(match.group(2), where)
        if k < 1:
            raise CollabError(f"{where} asks for K={k} coalitions; K must be at least 1.")
        return (match.group(1), k)
    if isinstance(layout, Sequence) and not isinstance(layout, bytes):
        if len(layout) == 0:
            raise CollabError(f"{where} is an empty list; give one label per agent.")
        labels = []
        for value in layout:
            if isinstance(value, bool) or not isinstance(value, int | np.integer):
                if isinstance(value, float) and value.is_integer():
                    value = int(value)
                else:
                    raise CollabError(
                        f"{where} holds the label {value!r}, which is not an integer; "
                        "labels are coalition indices 0, 1, 2, ..."
                    )
            if value < 0:
                raise CollabError(
                    f"{where} holds the negative label {value}; labels are coalition indices "
                    "0, 1, 2, ..."
                )
            if value > MAX_LABEL:
                raise CollabError(
                    f"{where} holds the label {_brief(value)}, above the largest, {MAX_LABEL}; "
                    "number the coalitions 0, 1, 2, ..."
                )
            labels.append(int(value))
        return ("explicit", tuple(labels))
    raise CollabError(f"{where} has type {type(layout).__name__}; use {_VALID}.")


def _parse_groups(layout: Mapping[Any, Any], where: str) -> Layout:
    """A static layout per agent group, in the order of the group names."""
    if not layout:
        raise CollabError(f"{where} is an empty mapping; give a layout for each agent group.")
    groups = []
    for group in sorted(layout, key=str):
        inner = parse_layout(layout[group])
        if inner[0] in ("none", "groups", *DYNAMIC_LAYOUTS):
            raise CollabError(
                f"{where} gives group {str(group)!r} the layout {_show(inner)}; a group's layout "
                "must be static and fixed: single, individual, contiguous:K, roundrobin:K or a "
                "list."
            )
        groups.append((str(group), inner))
    return ("groups", tuple(groups))


def resolve_labels(layout: Layout, n_agents: int, *, group: str = "agents") -> np.ndarray | None:
    """Labels ``[n_agents]`` (int64) for a parsed layout, or None for ``none``.

    Explicit labels are kept as given (0-based, eq. 3.1 of the paper); gaps such as ``[0, 2]``
    are allowed, and the one-hot width is then ``max(label) + 1``.

    >>> resolve_labels(("contiguous", 2), 5).tolist()
    [0, 0, 0, 1, 1]
    >>> resolve_labels(("roundrobin", 2), 5).tolist()
    [0, 1, 0, 1, 0]
    """
    kind, arg = layout
    if isinstance(n_agents, bool) or not isinstance(n_agents, int | np.integer):
        raise CollabError(f"n_agents={n_agents!r} must be an integer number of agents")
    if not 1 <= n_agents <= MAX_AGENTS:
        raise CollabError(
            f"group '{group}' has n_agents={n_agents}; a layout needs 1 to {MAX_AGENTS:,} agents"
        )
    if kind == "none":
        return None
    where = f"coalition.layout={_show(layout)}"
    if kind == "groups":
        per_group = dict(arg)
        if group not in per_group:
            raise CollabError(
                f"{where} gives no layout for group '{group}' (it names "
                f"{', '.join(per_group)}); give a layout for every agent group."
            )
        return resolve_labels(per_group[group], n_agents, group=group)
    if kind in DYNAMIC_LAYOUTS:
        raise CollabError(
            f"{where} has no fixed labels: it starts from coalition.dynamic.start and relabels "
            "during training; resolve CoalitionConfig.start_layout instead."
        )
    if kind == "explicit":
        assert isinstance(arg, tuple)
        if len(arg) != n_agents:
            raise CollabError(
                f"{where} has {len(arg)} labels but group '{group}' has {n_agents} agents; "
                f"give exactly {n_agents} labels."
            )
        return np.asarray(arg, dtype=np.int64)
    if kind == "single":
        return np.zeros(n_agents, dtype=np.int64)
    if kind == "individual":
        return np.arange(n_agents, dtype=np.int64)
    assert isinstance(arg, int)
    if arg > n_agents:
        raise CollabError(
            f"{where} asks for {arg} coalitions but group '{group}' has only {n_agents} agents; "
            f"use K between 1 and {n_agents}."
        )
    if kind == "contiguous":
        blocks = np.array_split(np.arange(n_agents), arg)
        return np.concatenate([np.full(len(b), i) for i, b in enumerate(blocks)]).astype(np.int64)
    if kind == "roundrobin":
        return (np.arange(n_agents) % arg).astype(np.int64)
    raise AssertionError(f"unreachable layout kind {kind}")


def _parse_int(text: str, where: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise CollabError(
            f"{where}: {_brief(text)} is not an integer; labels and K are integers."
        ) from None


def _brief(value: object) -> str:
    """``repr(value)`` cut to 80 characters; a huge integer by its size."""
    if isinstance(value, int) and abs(value) >= 10**15:
        return f"{'-' if value < 0 else ''}2**{abs(value).bit_length() - 1}-ish"
    return brief(value, 80)


def _show(layout: Layout) -> str:
    kind, arg = layout
    if kind == "explicit":
        return "[" + ",".join(str(a) for a in arg) + "]"
    if kind == "groups":
        return "{" + ",".join(f"{group}:{_show(inner)}" for group, inner in arg) + "}"
    return kind if arg is None else f"{kind}:{arg}"


def parse_labels(text: str | None) -> list[int] | None:
    """A label per agent from ``"0,0,1,1"`` (the ``--labels`` option of ``collab entropy`` and
    ``collab render``); None when absent.

    >>> parse_labels("0,0,1,1")
    [0, 0, 1, 1]
    """
    if text is None:
        return None
    try:
        return [int(v) for v in text.split(",")]
    except ValueError as exc:
        raise CollabError(f"--labels={text!r} must be comma-separated ints, e.g. 0,0,1,1") from exc
