"""The step loop, uniform random actions, and the agents' states a rollout records.

Every rollout here runs a TorchRL env (a BenchMARL task's, with its transforms, or a plain
``VmasEnv``), so that the same policy object, or the same random actions, work everywhere; the
positions and velocities come from the env's family (:mod:`.states`).
"""

from __future__ import annotations

import contextlib
import importlib
import random
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from collabmarl.entropy.trajectory import Trajectory
from collabmarl.errors import CollabError
from collabmarl.rollout.states import state_reader

__all__ = [
    "kept_random_state",
    "play",
    "random_policy",
    "random_rollout",
    "record_rollout",
]

Policy = Callable[[Any], Any]
"""A TensorDict policy: reads a step's observations, writes its actions."""


@contextlib.contextmanager
def kept_random_state() -> Iterator[None]:
    """Run a side rollout without touching anyone else's random numbers.

    Seeding a VMAS env reseeds torch, NumPy and ``random`` globally, and every VMAS env of the
    process draws from one state that VMAS shares between them
    (``vmas.simulator.environment.Environment.vmas_random_state``); a sampling policy draws from
    torch's generators. All of them are put back as they were on exit, so that a training run
    that rolls out on the side (a dynamic layout's relabeling) draws the same numbers as if it
    had not.
    """
    from vmas.simulator.environment import Environment

    shared = list(Environment.vmas_random_state)
    np_state, py_state = np.random.get_state(), random.getstate()  # noqa: NPY002 (VMAS seeds them)
    devices = list(range(torch.cuda.device_count())) if torch.cuda.is_initialized() else []
    try:
        with torch.random.fork_rng(devices=devices):
            yield
    finally:
        Environment.vmas_random_state[:] = shared
        np.random.set_state(np_state)  # noqa: NPY002
        random.setstate(py_state)


def random_policy(env: Any, generator: torch.Generator) -> Policy:
    """Uniform random actions, drawn from ``generator``: within each group's action bounds for
    continuous actions, one of the ``n`` actions for discrete ones (``Categorical`` or
    ``OneHot``, as MAgent2's are; action masks are not read).
    """
    from torchrl.data import Categorical, MultiCategorical, MultiOneHot, OneHot

    def act(td: Any) -> Any:
        for key in env.action_keys:
            spec = env.full_action_spec[key]
            space = getattr(spec, "space", None)
            if isinstance(spec, OneHot | Categorical) and not isinstance(
                spec, MultiOneHot | MultiCategorical
            ):
                n = int(spec.space.n)
                shape = spec.shape[:-1] if isinstance(spec, OneHot) else spec.shape
                index = torch.randint(n, shape, generator=generator)
                value = torch.nn.functional.one_hot(index, n) if isinstance(spec, OneHot) else index
                td.set(key, value.to(dtype=spec.dtype, device=spec.device))
                continue
            if space is None or not hasattr(space, "low"):
                raise CollabError(
                    f"random actions need a bounded continuous or a discrete action spec; {key} "
                    f"is {type(spec).__name__}: build the env with continuous_actions=True"
                )
            u = torch.rand(spec.shape, generator=generator)
            td.set(key, (space.low + (space.high - space.low) * u).to(spec.device))
        return td

    return act


def play(
    env: Any,
    policy: Policy | None = None,
    *,
    steps: int,
    seed: int = 0,
    deterministic: bool = True,
) -> Iterator[Any]:
    """Reset ``env``, then step it ``steps`` times; yield the reset TensorDict, then each
    stepped one (its ``"next"`` holds the reward and done).

    ``policy`` acts deterministically (``ExplorationType.DETERMINISTIC``), or, with
    ``deterministic=False``, samples its actions (``ExplorationType.RANDOM``, as in
    collection); None: uniform random actions from a generator seeded with ``seed``. Every
    vectorised copy keeps stepping after its done; the caller decides what a done ends. Each
    TensorDict is the env's own and changes with the next step: read (or clone) it before
    asking for the next.
    """
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise CollabError(f"steps={steps!r} must be an int >= 1")
    act = policy if policy is not None else random_policy(env, torch.Generator().manual_seed(seed))
    mode = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    with torch.no_grad(), set_exploration_type(mode):
        td = env.reset()
        yield td
        for _ in range(steps):
            td = env.step(act(td))
            yield td
            td = step_mdp(td)


def record_rollout(
    env: Any,
    policy: Policy | None = None,
    *,
    n_steps: int,
    seed: int = 0,
    labels: Sequence[int] | None = None,
    deterministic: bool = True,
    task: str | None = None,
) -> list[Trajectory]:
    """Roll out ``policy`` (None: random) in a TorchRL env; record every agent's position and
    velocity as its family has them (:func:`~collabmarl.rollout.states.state_reader`: VMAS,
    PettingZoo MPE, MAgent2; ``task`` names the env in its error for any other).

    Frame 0 is the state after reset, then one frame per step: T = n_steps + 1. Each of the
    env's vectorised copies becomes one Trajectory (its ``episode``), carrying ``labels``.
    A PettingZoo or MAgent2 env cannot step past the end of its episode (``max_cycles``), so
    there the rollout stops once every copy is done: T is then at most ``max_cycles + 1``.
    ``deterministic``: see :func:`play`.
    """
    positions, velocities = [], []
    reader = None
    for t, td in enumerate(
        play(env, policy, steps=n_steps, seed=seed, deterministic=deterministic)
    ):
        if reader is None:  # after reset: a SerialEnv starts its copies there
            reader = state_reader(env, task=task)
        pos, vel = reader()
        positions.append(pos)
        velocities.append(vel)
        if t > 0 and reader.family != "vmas" and bool(td["next", "done"].all()):
            break
    assert reader is not None
    pos, vel = np.stack(positions), np.stack(velocities)  # [T, n_envs, n, d]
    lab = None if labels is None else np.asarray(labels)
    return [
        Trajectory(pos[:, e], vel[:, e], None, reader.dt, lab, episode=e)
        for e in range(pos.shape[1])
    ]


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
    """Uniform random actions on a VMAS scenario (the paper's "initial" baseline).

    ``task`` is ``"vmas/balance"`` or a bare VMAS scenario name (``"discovery"``, ...), with
    ``scenario_kwargs`` for it (e.g. ``n_agents=4``); the episodes run as vectorised envs on
    the CPU. ``scenario``, a VMAS ``BaseScenario`` object, replaces the lookup by name (for
    scenarios that VMAS does not ship). For a BenchMARL task with its own settings, record
    :func:`~collabmarl.rollout.sources.random_source` instead.
    """
    from torchrl.envs.libs.vmas import VmasEnv

    name = task.split("/", 1)[1] if task.lower().startswith("vmas/") else task
    if isinstance(n_episodes, bool) or not isinstance(n_episodes, int) or n_episodes < 1:
        raise CollabError(f"n_episodes={n_episodes!r} must be an int >= 1")
    # vmas.scenarios as an attribute is a list of names; the package itself holds the files.
    folder = Path(str(importlib.import_module("vmas.scenarios").__file__)).parent
    if scenario is None and not any(folder.rglob(f"{name}.py")):
        raise CollabError(
            f"task={task!r}: no VMAS scenario named {name!r}; try vmas/balance, vmas/discovery, "
            "vmas/passage or vmas/wheel"
        )
    env = VmasEnv(
        scenario=name if scenario is None else scenario,
        num_envs=n_episodes,
        continuous_actions=True,
        seed=seed,
        device="cpu",
        **scenario_kwargs,
    )
    try:
        return record_rollout(env, n_steps=n_steps, seed=seed, labels=labels)
    finally:
        env.close()
