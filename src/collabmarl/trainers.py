"""Thin adapters between trainers outside BenchMARL and COLLAB's PettingZoo wrapper and
cooperation monitor (:mod:`collabmarl.pettingzoo`). Each adapter imports its trainer only when
it is called, so ``import collabmarl.trainers`` needs none of them; the ``trainers`` extra
installs them.

Stable-Baselines3 (:func:`sb3_callback`): SuperSuit's parameter-sharing pattern,
``pettingzoo_env_to_vec_env_v1`` then ``concat_vec_envs_v1(..., base_class="stable_baselines3")``,
turns a parallel env of n agents into rows of one vector env, env-major: row r is agent
``r mod n`` of env copy ``r // n``. :func:`sb3_vec_env` builds it so that ``PPO(seed=...)``
works.

RLlib (:func:`rllib_callback`, new API stack): ``ParallelPettingZooEnv`` (or ``PettingZooEnv``)
over the wrapped env builds its spaces from ``observation_space(agent)``, so the RLModule sees
the label columns; the callback reads each finished ``MultiAgentEpisode``'s observations.

skrl (:func:`skrl_env`): skrl's own ``wrap_env(env, wrapper="pettingzoo")`` reads the spaces of
``env.unwrapped``, the raw env under every wrapper, so an observation wrapper's columns break it;
:func:`skrl_env` is skrl's PettingZoo wrapper with the spaces of the env it is given.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache
from typing import Any

import numpy as np

from collabmarl.entropy import GraphConfig
from collabmarl.errors import CollabError
from collabmarl.labeling.monitor import CooperationMonitor, EpisodeReading
from collabmarl.labeling.pettingzoo import AECCoalitionLabels, CoalitionLabelsParallel

__all__ = [
    "coalition_wrapper",
    "live_wrappers",
    "rllib_callback",
    "sb3_callback",
    "sb3_vec_env",
    "skrl_env",
]


def sb3_callback(
    env: CoalitionLabelsParallel,
    *,
    positions: slice | Sequence[int],
    velocities: slice | Sequence[int] | None = None,
    graph: GraphConfig | None = None,
    dt: float | None = None,
    relabel_every: int | None = None,
    dynamic: Any = None,
    shuffle: int | None = None,
    prefix: str = "collab/",
) -> Any:
    """A Stable-Baselines3 ``BaseCallback`` that feeds a :class:`CooperationMonitor` from the
    observations of a SuperSuit vector env made from ``env``, and logs each episode's reading.

    Each step, row r of ``new_obs`` (the episode's last observation, from ``infos``, where the
    env copy has just reset) is agent ``r mod n`` of env copy ``r // n``; its columns
    ``positions`` (and ``velocities``) are that agent's. An episode's frames are the
    observations after each of its steps. Each episode's means (H1, H2, Hinf, n_communities,
    nmi, ari against the labels; :meth:`EpisodeReading.scalars`) go to SB3's logger as
    ``prefix + name`` (``record_mean``: averaged over the episodes between two dumps), and the
    readings are kept in the callback's ``readings``.

    With ``relabel_every``, after every ``relabel_every`` rollouts the monitor relabels by the
    rule of ``coalition=se`` (:meth:`CooperationMonitor.relabel`, ``dynamic`` and ``shuffle``
    as there; ``env`` must be wrapped with layout ``se`` or ``shuffle``) from the last
    ``dynamic.episodes`` training episodes (collected with the policy's sampled actions), sets
    the labels in every env copy (:func:`live_wrappers`: they must run in this process,
    ``concat_vec_envs_v1(num_cpus=0 or 1)``) and in ``env``, and re-encodes the observation
    SB3 carries into the next rollout. Updates are kept in ``updates`` and logged as
    ``prefix + "relabel/{n_coalitions,changed,nmi_previous,h2}"``.

    Args:
        env: the wrapped parallel env (:func:`~collabmarl.pettingzoo.coalition_labels_v0`) that
            the vector env was made from; its agents and labels.
        positions: the columns of an agent's observation holding its position (MPE:
            ``slice(2, 4)``).
        velocities: the columns holding its velocity (MPE: ``slice(0, 2)``); None: finite
            differences of positions with ``dt``.
    """
    return _sb3_class()(
        env, positions=positions, velocities=velocities, graph=graph, dt=dt,
        relabel_every=relabel_every, dynamic=dynamic, shuffle=shuffle, prefix=prefix,
    )  # fmt: skip


def sb3_vec_env(env: Any, copies: int, *, num_cpus: int = 0) -> Any:
    """SuperSuit's parameter-sharing vector env for Stable-Baselines3,
    ``concat_vec_envs_v1(pettingzoo_env_to_vec_env_v1(env), copies, num_cpus,
    base_class="stable_baselines3")``, with seeding that works.

    SuperSuit's SB3 wrapper passes ``seed(s)`` (which ``PPO(seed=s)`` calls) to its vector
    env, a gymnasium ``VectorEnv`` without a ``seed`` method, so it raises ``AttributeError``,
    and its ``reset`` ignores the seeds SB3 keeps. Here ``seed(s)`` is kept, as SB3's own
    vector envs keep it, for the next ``reset``, which resets env copy i with seed s + i
    (SuperSuit's ``reset(seed=...)``); later resets continue each copy's random stream. With
    ``num_cpus > 1`` SuperSuit seeds process p's j-th copy with s + p + j, so copies in different
    processes may share a seed; seed with ``num_cpus`` 0 or 1 where that matters.
    """
    from supersuit import concat_vec_envs_v1, pettingzoo_env_to_vec_env_v1

    vec = concat_vec_envs_v1(pettingzoo_env_to_vec_env_v1(env), copies, num_cpus=num_cpus)
    return _sb3_vec_class()(vec, len(env.possible_agents))


def live_wrappers(vec_env: Any) -> list[CoalitionLabelsParallel]:
    """The coalition-label wrapper of each env copy of a SuperSuit vector env (SB3's, and any
    ``VecEnvWrapper`` over it), in row order, where they run in this process.

    Raises:
        CollabError: where the copies run in other processes (``num_cpus > 1``), or hold no
            coalition-label wrapper.
    """
    inner = vec_env
    while hasattr(inner, "venv"):
        inner = inner.venv
    copies = getattr(inner, "vec_envs", None)
    if copies is None:
        raise CollabError(
            f"the vector env's copies run in {type(inner).__name__}, out of this process, where "
            "their labels cannot be set; make it with concat_vec_envs_v1(..., num_cpus=0) "
            "(or 1) to relabel during training."
        )
    found = []
    for copy in copies:
        layer = coalition_wrapper(copy)
        if not isinstance(layer, CoalitionLabelsParallel):
            raise CollabError(
                f"env copy {type(copy).__name__} holds no coalition_labels_v0 wrapper; wrap the "
                "parallel env before pettingzoo_env_to_vec_env_v1."
            )
        found.append(layer)
    return found


def coalition_wrapper(env: Any) -> CoalitionLabelsParallel | AECCoalitionLabels | None:
    """The coalition-label wrapper inside a trainer's env: the first met going down through
    the layers trainers put around a PettingZoo env (``par_env`` of SuperSuit's and RLlib's
    ``ParallelPettingZooEnv``, ``env`` of PettingZoo's, SuperSuit's and RLlib's
    ``PettingZooEnv`` wrappers); None where there is none."""
    layer, seen = env, set()
    while not isinstance(layer, CoalitionLabelsParallel | AECCoalitionLabels):
        if id(layer) in seen:
            return None
        seen.add(id(layer))
        inner = getattr(layer, "par_env", None)
        layer = inner if inner is not None else getattr(layer, "env", None)
        if layer is None:
            return None
    return layer


def skrl_env(env: Any) -> Any:
    """skrl's PettingZoo wrapper (``skrl.envs.wrappers.torch.PettingZooWrapper``, what
    ``wrap_env(env, wrapper="pettingzoo")`` gives) over a PettingZoo ``ParallelEnv``, whose
    observation, action and state spaces are the ones ``env`` declares
    (``observation_space(agent)``, ``action_space(agent)``, ``state_space``), not those of
    ``env.unwrapped``, the raw env, which skrl reads otherwise. With a coalition-label wrapper
    (or any observation wrapper) on top, skrl's models and memories are then built for the
    observations and states the wrapper returns; without the adapter ``reset()`` fails
    (``shape '[-1, 18]' is invalid for input of size 21``).

    Raises:
        CollabError: for an env that is not a PettingZoo ``ParallelEnv``.
    """
    from pettingzoo.utils.env import ParallelEnv

    if not isinstance(env, ParallelEnv):
        raise CollabError(
            f"env is a {type(env).__name__}; skrl steps PettingZoo's parallel API: give a "
            "ParallelEnv (an AECEnv becomes one by pettingzoo.utils.conversions.aec_to_parallel)."
        )
    return _skrl_class()(env)


def rllib_callback(
    *,
    positions: slice | Sequence[int],
    velocities: slice | Sequence[int] | None = None,
    graph: GraphConfig | None = None,
    dt: float | None = None,
    prefix: str = "collab",
) -> type:
    """An RLlib ``RLlibCallback`` class (new API stack) that feeds a
    :class:`CooperationMonitor` from each finished ``MultiAgentEpisode``; give it to
    ``config.callbacks(...)``. RLlib makes an instance per env runner (and one for the
    algorithm, which sees no episode).

    At ``on_episode_end``, the episode's frames are its agents' observations after each step
    (``get_observations`` of each chunk the episode was sampled in, ``prev_episode_chunks``
    then the last, without each chunk's first: the reset observation, or the last one of the
    chunk before), agents in ``possible_agents`` order; columns ``positions`` (and
    ``velocities``) of an agent's observation are its own. The labels compared with are the
    ones the env copy's wrapper (:func:`coalition_wrapper`) holds at the episode's end. Each
    episode's means (:meth:`EpisodeReading.scalars`: H1, H2, Hinf, n_communities, nmi, ari)
    are logged with ``metrics_logger.log_value((prefix, name), value, reduce="mean")``, so
    ``result["env_runners"][prefix][name]`` is their mean over the iteration's episodes (over
    each env runner's, then across env runners); the readings are kept in the instance's
    ``readings``.

    Args:
        positions: the columns of an agent's observation holding its position (MPE:
            ``slice(2, 4)``).
        velocities: the columns holding its velocity (MPE: ``slice(0, 2)``); None: finite
            differences of positions with ``dt``.
        graph, dt: as :class:`CooperationMonitor` takes them.
        prefix: the metrics' key in ``result["env_runners"]``.

    Raises:
        CollabError: at an episode's end, where the env holds no coalition-label wrapper, or
            an agent has not observed every step (agents that leave an episode are not
            supported here).
    """
    settings = {"positions": positions, "velocities": velocities, "graph": graph, "dt": dt,
                "prefix": prefix}  # fmt: skip
    return type("CooperationCallback", (_rllib_class(),), {"settings": settings})


@cache
def _sb3_vec_class() -> type:
    """The seeded SB3 vector env class, defined on first use (SuperSuit and SB3 only then)."""
    from supersuit.vector.sb3_vector_wrapper import SB3VecEnvWrapper

    class SeededSB3VecEnv(SB3VecEnvWrapper):  # type: ignore[misc]
        """See :func:`sb3_vec_env`."""

        def __init__(self, venv: Any, n_agents: int) -> None:
            super().__init__(venv)
            self.n_agents = n_agents
            self._seed: int | None = None

        def seed(self, seed: int | None = None) -> list[int | None]:
            """Keep ``seed`` for the next reset; the seed of each row's env copy."""
            self._seed = None if seed is None else int(seed)
            if self._seed is None:
                return [None] * self.num_envs
            return [self._seed + r // self.n_agents for r in range(self.num_envs)]

        def reset(self, seed: int | None = None, options: dict | None = None) -> Any:
            seed, self._seed = (self._seed if seed is None else seed), None
            observations, self.reset_infos = self.venv.reset(seed=seed, options=options)
            return observations

    return SeededSB3VecEnv


@cache
def _sb3_class() -> type:
    """The callback class, defined on first use so that SB3 is imported only then."""
    from stable_baselines3.common.callbacks import BaseCallback

    class CooperationCallback(BaseCallback):  # type: ignore[misc]
        """See :func:`sb3_callback`."""

        def __init__(
            self,
            env: CoalitionLabelsParallel,
            *,
            positions: Any,
            velocities: Any,
            graph: GraphConfig | None,
            dt: float | None,
            relabel_every: int | None,
            dynamic: Any,
            shuffle: int | None,
            prefix: str,
        ) -> None:
            super().__init__()
            if not isinstance(env, CoalitionLabelsParallel):
                raise CollabError(
                    f"env is a {type(env).__name__}; give the coalition_labels_v0 parallel env "
                    "that the vector env was made from."
                )
            if relabel_every is not None and (
                isinstance(relabel_every, bool)
                or not isinstance(relabel_every, int)
                or relabel_every < 1
            ):
                raise CollabError(
                    f"relabel_every={relabel_every!r} must be a number of rollouts >= 1, or None."
                )
            if relabel_every is not None and not env.coalition_labels.config.is_dynamic:
                raise CollabError(
                    f"relabel_every={relabel_every} relabels, but env was wrapped with the static "
                    f"layout {env.coalition_labels.config.layout!r}; wrap it with layout='se' "
                    "(or 'shuffle'), whose dynamic.max_coalitions fixes the label columns."
                )
            if relabel_every is not None and len(env.coalition_labels.groups) > 1:
                raise CollabError(
                    f"relabel_every={relabel_every} relabels one group of agents, but env has "
                    f"the groups {', '.join(env.coalition_labels.groups)}; relabel them "
                    "yourself with a CooperationMonitor per group."
                )
            self.env = env
            self.agents = list(env.possible_agents)
            self.columns = (positions, velocities)
            self.settings = {"graph": graph, "dt": dt, "dynamic": dynamic, "shuffle": shuffle}
            self.relabel_every = relabel_every
            self.prefix = prefix
            self.monitor: CooperationMonitor | None = None
            self.readings: list[EpisodeReading] = []
            self.updates: list[Any] = []
            self.rollouts = 0
            self.copies: list[CoalitionLabelsParallel] = []

        def _on_training_start(self) -> None:
            rows, n = int(self.training_env.num_envs), len(self.agents)
            if rows % n:
                raise CollabError(
                    f"the vector env has {rows} rows, not a multiple of the env's {n} agents; "
                    "make it from this env with pettingzoo_env_to_vec_env_v1."
                )
            self.monitor = CooperationMonitor(
                n, n_envs=rows // n, labels=self.env.coalitions(), **self.settings
            )
            if self.relabel_every is not None:
                self.copies = live_wrappers(self.training_env)

        def _on_step(self) -> bool:
            assert self.monitor is not None
            n, copies = len(self.agents), self.monitor.n_envs
            frames = np.array(self.locals["new_obs"], dtype=np.float64, copy=True)
            dones = np.asarray(self.locals["dones"], dtype=bool)
            for row, info in enumerate(self.locals["infos"]):
                if dones[row] and "terminal_observation" in info:
                    frames[row] = info["terminal_observation"]
            frames = frames.reshape(copies, n, -1)
            pos_cols, vel_cols = self.columns
            velocities = None if vel_cols is None else frames[..., vel_cols]
            done = dones.reshape(copies, n).all(axis=1)
            for reading in self.monitor.step(frames[..., pos_cols], velocities, done=done):
                self.readings.append(reading)
                for key, value in reading.scalars().items():
                    if np.isfinite(value):
                        self.logger.record_mean(self.prefix + key, value)
            return True

        def _on_rollout_end(self) -> None:
            if self.relabel_every is None:
                return
            assert self.monitor is not None
            self.rollouts += 1
            enough = len(self.monitor.episodes) >= self.monitor.dynamic.episodes
            if self.rollouts % self.relabel_every or not enough:
                return
            update = self.monitor.relabel()
            self.env.set_labels(update.labels)
            last: Any = self.model._last_obs  # the observation the next rollout starts from
            n = len(self.agents)
            for e, copy in enumerate(self.copies):
                copy.set_labels(update.labels)
                rows = last[e * n : (e + 1) * n]
                new = copy.relabel(dict(zip(self.agents, rows, strict=True)))
                last[e * n : (e + 1) * n] = np.stack([new[a] for a in self.agents])
            self.updates.append(update)
            for key in ("n_coalitions", "changed", "nmi", "h2"):
                name = "nmi_previous" if key == "nmi" else key
                self.logger.record(f"{self.prefix}relabel/{name}", float(getattr(update, key)))

    return CooperationCallback


@cache
def _rllib_class() -> type:
    """The callback's base class, defined on first use so that RLlib is imported only then;
    :func:`rllib_callback` subclasses it with its settings."""
    from ray.rllib.callbacks.callbacks import RLlibCallback

    class RLlibCooperationCallback(RLlibCallback):  # type: ignore[misc]
        """See :func:`rllib_callback`."""

        settings: dict[str, Any]

        def __init__(self) -> None:
            super().__init__()
            self.monitor: CooperationMonitor | None = None
            self.readings: list[EpisodeReading] = []

        def on_episode_end(
            self,
            *,
            episode: Any,
            prev_episode_chunks: list[Any] | None = None,
            metrics_logger: Any = None,
            env: Any = None,
            env_index: int = 0,
            **kwargs: Any,
        ) -> None:
            copies = getattr(env, "envs", None)
            wrapper = coalition_wrapper(env if copies is None else copies[env_index])
            if wrapper is None:
                raise CollabError(
                    f"env {type(env).__name__} holds no coalition_labels_v0 wrapper; make the "
                    "RLlib env as ParallelPettingZooEnv(coalition_labels_v0(env, layout))."
                )
            agents = list(wrapper.possible_agents)
            frames = _episode_frames([*(prev_episode_chunks or []), episode], agents)
            s = self.settings
            if self.monitor is None:
                self.monitor = CooperationMonitor(len(agents), graph=s["graph"], dt=s["dt"])
            self.monitor.set_labels(wrapper.coalitions())
            # frames[..., cols], never frames[t, :, cols]: with a list of columns, NumPy's
            # mixed indexing would put the columns first ([2, n], not [n, 2]).
            positions = frames[..., s["positions"]]
            velocities = None if s["velocities"] is None else frames[..., s["velocities"]]
            for t in range(len(frames)):
                vel = None if velocities is None else velocities[t]
                for reading in self.monitor.step(positions[t], vel, done=t == len(frames) - 1):
                    self.readings.append(reading)
                    for key, value in reading.scalars().items():
                        if np.isfinite(value) and metrics_logger is not None:
                            metrics_logger.log_value((s["prefix"], key), value, reduce="mean")

    return RLlibCooperationCallback


def _episode_frames(chunks: list[Any], agents: list[str]) -> np.ndarray:
    """``[T, n_agents, obs]``: every agent's observation after each of the episode's T steps,
    from its chunks in order (each chunk's first observation is the reset one, or the last of
    the chunk before, and is dropped)."""
    per_agent: dict[str, list[np.ndarray]] = {a: [] for a in agents}
    for chunk in chunks:
        observed = chunk.get_observations(agent_ids=agents)
        for agent in agents:
            obs = np.asarray(observed.get(agent, np.zeros((0, 0))), dtype=np.float64)
            per_agent[agent].extend(list(obs[1:]))
    lengths = {a: len(v) for a, v in per_agent.items()}
    if len(set(lengths.values())) != 1 or not lengths[agents[0]]:
        raise CollabError(
            f"the episode's agents observed different numbers of steps ({lengths}); the "
            "cooperation monitor needs every agent's observation at every step, as MPE gives."
        )
    return np.stack([np.stack(per_agent[a]) for a in agents], axis=1)


@cache
def _skrl_class() -> type:
    """The skrl wrapper class, defined on first use so that skrl is imported only then."""
    from skrl.envs.wrappers.torch.pettingzoo_envs import PettingZooWrapper

    class WrappedSpacesPettingZooWrapper(PettingZooWrapper):  # type: ignore[misc]
        """See :func:`skrl_env`."""

        def __init__(self, env: Any) -> None:
            super().__init__(env)
            agents = list(env.possible_agents)
            state = getattr(env, "state_space", None)
            self._spaces = {
                "observation": {a: env.observation_space(a) for a in agents},
                "action": {a: env.action_space(a) for a in agents},
                "state": {a: state for a in agents},
            }

        @property
        def observation_spaces(self) -> dict[str, Any]:
            return self._spaces["observation"]

        @property
        def action_spaces(self) -> dict[str, Any]:
            return self._spaces["action"]

        @property
        def state_spaces(self) -> dict[str, Any]:
            return self._spaces["state"]

    return WrappedSpacesPettingZooWrapper
