"""Where agents are: the positions and velocities a rollout records, for each environment family
that has them.

A TorchRL env is a stack of wrappers (``TransformedEnv`` -> ``VmasEnv``, ``PettingZooWrapper``
or a ``SerialEnv`` of them); :func:`simulators` walks it down to the simulator of each
vectorised copy, and :func:`state_reader` picks the reader of its family:

- VMAS: every agent's ``state.pos`` and ``state.vel`` (:func:`agent_states`), ``dt`` the world's;
- PettingZoo MPE (``pettingzoo/simple_*``): every agent's ``state.p_pos`` and ``state.p_vel``
  in the MPE world, ``dt`` the world's (0.1);
- MAgent2 (``magent/*``): grid cells, and velocity as a finite difference of positions over one
  step, ``v_t = (x_t - x_{t-1}) / dt`` with ``dt = 1`` step and ``v_0 = 0`` (MAgent2 has no
  velocities). An agent removed mid-episode (dead) keeps its last cell and velocity 0 from then
  on, so that every frame has the same agents; it stays in the interaction graph where it died.

Any other family (SISL's multiwalker, pursuit and waterworld, ...) is refused with a
CollabError that names the task and says what to do instead.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from collabmarl.errors import CollabError

__all__ = ["StateReader", "agent_states", "simulators", "state_reader", "vmas_env"]

_FAMILIES = "VMAS, PettingZoo MPE (pettingzoo/simple_*) and MAgent2 (magent/*)"


def _below(env: Any) -> Any:
    """The next env down a TorchRL wrapper stack, or None at the bottom."""
    nxt = getattr(env, "base_env", None)
    if nxt is None or nxt is env:
        nxt = getattr(env, "_env", None)
    return nxt


def simulators(env: Any) -> list[Any]:
    """The simulator inside a TorchRL wrapper stack, one per vectorised copy: the VMAS
    ``Environment`` (one for all copies), or each copy's PettingZoo env of a ``SerialEnv``.

    A ``SerialEnv`` starts its copies on its first reset: read it after one."""
    seen = env
    for _ in range(16):
        copies = getattr(seen, "_envs", None)
        if isinstance(copies, list) and copies:
            return [sim for copy in copies for sim in simulators(copy)]
        nxt = _below(seen)
        if nxt is None:
            break
        seen = nxt
    return [seen]


def vmas_env(env: Any) -> Any:
    """The vmas ``Environment`` inside a TorchRL wrapper stack (TransformedEnv -> VmasEnv)."""
    from vmas.simulator.environment import Environment

    (seen, *_) = simulators(env)
    if isinstance(seen, Environment):
        return seen
    raise CollabError(
        f"env of type {type(env).__name__} is not a TorchRL wrapper of a VMAS environment; "
        "record positions yourself and build a Trajectory"
    )


def agent_states(base: Any, agents: Sequence[Any] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities ``[n_envs, n, d]`` (float64) of ``agents`` (default: all) of the
    vmas env ``base``. A scenario with 3D state (``vmas/drones``) says so by offering
    ``positions_3d()``; then d = 3 and every agent is returned."""
    scenario = base.scenario
    if hasattr(scenario, "positions_3d"):
        pos, vel = scenario.positions_3d(), scenario.velocities_3d()
    else:
        members = base.agents if agents is None else agents
        pos = torch.stack([a.state.pos for a in members], 1)
        vel = torch.stack([a.state.vel for a in members], 1)
    return (
        pos.detach().cpu().numpy().astype(np.float64),
        vel.detach().cpu().numpy().astype(np.float64),
    )


