"""Thin adapters between trainers outside BenchMARL and COLLAB's PettingZoo wrapper and
cooperation monitor (:mod:`collabmarl.pettingzoo`). Each adapter imports its trainer only when
it is called, so ``import collabmarl.trainers`` needs none of them; the ``trainers`` extra
installs them.

Stable-Baselines3 (:func:`sb3_callback`): SuperSuit's parameter-sharing pattern,
``pettingzoo_env_to_vec_env_v1`` then ``concat_vec_envs_v1(..., base_class="stable_baselines3")``,
turns a parallel env of n agents into rows of one vector env, env-major: row r is agent
``r mod n`` of env copy ``r // n``.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache
from typing import Any

import numpy as np

from collabmarl.entropy import GraphConfig
from collabmarl.errors import CollabError
from collabmarl.labeling.monitor import CooperationMonitor, EpisodeReading
from collabmarl.labeling.pettingzoo import CoalitionLabelsParallel

__all__ = ["live_wrappers", "sb3_callback"]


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
        layer = getattr(copy, "par_env", copy)
        while not isinstance(layer, CoalitionLabelsParallel) and hasattr(layer, "env"):
            layer = layer.env
        if not isinstance(layer, CoalitionLabelsParallel):
            raise CollabError(
                f"env copy {type(copy).__name__} holds no coalition_labels_v0 wrapper; wrap the "
                "parallel env before pettingzoo_env_to_vec_env_v1."
            )
        found.append(layer)
    return found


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
