"""A cooperation monitor that any trainer can feed: agents' positions step by step in, per
episode what ``collab entropy`` gives out, and optionally new labels by the rule of
``coalition=se``. Framework-free: it imports no trainer and no simulator.

Per episode, the frames are one :class:`~collabmarl.entropy.Trajectory`, read by
:func:`~collabmarl.entropy.entropy_timeline`, the function behind ``collab entropy``: per frame
H^1, H^2 and H^inf, the communities of the optimal height-2 tree and their NMI and ARI against
the labels in force. Relabeling (:meth:`CooperationMonitor.relabel`) is
:func:`~collabmarl.labeling.coalition_update` on :func:`~collabmarl.labeling.window_graph` of the
last episodes, as :class:`~collabmarl.experiment.relabel.Relabel` does during BenchMARL training.

Where the positions come from: in PettingZoo's MPE, each agent's own observation starts with its
velocity and its position, ``obs[0:2]`` and ``obs[2:4]`` (``simple_spread``,
``simple_reference``, ...); the coalition-label wrapper appends its columns after the env's, so
these stay where they are.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from collabmarl.entropy import GraphConfig, Trajectory, entropy_timeline
from collabmarl.errors import CollabError
from collabmarl.labeling.config import DynamicConfig
from collabmarl.labeling.dynamic import CoalitionUpdate, coalition_update, window_graph

__all__ = ["CooperationMonitor", "EpisodeReading"]


@dataclass(frozen=True)
class EpisodeReading:
    """What ``collab entropy`` gives for one episode."""

    timeline: pd.DataFrame
    """One row per frame (:data:`~collabmarl.entropy.timeline.TIMELINE_COLUMNS`)."""
    env: int
    """Which env copy (of a vectorised env) the episode ran in."""
    labels: np.ndarray | None
    """The labels the communities were compared with: those in force at the episode's end."""

    @property
    def communities(self) -> np.ndarray:
        """The last frame's communities, a label per agent."""
        return np.array(self.timeline["communities"].iloc[-1].split(), dtype=np.int64)

    def scalars(self) -> dict[str, float]:
        """The episode's means over its frames, as ``collab entropy`` prints them: H1, H2,
        Hinf (bits), n_communities, and nmi and ari against the labels (NaN without them).

        >>> x = np.zeros((2, 4, 2))
        >>> x[:, :, 0] = [0.0, 0.1, 3.0, 3.1]
        >>> monitor = CooperationMonitor(4, labels=[0, 0, 1, 1],
        ...                              graph=GraphConfig(beta=0, gamma=0, tau=0.01))
        >>> _ = monitor.step(x[0])
        >>> (reading,) = monitor.step(x[1], done=True)
        >>> {k: round(v, 3) for k, v in reading.scalars().items()}
        {'H1': 2.0, 'H2': 1.0, 'Hinf': 1.0, 'n_communities': 2.0, 'nmi': 1.0, 'ari': 1.0}
        """
        columns = ("H1", "H2", "Hinf", "n_communities", "nmi", "ari")
        return {c: float(self.timeline[c].mean()) for c in columns}


