"""Roll out a policy (a trained run's, or uniform random) in VMAS and render every step.

A :class:`PolicySource` says what acts and on which task; :func:`render_episodes` runs
``episodes`` vectorised copies of the env from one seed, so that two sources given the same seed
start from the same initial states, and returns the frames, returns and trajectories.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from collabmarl.entropy.communities import communities as find_communities
from collabmarl.entropy.graphs import GraphConfig, interaction_graph
from collabmarl.entropy.trajectory import Trajectory
from collabmarl.errors import CollabError
from collabmarl.render import draw

__all__ = ["PolicySource", "RenderConfig", "Rendered", "random_source", "run_source",
           "render_episodes"]  # fmt: skip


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
class PolicySource:
    """Who acts: a trained run's policy or uniform random actions, on a COLLAB task."""

    title: str
    """Panel title and caption, e.g. ``random``, ``mappo``, ``c-mappo``."""
    task_name: str
    """BenchMARL task name, e.g. ``vmas/balance``."""
    task: Any
    """The task (a :class:`~collabmarl.experiment.task.CollabVmasTask`)."""
    policy: Callable[[Any], Any] | None
    """A TensorDict policy; None: uniform random actions from a local generator."""
    continuous_actions: bool
    labels: np.ndarray | None
    """Coalition label per agent of the first group (colours), or None."""
    label_origin: str
    """Where the labels come from, shown on every frame."""
    max_steps: int
    close: Callable[[], None] = lambda: None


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

    @property
    def lengths(self) -> list[int]:
        return [int(f.shape[0]) for f in self.frames]


def _task_default_labels(task: Any, n_agents: int, group: str) -> tuple[np.ndarray | None, str]:
    from collabmarl.labeling import resolve_labels

    coalition = task.coalition
    if not coalition.enabled:
        return None, "none"
    return resolve_labels(coalition.parsed_layout, n_agents, group=group), "task default"


def random_source(
    task_name: str,
    *,
    labels: list[int] | None = None,
    task_config: dict[str, Any] | None = None,
) -> PolicySource:
    """Uniform random actions on ``task_name``; agents are coloured by ``labels``, else by the
    task's default coalition layout (``conf/task_coalitions.yaml``)."""
    from benchmarl.environments import task_config_registry

    from collabmarl.experiment.task import make_task, n_agents_per_group
    from collabmarl.labeling import CoalitionConfig

    if task_name not in task_config_registry:
        raise CollabError(
            f"--task={task_name!r} is not a BenchMARL task; use e.g. vmas/balance, "
            "vmas/discovery, vmas/football or collab/drones."
        )
    config = dict(task_config_registry[task_name].get_from_yaml().config)
    config.update(task_config or {})
    task = make_task(task_name, config, CoalitionConfig())
    (group, n_agents), *_ = n_agents_per_group(task_name, config).items()
    if labels is not None:
        if len(labels) != n_agents:
            raise CollabError(
                f"--labels={','.join(map(str, labels))} has {len(labels)} labels but group "
                f"{group!r} of {task_name} has {n_agents} agents; give {n_agents}."
            )
        lab: np.ndarray | None = np.asarray(labels, dtype=np.int64)
        origin = "given"
    else:
        lab, origin = _task_default_labels(task, n_agents, group)
    return PolicySource("random", task_name, task, None, True, lab, origin,
                        int(config["max_steps"]))  # fmt: skip


def run_source(
    path: str | Path, *, title: str | None = None, trust_pickles: bool = False
) -> PolicySource:
    """The trained policy of a run folder (or checkpoint), acting deterministically."""
    from collabmarl.experiment.rollout import load_trained
    from collabmarl.experiment.task import CollabVmasTask
    from collabmarl.labeling import resolve_labels

    experiment = load_trained(path, trust_pickles=trust_pickles)
    task = experiment.task
    (group, agents), *_ = experiment.group_map.items()
    task_name = f"{experiment.environment_name}/{experiment.task_name}"
    labels, origin = None, "none: the run has no labels"
    if isinstance(task, CollabVmasTask) and task.coalition.enabled:
        labels = resolve_labels(task.coalition.parsed_layout, len(agents), group=group)
        origin = "the run's labels"
    elif isinstance(task, CollabVmasTask):
        from collabmarl.experiment.task import default_layout

        labels = resolve_labels(
            task.coalition.with_layout(default_layout(task_name)[0]).parsed_layout,
            len(agents),
            group=group,
        )
        origin = "task default, unseen by the policy"
    return PolicySource(
        title or experiment.algorithm_name,
        task_name,
        task,
        experiment.policy,
        experiment.continuous_actions,
        labels,
        origin,
        int(experiment.max_steps),
        experiment.close,
    )


def _vmas_env(env: Any) -> Any:
    from vmas.simulator.environment import Environment

    seen = env
    for _ in range(8):
        if isinstance(seen, Environment):
            return seen
        seen = getattr(seen, "base_env", None) if hasattr(seen, "base_env") else seen._env
    raise CollabError(f"env of type {type(env).__name__} does not wrap a VMAS environment")


def _random_actions(env: Any, groups: list[str], gen: torch.Generator) -> dict[Any, torch.Tensor]:
    actions = {}
    for group in groups:
        spec = env.full_action_spec[group, "action"]
        low, high = spec.space.low, spec.space.high
        u = torch.rand(spec.shape, generator=gen)
        actions[group, "action"] = low + (high - low) * u
    return actions


