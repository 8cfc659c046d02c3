"""The label history of a run with a dynamic layout: ``RUN/coalitions.jsonl``, read strictly,
and what it says (``collab report``'s label-history figures, ``collab render``'s labels).

:class:`~collabmarl.experiment.relabel.Relabel` appends one line per update
(:data:`~collabmarl.runs.COALITIONS_FILE`)::

    {"iteration": 3, "frames": 800, "layout": "se",
     "groups": {"agents": {"labels": [0, 0, 1, 1], "communities": [0, 0, 1, 2], "h2": 1.9,
                           "n_coalitions": 2, "changed": 2, "nmi": 0.4}}}

The file is the user's: :func:`read_history` reads it as JSON only (never a pickle) and checks
every value, and each line against the one before it, before any of it is used. A damaged file
raises a :class:`~collabmarl.errors.CollabError` naming the file, the line and the value.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from collabmarl.errors import CollabError, brief
from collabmarl.labeling.spec import MAX_AGENTS, MAX_LABEL
from collabmarl.runs import COALITIONS_FILE, read_jsonl

__all__ = [
    "GroupHistory",
    "GroupUpdate",
    "LabelUpdate",
    "group_history",
    "labels_in_force",
    "read_history",
]

_NMI_SLACK = 1e-9
"""How far outside [0, 1] a stored NMI may lie (floating-point rounding)."""


@dataclass(frozen=True)
class GroupUpdate:
    """One group's entry in one line of the history (the fields of
    :class:`~collabmarl.labeling.dynamic.CoalitionUpdate`)."""

    labels: tuple[int, ...]
    communities: tuple[int, ...]
    h2: float
    n_coalitions: int
    changed: int
    nmi: float


@dataclass(frozen=True)
class LabelUpdate:
    """One line of the history: the labels set at the end of training iteration ``iteration``,
    when the run had collected ``frames`` frames."""

    iteration: int
    frames: int
    layout: str
    groups: dict[str, GroupUpdate]


def read_history(run: str | Path) -> list[LabelUpdate]:
    """The label history of the run folder ``run``, oldest update first; [] without the file.

    A torn last line (a writer killed mid-write) is skipped, as :func:`~collabmarl.runs.
    read_jsonl` does. Every other line must hold a whole number ``iteration`` and ``frames``,
    a ``layout`` name, and per group the ``labels`` (0..9999, one per agent), the
    ``communities``, ``h2``, ``n_coalitions`` (the distinct labels), ``changed`` and ``nmi``
    (in [0, 1]). Across lines, iterations and frames must rise, every line must have the same
    groups with the same agents, and ``changed`` must count the agents whose label differs from
    the line before.

    Raises:
        CollabError: naming the file and the line, on any of the above.
    """
    path = Path(run) / COALITIONS_FILE
    history: list[LabelUpdate] = []
    for number, record in enumerate(read_jsonl(path), start=1):
        where = f"{path} line {number}"
        update = _update(record, where)
        if history:
            _follows(history[-1], update, where)
        history.append(update)
    return history


def labels_in_force(history: Sequence[LabelUpdate], frames: int) -> LabelUpdate | None:
    """The update whose labels a run had after ``frames`` frames (a checkpoint's): the last one
    made at or before them; None before the first (the run's starting labels).

    >>> history = [LabelUpdate(0, 200, "se", {}), LabelUpdate(1, 400, "se", {})]
    >>> labels_in_force(history, 399).iteration, labels_in_force(history, 400).iteration
    (0, 1)
    >>> labels_in_force(history, 199) is None
    True
    """
    found = None
    for update in history:
        if update.frames > frames:
            break
        found = update
    return found


@dataclass(frozen=True)
class GroupHistory:
    """One group's labels over a run's updates, and what they say."""

    iterations: np.ndarray
    """[U] the iteration of each update."""
    frames: np.ndarray
    """[U] the frames collected at each update."""
    labels: np.ndarray
    """[U, n_agents] the labels each update set."""
    n_coalitions: np.ndarray
    """[U] distinct labels after each update."""
    changed: np.ndarray
    """[U] agents whose label the update changed."""
    nmi_previous: np.ndarray
    """[U] NMI between each update's labels and the labels before it."""
    nmi_default: np.ndarray | None
    """[U] NMI between each update's labels and ``default`` (None without one)."""
    last_change: int | None
    """Index of the last update that changed a label, after which the labels stayed as they
    were; None when no update changed any."""

    @property
    def settled(self) -> bool:
        """Whether some update after the last change left every label as it was."""
        return self.last_change is None or self.last_change < len(self.frames) - 1


def group_history(history: Sequence[LabelUpdate], group: str, default: Any = None) -> GroupHistory:
    """The history of ``group`` over ``history`` (from :func:`read_history`), with the NMI of
    each update's labels against ``default`` (e.g. the task's hand-set layout), if given.

    >>> h = [LabelUpdate(i, 200 * (i + 1), "se", {"agents": GroupUpdate(lab, lab, 0.0,
    ...      len(set(lab)), c, 1.0)}) for i, (lab, c) in enumerate([((0, 0, 1, 1), 2),
    ...      ((0, 0, 1, 1), 0)])]
    >>> g = group_history(h, "agents", default=[0, 0, 1, 1])
    >>> g.last_change, g.settled, g.nmi_default.tolist()
    (0, True, [1.0, 1.0])
    """
    if not history:
        raise CollabError("group_history needs at least one update; the history is empty")
    if group not in history[0].groups:
        raise CollabError(
            f"the label history has no group {group!r}; its groups are {sorted(history[0].groups)}"
        )
    entries = [u.groups[group] for u in history]
    labels = np.array([e.labels for e in entries], dtype=np.int64)
    nmi_default = None
    if default is not None:
        from collabmarl.entropy import community_nmi  # numba's kernels: import on first use

        reference = np.asarray(default).ravel()
        if reference.size != labels.shape[1]:
            raise CollabError(
                f"the default labels {reference.tolist()} have {reference.size} entries but "
                f"group {group!r} has {labels.shape[1]} agents"
            )
        nmi_default = np.array([community_nmi(row, reference) for row in labels])
    changed = np.array([e.changed for e in entries], dtype=np.int64)
    moved = np.flatnonzero(changed > 0)
    return GroupHistory(
        iterations=np.array([u.iteration for u in history], dtype=np.int64),
        frames=np.array([u.frames for u in history], dtype=np.int64),
        labels=labels,
        n_coalitions=np.array([e.n_coalitions for e in entries], dtype=np.int64),
        changed=changed,
        nmi_previous=np.array([e.nmi for e in entries], dtype=float),
        nmi_default=nmi_default,
        last_change=int(moved[-1]) if moved.size else None,
    )


def _update(record: dict[str, Any], where: str) -> LabelUpdate:
    """One line, every value checked."""
    _keys(record, ("iteration", "frames", "layout", "groups"), where)
    iteration = _whole(record["iteration"], f"{where}: iteration")
    frames = _whole(record["frames"], f"{where}: frames")
    layout = record["layout"]
    if not isinstance(layout, str) or not layout:
        raise CollabError(f"{where}: layout={brief(layout)} is not a layout name such as 'se'")
    groups = record["groups"]
    if not isinstance(groups, dict) or not groups:
        raise CollabError(
            f"{where}: groups={brief(groups)} is not a mapping of agent groups to their labels"
        )
    checked = {g: _group(g, v, f"{where}, group {brief(g)}") for g, v in groups.items()}
    return LabelUpdate(iteration, frames, layout, checked)


def _group(name: str, entry: Any, where: str) -> GroupUpdate:
    if not name:
        raise CollabError(f"{where}: a group has an empty name")
    if not isinstance(entry, dict):
        raise CollabError(f"{where} is a {type(entry).__name__}, not a mapping")
    _keys(entry, ("labels", "communities", "h2", "n_coalitions", "changed", "nmi"), where)
    labels = _indices(entry["labels"], f"{where}: labels")
    communities = _indices(entry["communities"], f"{where}: communities")
    if len(communities) != len(labels):
        raise CollabError(
            f"{where}: communities has {len(communities)} entries but labels has {len(labels)}; "
            "both give one value per agent"
        )
    h2 = _number(entry["h2"], f"{where}: h2")
    if h2 < 0:
        raise CollabError(f"{where}: h2={h2!r} is negative; an entropy is at least 0 bits")
    n_coalitions = _whole(entry["n_coalitions"], f"{where}: n_coalitions")
    if n_coalitions != len(set(labels)):
        raise CollabError(
            f"{where}: n_coalitions={n_coalitions} but the labels {brief(list(labels))} have "
            f"{len(set(labels))} distinct values"
        )
    changed = _whole(entry["changed"], f"{where}: changed")
    if changed > len(labels):
        raise CollabError(
            f"{where}: changed={changed} is more than the group's {len(labels)} agents"
        )
    nmi = _number(entry["nmi"], f"{where}: nmi")
    if not -_NMI_SLACK <= nmi <= 1 + _NMI_SLACK:
        raise CollabError(f"{where}: nmi={nmi!r} is outside [0, 1]")
    return GroupUpdate(labels, communities, h2, n_coalitions, changed, nmi)


def _follows(before: LabelUpdate, update: LabelUpdate, where: str) -> None:
    """Check ``update`` against the line before it."""
    if update.iteration <= before.iteration or update.frames <= before.frames:
        raise CollabError(
            f"{where}: iteration {update.iteration} at {update.frames} frames does not come "
            f"after the line before it (iteration {before.iteration}, {before.frames} frames); "
            "updates must be in training order"
        )
    if sorted(update.groups) != sorted(before.groups):
        raise CollabError(
            f"{where}: groups {sorted(update.groups)} differ from the line before it, "
            f"{sorted(before.groups)}"
        )
    for name, entry in update.groups.items():
        previous = before.groups[name].labels
        if len(entry.labels) != len(previous):
            raise CollabError(
                f"{where}: group {name!r} has {len(entry.labels)} labels but {len(previous)} "
                "on the line before it"
            )
        moved = sum(a != b for a, b in zip(entry.labels, previous, strict=True))
        if entry.changed != moved:
            raise CollabError(
                f"{where}: group {name!r} has changed={entry.changed}, but {moved} agent(s) "
                "have another label than on the line before it"
            )


def _keys(record: dict[str, Any], keys: tuple[str, ...], where: str) -> None:
    missing = [k for k in keys if k not in record]
    if missing:
        raise CollabError(f"{where} lacks {', '.join(missing)}; it needs {', '.join(keys)}")


def _whole(value: Any, where: str) -> int:
    """A whole number >= 0 (JSON integers only, not booleans)."""
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 2**62:
        raise CollabError(f"{where}={brief(value)} is not a whole number >= 0")
    return value


def _number(value: Any, where: str) -> float:
    """A finite number (not a boolean)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise CollabError(f"{where}={brief(value)} is not a number")
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not math.isfinite(number):
        raise CollabError(f"{where}={brief(value)} is not a finite number")
    return number


def _indices(value: Any, where: str) -> tuple[int, ...]:
    """One label per agent: 1 to MAX_AGENTS integers in 0..MAX_LABEL."""
    if not isinstance(value, list) or not 1 <= len(value) <= MAX_AGENTS:
        raise CollabError(
            f"{where}={brief(value)} is not a list of 1 to {MAX_AGENTS:,} labels, one per agent"
        )
    for item in value:
        if isinstance(item, bool) or not isinstance(item, int) or not 0 <= item <= MAX_LABEL:
            raise CollabError(
                f"{where} holds {brief(item)}; each entry must be an integer in 0..{MAX_LABEL}"
            )
    return tuple(value)