class CooperationMonitor:
    """Structural entropy of agents' positions, episode by episode, for any trainer.

    Feed :meth:`step` each step's positions of every agent (``[n_agents, d]``, or
    ``[n_envs, n_agents, d]`` for a vectorised env, d = 2 or 3), with ``done`` on an episode's
    last frame; it returns an :class:`EpisodeReading` for each episode that ended. The last
    ``dynamic.episodes`` episodes are kept for :meth:`relabel`.

    Args:
        n_agents: agents per env copy.
        n_envs: env copies fed at once (rows of the batched form).
        labels: the coalition label per agent the communities are compared with (NMI, ARI);
            None: no comparison. :meth:`set_labels` changes them.
        graph: the interaction graph of each frame (:class:`~collabmarl.entropy.GraphConfig`);
            default ``GraphConfig()``.
        dt: time between frames, for velocities by finite differences (MPE: 0.1).
        dynamic: how :meth:`relabel` relabels, as ``coalition.dynamic`` of ``coalition=se``
            (:class:`~collabmarl.labeling.DynamicConfig` or a mapping of its fields): its
            ``episodes``, ``max_coalitions`` and ``graph``; None: its defaults.
        shuffle: relabel as ``coalition=shuffle`` (the random control), with this seed.
    """

    def __init__(
        self,
        n_agents: int,
        *,
        n_envs: int = 1,
        labels: Any = None,
        graph: GraphConfig | None = None,
        dt: float | None = None,
        dynamic: Any = None,
        shuffle: int | None = None,
    ) -> None:
        for name, value in (("n_agents", n_agents), ("n_envs", n_envs)):
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise CollabError(f"{name}={value!r} must be an integer of at least 1.")
        self.n_agents = int(n_agents)
        self.n_envs = int(n_envs)
        self.graph = graph if graph is not None else GraphConfig()
        if not isinstance(self.graph, GraphConfig):
            raise CollabError(f"graph={self.graph!r} must be a GraphConfig.")
        self.dt = dt
        self.dynamic = DynamicConfig.from_value(dynamic)
        self.shuffle = None if shuffle is None else np.random.default_rng(shuffle)
        self.labels: np.ndarray | None = None
        self.set_labels(labels)
        self.episodes: deque[Trajectory] = deque(maxlen=self.dynamic.episodes)
        """The last finished episodes, for :meth:`relabel`."""
        self._frames: list[list[np.ndarray]] = [[] for _ in range(self.n_envs)]
        self._velocities: list[list[np.ndarray]] = [[] for _ in range(self.n_envs)]

    def set_labels(self, labels: Any) -> None:
        """The labels the next readings compare with (None: none)."""
        if labels is None:
            self.labels = None
            return
        lab = np.asarray(labels).ravel()
        if lab.size != self.n_agents:
            raise CollabError(
                f"labels {lab.tolist()} has {lab.size} entries but the monitor watches "
                f"{self.n_agents} agents."
            )
        self.labels = lab.copy()

    def step(self, positions: Any, velocities: Any = None, *, done: Any = False) -> list[Any]:
        """Record one frame of every env copy; returns the readings of the episodes that
        ``done`` (a bool, or one per env copy) ends with this frame."""
        pos = self._batched(positions, "positions")
        vel = None if velocities is None else self._batched(velocities, "velocities")
        if vel is not None and vel.shape != pos.shape:
            raise CollabError(f"velocities has shape {vel.shape} but positions has {pos.shape}.")
        ends = np.broadcast_to(np.asarray(done, dtype=bool), (self.n_envs,))
        readings = []
        for e in range(self.n_envs):
            if self._frames[e] and self._frames[e][0].shape != pos[e].shape:
                raise CollabError(
                    f"positions of env {e} changed shape within an episode, from "
                    f"{self._frames[e][0].shape} to {pos[e].shape}."
                )
            self._frames[e].append(pos[e])
            if vel is not None:
                self._velocities[e].append(vel[e])
            if ends[e]:
                reading = self.end_episode(e)
                if reading is not None:
                    readings.append(reading)
        return readings

    def end_episode(self, env: int = 0) -> EpisodeReading | None:
        """End env copy ``env``'s episode now: its reading (None if it has no frame)."""
        frames, velocities = self._frames[env], self._velocities[env]
        self._frames[env], self._velocities[env] = [], []
        if not frames:
            return None
        if velocities and len(velocities) != len(frames):
            raise CollabError(
                f"env {env}'s episode has {len(frames)} frames of positions but "
                f"{len(velocities)} of velocities; give velocities every step or never."
            )
        trajectory = Trajectory(
            np.stack(frames),
            np.stack(velocities) if velocities else None,
            dt=self.dt,
            labels=self.labels,
        )
        self.episodes.append(trajectory)
        table = entropy_timeline(trajectory, graph=self.graph, progress=False)
        return EpisodeReading(table, env, None if self.labels is None else self.labels.copy())

    def relabel(self) -> CoalitionUpdate:
        """New labels from the last ``dynamic.episodes`` episodes, by the rule of
        ``coalition=se`` (or ``shuffle``): their window-aggregated interaction graph
        (``dynamic.graph``), its H^2 communities merged into at most ``max_coalitions``
        cohesive coalitions, matched to the labels in force. The monitor compares with the new
        labels from then on; give them to the env too
        (``env.set_labels(update.labels)``)."""
        if self.labels is None:
            raise CollabError(
                "relabel needs the labels in force (CooperationMonitor(labels=...) or "
                "set_labels), which the new ones are matched to."
            )
        if len(self.episodes) < self.dynamic.episodes:
            raise CollabError(
                f"relabel measures the last {self.dynamic.episodes} episodes "
                f"(dynamic.episodes) but {len(self.episodes)} have ended; feed more episodes "
                "or lower dynamic.episodes."
            )
        w = window_graph(list(self.episodes), self.dynamic.graph)
        update = coalition_update(w, self.labels, self.dynamic.max_coalitions, shuffle=self.shuffle)
        self.set_labels(update.labels)
        return update

    def _batched(self, values: Any, name: str) -> np.ndarray:
        given = np.asarray(values, dtype=np.float64)
        arr = given[None] if given.ndim == 2 and self.n_envs == 1 else given
        want = f"[{self.n_agents}, d]" if self.n_envs == 1 else ""
        want += f"{' or ' if want else ''}[{self.n_envs}, {self.n_agents}, d]"
        if arr.ndim != 3 or arr.shape[:2] != (self.n_envs, self.n_agents):
            raise CollabError(f"{name} has shape {given.shape}; give {want} with d = 2 or 3.")
        if arr.shape[2] not in (2, 3):
            raise CollabError(f"{name} has {arr.shape[2]} coordinates per agent; give 2 or 3.")
        return arr