@dataclass
class StateReader:
    """Reads every agent's position and velocity ``[n_envs, n, d]`` (float64) of an env now;
    call it once per frame, from the frame after reset on (MAgent2's velocities are differences
    between calls)."""

    family: str
    """``vmas``, ``mpe`` or ``magent2``."""
    names: list[str]
    """Agent names, in the order of the agent axis."""
    dt: float
    """Time between frames: the world's ``dt`` (VMAS, MPE), 1 step for MAgent2."""
    read: Callable[[], tuple[np.ndarray, np.ndarray]]

    def __call__(self) -> tuple[np.ndarray, np.ndarray]:
        return self.read()


def state_reader(env: Any, *, task: str | None = None) -> StateReader:
    """The :class:`StateReader` of the family of ``env`` (a TorchRL env, reset once).

    Raises:
        CollabError: for a family without positions collab-marl reads, naming ``task`` (or the
            env's type) and what to do instead.
    """
    sims = simulators(env)
    first = sims[0]
    from vmas.simulator.environment import Environment

    if isinstance(first, Environment):
        return StateReader(
            "vmas", [a.name for a in first.agents], float(first.scenario.world.dt),
            lambda: agent_states(first),
        )  # fmt: skip
    raw = [getattr(sim, "unwrapped", sim) for sim in sims]
    if all(_is_mpe(r) for r in raw):
        return StateReader(
            "mpe", [a.name for a in raw[0].world.agents], float(raw[0].world.dt),
            lambda: _mpe_states(raw),
        )  # fmt: skip
    if all(_is_magent(r) for r in raw):
        return _magent_reader(raw)
    name = task or f"an env of type {type(env).__name__}"
    raise CollabError(
        f"{name}: collab-marl reads agent positions from {_FAMILIES} tasks, not from its "
        f"simulator ({type(raw[0]).__module__}.{type(raw[0]).__name__}). Use a task of those, "
        "or record positions yourself and pass the file to collab entropy (.npz with positions "
        "[T, n, d], or .csv with t, agent, x, y)."
    )


def _is_mpe(raw: Any) -> bool:
    world = getattr(raw, "world", None)
    agents: Any = getattr(world, "agents", None) or []
    return bool(agents) and all(hasattr(getattr(a, "state", None), "p_pos") for a in agents)


def _mpe_states(raw: list[Any]) -> tuple[np.ndarray, np.ndarray]:
    pos = np.stack([[np.asarray(a.state.p_pos) for a in r.world.agents] for r in raw])
    vel = np.stack([[np.asarray(a.state.p_vel) for a in r.world.agents] for r in raw])
    return pos.astype(np.float64), vel.astype(np.float64)


def _is_magent(raw: Any) -> bool:
    grid = getattr(raw, "env", None)
    return hasattr(raw, "handles") and hasattr(grid, "get_pos") and hasattr(grid, "get_agent_id")


def _magent_reader(raw: list[Any]) -> StateReader:
    names = list(raw[0].possible_agents)
    last: list[np.ndarray | None] = [None] * len(raw)

    def read() -> tuple[np.ndarray, np.ndarray]:
        pos, vel = [], []
        for k, r in enumerate(raw):
            now = magent_cells(r.env, r.handles, len(names), last[k])
            vel.append(np.zeros_like(now) if last[k] is None else now - last[k])
            pos.append(now)
            last[k] = now
        return np.stack(pos), np.stack(vel)

    return StateReader("magent2", names, 1.0, read)


def magent_cells(grid: Any, handles: Sequence[Any], n: int, last: np.ndarray | None) -> np.ndarray:
    """Grid cells ``[n, 2]`` (float64) of the ``n`` agents of a MAgent2 ``GridWorld``, indexed
    by agent id (ids run over all handles in order, as ``possible_agents`` does). An agent that
    is no longer there (dead, removed by ``clear_dead``) keeps its cell of ``last``."""
    cells = np.zeros((n, 2)) if last is None else last.copy()
    for handle in handles:
        ids = np.asarray(grid.get_agent_id(handle), dtype=np.int64)
        if ids.size:
            cells[ids] = np.asarray(grid.get_pos(handle), dtype=np.float64).reshape(-1, 2)
    return cells
