"""Roll out a policy (a trained run's, or uniform random) and render every step: VMAS with its
own renderer, PettingZoo MPE and MAgent2 as a plain top view of the positions read
(:func:`~collabmarl.rollout.states.state_reader`; landmarks and walls are not drawn).

A :class:`~collabmarl.experiment.sources.PolicySource` says what acts and on which task;
:func:`render_episodes` runs ``episodes`` vectorised copies of the env from one seed, so that two
sources given the same seed start from the same initial states, and returns the frames, returns
and trajectories.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
import torch

from collabmarl.entropy.communities import communities as find_communities
from collabmarl.entropy.graphs import GraphConfig, interaction_graph
from collabmarl.entropy.trajectory import Trajectory
from collabmarl.errors import CollabError
from collabmarl.experiment.sources import PolicySource
from collabmarl.render import draw
from collabmarl.rollout import agent_states, play, state_reader, vmas_env
from collabmarl.rollout.states import simulators

__all__ = ["RenderConfig", "Rendered", "render_episodes"]


@dataclass(frozen=True)
class RenderConfig:
    """What to roll out and how each frame looks."""

    episodes: int = 1
    """Episodes, run as vectorised copies of the env (one seed, so the same for every source)."""
    steps: int | None = None
    """Steps per episode; None: the task's ``max_steps``. Episodes that end earlier stop there."""
    seed: int = 0
    """Seed of the env (initial states) and of the random policy."""
    fps: float = 20.0
    """Frames per second of the written videos."""
    trail: int = 12
    """Frames of trail behind each agent (0: none)."""
    communities: bool = False
    """Draw the structural-entropy communities of each frame as coloured halos."""
    graph: GraphConfig = field(default_factory=lambda: GraphConfig(tau=0.05))
    """Interaction graph for the communities; as ``collab entropy``'s defaults."""
    size: int = 420
    """Longest side of each rendered VMAS frame, in pixels."""

    def __post_init__(self) -> None:
        for name, low in (("episodes", 1), ("trail", 0), ("size", 64), ("seed", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise CollabError(f"{name}={value!r} must be an int >= {low}")
        if self.steps is not None and (
            isinstance(self.steps, bool) or not isinstance(self.steps, int) or self.steps < 1
        ):
            raise CollabError(f"steps={self.steps!r} must be an int >= 1 (or None: max_steps)")
        if isinstance(self.fps, bool) or not isinstance(self.fps, int | float) or self.fps <= 0:
            raise CollabError(f"fps={self.fps!r} must be a number > 0, e.g. 20")


@dataclass
class Rendered:
    """Frames and numbers of the rendered episodes of one source."""

    source: str
    frames: list[np.ndarray]
    """Per episode, ``[T_e, H, W, 3]`` uint8; T_e = steps + 1 unless the episode ended early."""
    returns: list[float]
    """Per episode, the return (mean over agents and groups, as BenchMARL logs it)."""
    trajectories: list[Trajectory]
    """Per episode, positions and velocities of the first group's agents (d = 3 for 3D tasks)."""
    labels: list[int] | None
    colors: list[tuple[float, ...]] = field(default_factory=list)
    """RGB in [0, 1] of each agent of the first group, as drawn."""
    label_update: dict[str, int] | None = None
    """For a dynamic layout, the ``iteration`` and ``frames`` of the update that set the labels
    (:attr:`~collabmarl.experiment.sources.PolicySource.label_update`)."""

    @property
    def lengths(self) -> list[int]:
        return [int(f.shape[0]) for f in self.frames]


def render_episodes(source: PolicySource, config: RenderConfig) -> Rendered:
    """Roll out ``source`` for ``config.episodes`` episodes and render each step.

    Frame 0 is the state after reset; each episode stops at its first done. Actions are
    deterministic for trained policies and drawn from a generator seeded by ``config.seed``
    for random ones.
    """
    steps = config.steps if config.steps is not None else source.max_steps
    env = source.env(config.episodes, config.seed)
    from vmas.simulator.environment import Environment

    if not isinstance(simulators(env)[0], Environment):
        try:
            return _render_top_view(env, source, config, steps)
        finally:
            env.close()
    base = vmas_env(env)
    groups = source.task.group_map(env)
    by_name = {a.name: a for a in base.agents}
    members = [by_name[name] for name in next(iter(groups.values()))]
    labels = source.labels
    if labels is not None and len(labels) != len(members):
        raise CollabError(
            f"{len(labels)} labels for {len(members)} agents of {next(iter(groups))!r}"
        )
    colors = _paint(base, members, labels)
    _fit_viewer(base.scenario, config.size)
    scene = _Scene(base, members, colors, source, config, steps)
    try:
        with scene.overlay():
            for t, td in enumerate(play(env, source.policy, steps=steps, seed=config.seed)):
                if t == 0:
                    base.render(mode="rgb_array", env_index=0)  # VMAS picks EGL (headless) here
                else:
                    scene.add_rewards(td, list(groups))
                scene.snap()
                scene.render_all(t)
                if t > 0:
                    scene.alive &= ~td["next", "done"].reshape(-1).cpu().numpy()
                    if not scene.alive.any():
                        break
    finally:
        env.close()
    return scene.result()


RGB = tuple[float, float, float]


def _paint(base: Any, members: list[Any], labels: np.ndarray | None) -> list[RGB]:
    """Colour ``members`` by label (a palette distinct from the other entities' colours), or
    keep their own colours; opaque, and without lidar rays that would hide the colours."""
    others = [e.color for e in base.world.entities if e not in members]
    palette = draw.distinct_palette(others)
    colors: list[RGB] = [
        palette[int(labels[i]) % len(palette)] if labels is not None else _rgb(a.color)
        for i, a in enumerate(members)
    ]
    for agent, color in zip(members, colors, strict=True):
        agent.color = color
        # VMAS draws agents at alpha 0.5 and has no setter; opaque discs keep label colours true.
        agent._alpha = 0.9
        for sensor in agent.sensors or []:
            sensor._render = False
    return colors


def _rgb(color: Any) -> RGB:
    red, green, blue = tuple(float(c) for c in color)[:3]
    return red, green, blue


def _fit_viewer(scenario: Any, size: int) -> None:
    """Scale the scenario's viewer so that its longest side is ``size`` pixels (at least 64)."""
    w, h = scenario.viewer_size
    scale = size / max(w, h)
    scenario.viewer_size = (max(64, int(round(w * scale))), max(64, int(round(h * scale))))


class _Scene:
    """The state of a rendering: each episode's frames, returns and agent history."""

    def __init__(self, base: Any, members: list[Any], colors: list[RGB],
                 source: PolicySource, config: RenderConfig, steps: int):  # fmt: skip
        self.base, self.members, self.colors = base, members, colors
        self.source, self.config, self.steps = source, config, steps
        self.scenario = base.scenario
        self.is_3d = hasattr(self.scenario, "positions_3d")
        self.radius = float(max(a.shape.circumscribed_radius() for a in members))
        self.dt = float(self.scenario.world.dt)
        n_env = config.episodes
        self.history: list[np.ndarray] = []  # [n_env, n, d] positions of the group's agents
        self.vel_history: list[np.ndarray] = []
        self.frames: list[list[np.ndarray]] = [[] for _ in range(n_env)]
        self.returns = np.zeros(n_env)
        self.alive = np.ones(n_env, dtype=bool)
        self.geoms: dict[int, list[Any]] = {}
        labels = source.labels
        self.label_text = "-" if labels is None else ",".join(str(int(v)) for v in labels)

    @contextmanager
    def overlay(self) -> Iterator[None]:
        """Draw :attr:`geoms` (trails, halos) over VMAS's own extra geometry while inside."""
        original = self.scenario.extra_render
        self.scenario.extra_render = lambda env_index=0: (
            original(env_index) + self.geoms.get(env_index, [])
        )
        try:
            yield
        finally:
            self.scenario.extra_render = original

    def snap(self) -> None:
        pos, vel = agent_states(self.base, self.members)
        self.history.append(pos)
        self.vel_history.append(vel)

    def add_rewards(self, td: Any, groups: list[str]) -> None:
        n_env = self.config.episodes
        rewards = [td["next", g, "reward"].reshape(n_env, -1).mean(-1) for g in groups]
        reward = torch.stack(rewards).mean(0).cpu().numpy()
        self.returns[self.alive] += reward[self.alive]

    def render_all(self, t: int) -> None:
        config, history = self.config, self.history
        for e in map(int, np.flatnonzero(self.alive)):
            trails = [
                np.stack([hh[e, i, :2] for hh in history[-config.trail - 1 :]])
                if config.trail
                else np.zeros((0, 2))
                for i in range(len(self.members))
            ]
            community: np.ndarray | None = None
            if config.communities:
                community = _communities(history, self.vel_history, e, self.dt, config.graph)
            self.geoms[e] = draw.overlay_geoms(
                trails, self.colors, radius=self.radius, centers=history[-1][e, :, :2],
                community=community,
            )  # fmt: skip
            img = np.asarray(self.base.render(mode="rgb_array", env_index=e), dtype=np.uint8)
            if self.is_3d:
                side = _side(self.scenario, history, e, self.colors, config, img)
                img = np.concatenate([img, side], 1)
            line1 = (f"{self.source.title}  ep {e}  step {t}/{self.steps}  "
                     f"return {self.returns[e]:+.2f}")  # fmt: skip
            origin = ", ".join(t for t in (self.source.label_origin, self.source.labels_set) if t)
            line2 = f"labels {self.label_text} ({origin})"
            if community is not None:
                line2 += f"  communities {_groups(community)}"
            self.frames[e].append(draw.caption(img, [line1, line2]))

    def result(self) -> Rendered:
        pos, vel = np.stack(self.history), np.stack(self.vel_history)  # [T, n_env, n, d]
        labels, update = self.source.labels, self.source.label_update
        trajectories = [
            Trajectory(pos[: len(f), e], vel[: len(f), e], None, self.dt, labels, episode=e)
            for e, f in enumerate(self.frames)
        ]
        return Rendered(
            source=self.source.title,
            frames=[np.stack(f) for f in self.frames],
            returns=[float(r) for r in self.returns],
            trajectories=trajectories,
            labels=None if labels is None else [int(v) for v in labels],
            colors=[tuple(float(c) for c in col) for col in self.colors],
            label_update=None if update is None else
            {"iteration": update.iteration, "frames": update.frames},
        )  # fmt: skip


def _render_top_view(env: Any, source: PolicySource, config: RenderConfig, steps: int) -> Rendered:
    """Roll out, then draw each frame as a top view with a camera fixed over the episode."""
    groups = source.task.group_map(env)
    if isinstance(groups, list):  # a SerialEnv answers with one group map per copy
        groups = groups[0]
    first = next(iter(groups))
    labels = source.labels
    if labels is not None and len(labels) != len(groups[first]):
        raise CollabError(f"{len(labels)} labels for {len(groups[first])} agents of {first!r}")
    n_env = config.episodes
    returns, alive = np.zeros(n_env), np.ones(n_env, dtype=bool)
    lengths = np.zeros(n_env, dtype=np.int64)
    history: list[np.ndarray] = []  # [n_env, n_all, d] positions of every agent
    vel_history: list[np.ndarray] = []
    reader, members = None, np.zeros(0, dtype=np.int64)
    for t, td in enumerate(play(env, source.policy, steps=steps, seed=config.seed)):
        if reader is None:  # after reset: a SerialEnv starts its copies there
            reader = state_reader(env, task=source.task_name)
            members = np.array([reader.names.index(name) for name in groups[first]])
        pos, vel = reader()
        history.append(pos)
        vel_history.append(vel)
        lengths[alive] += 1
        if t > 0:
            rewards = [td["next", g, "reward"].reshape(n_env, -1).mean(-1) for g in groups]
            reward = torch.stack(rewards).mean(0).cpu().numpy()
            returns[alive] += reward[alive]
            alive &= ~td["next", "done"].reshape(-1).cpu().numpy()
            if not alive.any():
                break
    assert reader is not None
    pos_all, vel_all = np.stack(history), np.stack(vel_history)  # [T, n_env, n_all, d]
    pos, vel = pos_all[:, :, members], vel_all[:, :, members]
    palette = draw.distinct_palette([(0.6, 0.6, 0.6)])
    colors: list[RGB] = [
        palette[int(labels[i]) % len(palette)] if labels is not None else palette[0]
        for i in range(len(members))
    ]
    rest = np.setdiff1d(np.arange(pos_all.shape[2]), members)
    label_text = "-" if labels is None else ",".join(str(int(v)) for v in labels)
    origin = ", ".join(t for t in (source.label_origin, source.labels_set) if t)
    frames: list[list[np.ndarray]] = [[] for _ in range(n_env)]
    for e in range(n_env):
        xy = pos_all[: lengths[e], e, :, :2]
        bounds = (xy[..., 0].min(), xy[..., 0].max(), xy[..., 1].min(), xy[..., 1].max())
        for t in range(int(lengths[e])):
            hist = list(pos[max(0, t - 2) : t + 1])
            vels = list(vel[max(0, t - 2) : t + 1])
            community = (
                _communities(hist, vels, e, reader.dt, config.graph) if config.communities
                else None
            )  # fmt: skip
            trails = [pos[max(0, t - config.trail) : t + 1, e, i, :2] for i in range(len(members))]
            img = draw.top_view(
                pos[t, e, :, :2], colors, size=config.size, bounds=bounds,
                trails=trails if config.trail else None, community=community,
                others=pos_all[t, e, rest, :2] if rest.size else None,
            )  # fmt: skip
            line1 = f"{source.title}  ep {e}  step {t}/{steps}  ({source.task_name}, top view)"
            line2 = f"labels {label_text} ({origin})"
            if community is not None:
                line2 += f"  communities {_groups(community)}"
            frames[e].append(draw.caption(img, [line1, line2]))
    update = source.label_update
    return Rendered(
        source=source.title,
        frames=[np.stack(f) for f in frames],
        returns=[float(r) for r in returns],
        trajectories=[
            Trajectory(pos[: lengths[e], e], vel[: lengths[e], e], None, reader.dt, labels,
                       episode=e)
            for e in range(n_env)
        ],
        labels=None if labels is None else [int(v) for v in labels],
        colors=[tuple(float(c) for c in col) for col in colors],
        label_update=None if update is None else
        {"iteration": update.iteration, "frames": update.frames},
    )  # fmt: skip


def _communities(
    history: list[np.ndarray], vel_history: list[np.ndarray], e: int, dt: float,
    graph: GraphConfig,
) -> np.ndarray:  # fmt: skip
    """Communities of the latest frame, with accelerations from the last three frames."""
    pos = np.stack([h[e] for h in history[-3:]])
    vel = np.stack([v[e] for v in vel_history[-3:]])
    cfg = graph if len(pos) > 1 else replace(graph, gamma=0.0)
    weights = interaction_graph(pos, vel, dt=dt, **asdict(cfg))[-1]
    return find_communities(weights, method="auto")


def _groups(community: np.ndarray) -> str:
    return " ".join("{" + ",".join(str(i) for i in np.flatnonzero(community == c)) + "}"
                    for c in np.unique(community))  # fmt: skip


def _side(scenario: Any, history: list[np.ndarray], e: int, colors: Any, config: RenderConfig,
          img: np.ndarray) -> np.ndarray:  # fmt: skip
    now = history[-1][e]
    trail = [np.stack([h[e, i, [0, 2]] for h in history[-config.trail - 1 :]])
             for i in range(now.shape[0])]  # fmt: skip
    targets = getattr(scenario, "targets_3d", None)
    tgt = None if targets is None else targets()[e][:, [0, 2]].detach().cpu().numpy()
    x_half = float(getattr(scenario, "arena_half", 1.0))
    z_top = float(getattr(scenario, "ceiling", 2.0))
    width = max(160, img.shape[1] // 2)
    return draw.side_view(now[:, [0, 2]], colors, size=(width, img.shape[0]),
                          x_range=(-x_half, x_half), z_range=(0.0, z_top), trails=trail,
                          targets=tgt)  # fmt: skip