def render_episodes(source: PolicySource, config: RenderConfig) -> Rendered:
    """Roll out ``source`` for ``config.episodes`` episodes and render each step.

    Frame 0 is the state after reset; each episode stops at its first done. Actions are
    deterministic for trained policies and drawn from a generator seeded by ``config.seed``
    for random ones.
    """
    from torchrl.envs import Compose, TransformedEnv
    from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

    steps = config.steps if config.steps is not None else source.max_steps
    n_env = config.episodes
    env = source.task.get_env_fun(
        num_envs=n_env, continuous_actions=source.continuous_actions, seed=config.seed,
        device="cpu",
    )()  # fmt: skip
    env = TransformedEnv(env, Compose(*source.task.get_env_transforms(env)))
    base = _vmas_env(env)
    scenario = base.scenario
    group_map = source.task.group_map(env)
    groups = list(group_map)
    by_name = {a.name: a for a in base.agents}
    members = [by_name[name] for name in group_map[groups[0]]]
    labels = source.labels
    if labels is not None and len(labels) != len(members):
        raise CollabError(f"{len(labels)} labels for {len(members)} agents of {groups[0]!r}")
    others = [e.color for e in base.world.entities if e not in members]
    palette = draw.distinct_palette(others)
    colors = [
        palette[int(labels[i]) % len(palette)] if labels is not None else tuple(a.color)[:3]
        for i, a in enumerate(members)
    ]
    for agent, color in zip(members, colors, strict=True):
        agent.color = color
        # VMAS draws agents at alpha 0.5 and has no setter; opaque discs keep label colours true.
        agent._alpha = 0.9
        for sensor in agent.sensors or []:  # lidar rays would hide the agents' colours
            sensor._render = False
    w, h = scenario.viewer_size
    scale = config.size / max(w, h)
    scenario.viewer_size = (max(64, int(round(w * scale))), max(64, int(round(h * scale))))
    pos3d: Callable[[], np.ndarray] | None = getattr(scenario, "positions_3d", None)
    radius = float(max(a.shape.circumscribed_radius() for a in members))
    dt = float(scenario.world.dt)

    history: list[np.ndarray] = []  # [n_env, n, d] positions of the group's agents
    vel_history: list[np.ndarray] = []
    overlay: dict[int, list[Any]] = {}
    original_extra = scenario.extra_render
    scenario.extra_render = lambda env_index=0: (
        original_extra(env_index) + overlay.get(env_index, [])
    )

    def snap() -> None:
        if pos3d is not None:
            p, v = scenario.positions_3d(), scenario.velocities_3d()
        else:
            p = torch.stack([a.state.pos for a in members], 1)
            v = torch.stack([a.state.vel for a in members], 1)
        history.append(p.detach().cpu().numpy().astype(np.float64))
        vel_history.append(v.detach().cpu().numpy().astype(np.float64))

    frames: list[list[np.ndarray]] = [[] for _ in range(n_env)]
    returns = np.zeros(n_env)
    alive = np.ones(n_env, dtype=bool)
    label_text = "-" if labels is None else ",".join(str(int(v)) for v in labels)

    def render_all(t: int) -> None:
        for e in map(int, np.flatnonzero(alive)):
            trails = [
                np.stack([hh[e, i, :2] for hh in history[-config.trail - 1 :]])
                if config.trail
                else np.zeros((0, 2))
                for i in range(len(members))
            ]
            community: np.ndarray | None = None
            if config.communities:
                community = _communities(history, vel_history, e, dt, config.graph)
            overlay[e] = draw.overlay_geoms(
                trails, colors, radius=radius, centers=history[-1][e, :, :2], community=community
            )
            img = np.asarray(base.render(mode="rgb_array", env_index=int(e)), dtype=np.uint8)
            if pos3d is not None:
                img = np.concatenate([img, _side(scenario, history, e, colors, config, img)], 1)
            line1 = f"{source.title}  ep {e}  step {t}/{steps}  return {returns[e]:+.2f}"
            line2 = f"labels {label_text} ({source.label_origin})"
            if community is not None:
                line2 += f"  communities {_groups(community)}"
            frames[e].append(draw.caption(img, [line1, line2]))

    gen = torch.Generator().manual_seed(config.seed)
    try:
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            td = env.reset()
            base.render(mode="rgb_array", env_index=0)  # VMAS picks EGL (headless) here
            snap()
            render_all(0)
            for t in range(1, steps + 1):
                if source.policy is None:
                    td.update(_random_actions(env, groups, gen))
                else:
                    td = source.policy(td)
                td = env.step(td)
                rewards = [td["next", g, "reward"].reshape(n_env, -1).mean(-1) for g in groups]
                reward = torch.stack(rewards).mean(0).cpu().numpy()
                done = td["next", "done"].reshape(n_env).cpu().numpy()
                returns[alive] += reward[alive]
                snap()
                render_all(t)
                alive &= ~done
                if not alive.any():
                    break
                td = step_mdp(td)
    finally:
        scenario.extra_render = original_extra
        env.close()
    pos, vel = np.stack(history), np.stack(vel_history)  # [T, n_env, n, d]
    trajectories = []
    for e in range(n_env):
        n_frames = len(frames[e])
        trajectories.append(Trajectory(pos[:n_frames, e], vel[:n_frames, e], None, dt,
                                       labels, episode=e))  # fmt: skip
    return Rendered(
        source=source.title,
        frames=[np.stack(f) for f in frames],
        returns=[float(r) for r in returns],
        trajectories=trajectories,
        labels=None if labels is None else [int(v) for v in labels],
        colors=[tuple(float(c) for c in col) for col in colors],
    )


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
