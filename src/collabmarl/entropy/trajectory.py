"""Multi-agent trajectories: the data the timeline reads, from files or from VMAS rollouts.

A trajectory holds positions [T, n, d] and optionally velocities, accelerations, the time step
and per-agent coalition labels. Files: ``.npz`` with ``positions`` (optional ``velocities``,
``accelerations``, ``labels``, ``dt``), or CSV with columns ``t, agent, x, y[, z]`` (optional
``vx, vy[, vz]`` and ``label``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from collabmarl.errors import CollabError

__all__ = [
    "Trajectory",
    "load_trajectory",
    "save_trajectory",
    "record_rollout",
    "random_rollout",
]


@dataclass(frozen=True)
class Trajectory:
    """One episode of agents' dynamics.

    >>> tr = Trajectory(np.zeros((3, 2, 2)), dt=0.1)
    >>> tr.n_frames, tr.n_agents
    (3, 2)
    """

    positions: np.ndarray
    """Positions [T, n, d], d = 2 or 3."""
    velocities: np.ndarray | None = None
    """Velocities [T, n, d]; None: finite differences of positions."""
    accelerations: np.ndarray | None = None
    """Accelerations [T, n, d]; None: finite differences of velocities."""
    dt: float | None = None
    """Time between frames (VMAS: ``env.scenario.world.dt``)."""
    labels: np.ndarray | None = None
    """Given coalition label per agent [n], compared with the communities."""
    episode: int = 0
    """Episode index, when several are recorded together."""

    def __post_init__(self) -> None:
        pos = np.asarray(self.positions, dtype=np.float64)
        if pos.ndim != 3 or pos.shape[2] not in (2, 3) or pos.shape[0] < 1 or pos.shape[1] < 1:
            raise CollabError(f"positions must be [T, n, d] with d = 2 or 3, got shape {pos.shape}")
        object.__setattr__(self, "positions", pos)
        for name in ("velocities", "accelerations"):
            arr = getattr(self, name)
            if arr is not None:
                arr = np.asarray(arr, dtype=np.float64)
                if arr.shape != pos.shape:
                    raise CollabError(f"{name} has shape {arr.shape} but positions has {pos.shape}")
                object.__setattr__(self, name, arr)
        if self.labels is not None:
            lab = np.asarray(self.labels).ravel()
            if lab.size != pos.shape[1]:
                raise CollabError(
                    f"labels has {lab.size} entries but the trajectory has {pos.shape[1]} agents"
                )
            object.__setattr__(self, "labels", lab)
        if self.dt is not None and (not np.isfinite(self.dt) or self.dt <= 0):
            raise CollabError(f"dt={self.dt} must be finite and > 0")

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_agents(self) -> int:
        return int(self.positions.shape[1])


def load_trajectory(path: str | Path, *, dt: float | None = None) -> Trajectory:
    """Read a trajectory from ``.npz`` or ``.csv``; errors name the file and what is wrong.

    Parameters
    ----------
    path : path to ``.npz`` (``positions [T, n, d]``...) or ``.csv`` (``t, agent, x, y[, z]``)
    dt : float, optional
        Overrides the file's time step (npz ``dt``; CSV: the spacing of ``t``).
    """
    p = Path(path)
    if not p.is_file():
        raise CollabError(f"trajectory file {p} does not exist")
    suffix = p.suffix.lower()
    try:
        if suffix == ".npz":
            return _load_npz(p, dt)
        if suffix == ".csv":
            return _load_csv(p, dt)
    except CollabError as exc:
        raise CollabError(f"{p}: {exc}") from exc
    raise CollabError(f"{p}: unknown trajectory format {suffix!r}; use .npz or .csv")


def _load_npz(p: Path, dt: float | None) -> Trajectory:
    try:
        data = np.load(p, allow_pickle=False)
    except Exception as exc:  # numpy raises several types for a damaged archive
        raise CollabError(f"not a readable .npz archive ({exc})") from exc
    with data:
        if "positions" not in data.files:
            raise CollabError(f"no 'positions' array; the archive holds {sorted(data.files)}")
        get = {k: data[k] for k in data.files}
    file_dt = float(get["dt"]) if "dt" in get else None
    return Trajectory(
        get["positions"],
        get.get("velocities"),
        get.get("accelerations"),
        dt if dt is not None else file_dt,
        get.get("labels"),
    )


def _load_csv(p: Path, dt: float | None) -> Trajectory:
    try:
        df = pd.read_csv(p)
    except Exception as exc:  # pandas raises parser and encoding errors of several types
        raise CollabError(f"not a readable CSV file ({exc})") from exc
    missing = [c for c in ("t", "agent", "x", "y") if c not in df.columns]
    if missing:
        raise CollabError(
            f"missing column(s) {missing}; a trajectory CSV needs t, agent, x, y[, z], found "
            f"{list(df.columns)}"
        )
    axes = ["x", "y", "z"] if "z" in df.columns else ["x", "y"]
    vel_cols = ["v" + a for a in axes]
    for col in ["t", *axes, *[c for c in vel_cols if c in df.columns]]:
        if not pd.api.types.is_numeric_dtype(df[col]) or not np.isfinite(df[col]).all():
            raise CollabError(f"column {col!r} must hold finite numbers")
    if df.duplicated(["t", "agent"]).any():
        row = df[df.duplicated(["t", "agent"])].iloc[0]
        raise CollabError(f"agent {row['agent']} appears twice at t={row['t']}")
    times = np.sort(df["t"].unique())
    agents = sorted(df["agent"].unique(), key=lambda a: (str(type(a)), a))
    if len(df) != len(times) * len(agents):
        raise CollabError(
            f"{len(df)} rows for {len(times)} times x {len(agents)} agents; every agent needs a "
            "row at every t"
        )
    index = {a: i for i, a in enumerate(agents)}
    df = df.assign(_agent=df["agent"].map(index)).sort_values(["t", "_agent"], kind="stable")
    shape = (len(times), len(agents), len(axes))
    positions = df[axes].to_numpy(dtype=np.float64).reshape(shape)
    velocities = None
    if all(c in df.columns for c in vel_cols):
        velocities = df[vel_cols].to_numpy(dtype=np.float64).reshape(shape)
    labels = None
    if "label" in df.columns:
        per_agent = df.groupby("agent", sort=False)["label"].nunique()
        if (per_agent > 1).any():
            raise CollabError(f"agent {per_agent.idxmax()} has more than one label")
        labels = df.iloc[: len(agents)]["label"].to_numpy()
    if dt is None and len(times) > 1:
        steps = np.diff(times)
        if not np.allclose(steps, steps[0], rtol=1e-6):
            raise CollabError("column 't' is not evenly spaced; resample or pass dt")
        dt = float(steps[0])
    return Trajectory(positions, velocities, None, dt, labels)


def save_trajectory(path: str | Path, trajectory: Trajectory) -> Path:
    """Write a trajectory as ``.npz`` (readable by :func:`load_trajectory`)."""
    arrays: dict[str, Any] = {"positions": trajectory.positions}
    for name in ("velocities", "accelerations", "labels"):
        value = getattr(trajectory, name)
        if value is not None:
            arrays[name] = value
    if trajectory.dt is not None:
        arrays["dt"] = np.float64(trajectory.dt)
    p = Path(path)
    np.savez_compressed(p, **arrays)
    return p


def _vmas_env(env: Any) -> Any:
    """The vmas Environment inside a TorchRL wrapper stack (TransformedEnv -> VmasEnv -> _env)."""
    from vmas.simulator.environment import Environment

    seen = env
    for _ in range(16):
        if isinstance(seen, Environment):
            return seen
        nxt = getattr(seen, "base_env", None)
        if nxt is None or nxt is seen:
            nxt = getattr(seen, "_env", None)
        if nxt is None:
            break
        seen = nxt
    raise CollabError(
        f"env of type {type(env).__name__} is not a VMAS environment (nor a TorchRL wrapper of "
        "one); record positions yourself and build a Trajectory"
    )


def record_rollout(
    env: Any,
    policy: Callable[..., Any] | None = None,
    *,
    n_steps: int,
    seed: int | None = None,
    labels: Sequence[int] | None = None,
) -> list[Trajectory]:
    """Roll out ``policy`` in a VMAS env and record agents' positions and velocities.

    Frame 0 is the state after reset, then one frame per step: T = n_steps + 1. Each of the
    env's vectorised copies becomes one Trajectory (its ``episode``).

    Parameters
    ----------
    env : vmas Environment, or a TorchRL ``VmasEnv`` / ``TransformedEnv`` around one
    policy : callable, optional
        For a vmas env: ``policy(observations: list[Tensor]) -> list[Tensor]`` (one action tensor
        [n_envs, action_size] per agent). For a TorchRL env: a TensorDict policy, as
        ``env.rollout`` takes it. None: uniform random actions within each agent's bounds.
    n_steps : int
    seed : int, optional
        Seeds the env reset and the random policy (a local torch.Generator).
    labels : sequence of int, optional
        Coalition label per agent, stored on every trajectory.
    """
    import torch

    if isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 1:
        raise CollabError(f"n_steps={n_steps!r} must be an int >= 1")
    base = _vmas_env(env)
    frames_pos: list[np.ndarray] = []
    frames_vel: list[np.ndarray] = []

    # A scenario with 3D state (e.g. vmas/drones) says so by offering positions_3d().
    state_3d = hasattr(base.scenario, "positions_3d")

    def snap() -> None:
        if state_3d:
            frames_pos.append(base.scenario.positions_3d().detach().cpu().numpy())
            frames_vel.append(base.scenario.velocities_3d().detach().cpu().numpy())
            return
        frames_pos.append(np.stack([a.state.pos.detach().cpu().numpy() for a in base.agents], 1))
        frames_vel.append(np.stack([a.state.vel.detach().cpu().numpy() for a in base.agents], 1))

    if base is not env and policy is not None:
        from torchrl.envs.utils import step_mdp

        td = env.reset()
        snap()
        for _ in range(n_steps):
            td = env.step(policy(td))
            snap()
            td = step_mdp(td)
    else:
        gen = torch.Generator().manual_seed(0 if seed is None else int(seed))
        obs = base.reset(seed=seed)
        snap()
        for _ in range(n_steps):
            actions = policy(obs) if policy is not None else _random_actions(base, gen)
            obs, _, _, _ = base.step(actions)
            snap()
    pos = np.stack(frames_pos)  # [T, n_envs, n, d]
    vel = np.stack(frames_vel)
    dt = float(base.scenario.world.dt)
    lab = None if labels is None else np.asarray(labels)
    return [Trajectory(pos[:, e], vel[:, e], None, dt, lab, episode=e) for e in range(pos.shape[1])]


def _random_actions(base: Any, gen: Any) -> list[Any]:
    import torch

    actions = []
    for agent in base.agents:
        space = base.get_agent_action_space(agent)
        low = torch.as_tensor(space.low, dtype=torch.float32)
        high = torch.as_tensor(space.high, dtype=torch.float32)
        u = torch.rand((base.num_envs, low.numel()), generator=gen)
        actions.append((low + (high - low) * u).to(base.device))
    return actions


def random_rollout(
    task: str,
    *,
    scenario: Any = None,
    n_episodes: int = 1,
    n_steps: int = 100,
    seed: int = 0,
    labels: Sequence[int] | None = None,
    **scenario_kwargs: Any,
) -> list[Trajectory]:
    """Uniform random policy on a VMAS scenario (the paper's "initial" baseline).

    ``task`` is ``"vmas/balance"`` or a bare VMAS scenario name (``"discovery"``, ...); the
    episodes run as vectorised envs on the CPU. ``scenario``, a VMAS ``BaseScenario`` object,
    replaces the lookup by name (for scenarios that VMAS does not ship).
    """
    import vmas

    name = task.split("/", 1)[1] if task.lower().startswith("vmas/") else task
    if isinstance(n_episodes, bool) or not isinstance(n_episodes, int) or n_episodes < 1:
        raise CollabError(f"n_episodes={n_episodes!r} must be an int >= 1")
    import importlib

    # vmas.scenarios as an attribute is a list of names; the package itself holds the files.
    folder = Path(str(importlib.import_module("vmas.scenarios").__file__)).parent
    if scenario is None and not any(folder.rglob(f"{name}.py")):
        raise CollabError(
            f"task={task!r}: no VMAS scenario named {name!r}; try vmas/balance, vmas/discovery, "
            "vmas/passage or vmas/wheel"
        )
    env = vmas.make_env(
        name if scenario is None else scenario,
        num_envs=n_episodes,
        device="cpu",
        continuous_actions=True,
        seed=seed,
        **scenario_kwargs,
    )
    return record_rollout(env, n_steps=n_steps, seed=seed, labels=labels)
