"""COLLAB for PettingZoo: coalition labels in each agent's observation and in the state, for any
trainer that meets multi-agent envs through PettingZoo (public path: :mod:`collabmarl.pettingzoo`).

:func:`coalition_labels_v0` wraps a ``ParallelEnv`` or an ``AECEnv`` and returns the same kind,
with the semantics of ``coalition=`` in BenchMARL (:class:`~collabmarl.labeling.CoalitionLabel`):

- the layout is what ``coalition.layout`` takes, parsed and resolved by
  :class:`~collabmarl.labeling.CoalitionConfig`, with its errors; a layout other than a mapping
  applies to each agent group on its own, groups as BenchMARL's PettingZoo tasks form them
  (:func:`agent_groups`), agents in ``possible_agents`` order within each;
- a flat ``Box [d]`` gains k columns (1 for ``scalar``, K for ``onehot``:
  :func:`~collabmarl.labeling.encode_labels`), then d more with ``aggregate`` (the mean
  observation of the agent's coalition); an image ``Box [H, W, C]`` gains k constant planes,
  channels last (and C more with ``aggregate``);
- the global state, where the env has one, gains the label features of every agent.

Labels are keyed by agent name, so an agent that leaves and comes back keeps its label. The
label columns are bounded by the labels the wrapper can take, 0..K-1, so every observation it
returns lies in its space whatever :meth:`~CoalitionLabelsParallel.set_labels` sets.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import gymnasium
import numpy as np
import torch
from pettingzoo.utils.env import AECEnv, ParallelEnv
from pettingzoo.utils.wrappers import BaseParallelWrapper, BaseWrapper

from collabmarl.errors import CollabError, brief
from collabmarl.labeling.config import CoalitionConfig
from collabmarl.labeling.transform import encode_labels

__all__ = [
    "AECCoalitionLabels",
    "CoalitionLabels",
    "CoalitionLabelsParallel",
    "agent_groups",
    "coalition_labels_v0",
]

_SPACES = (
    "coalition_labels_v0 labels a flat Box [d] or an image Box [H, W, C] (channels last); "
    "flatten other spaces first: supersuit.observation_lambda_v0(env, lambda obs, space: "
    "gymnasium.spaces.flatten(space, obs), gymnasium.spaces.flatten_space)"
)


def agent_groups(agents: Iterable[str]) -> dict[str, list[str]]:
    """The agent groups of a PettingZoo env as BenchMARL's PettingZoo tasks form them (TorchRL's
    ``PettingZooEnv(parallel=True)`` default): agents named ``<name>_<int>`` share the group
    ``<name>``; any other agent is a group of its own. Groups and their agents are in
    ``possible_agents`` order.

    >>> agent_groups(["adversary_0", "agent_0", "agent_1"])
    {'adversary': ['adversary_0'], 'agent': ['agent_0', 'agent_1']}
    >>> agent_groups(["eve_0", "bob", "alice_x"])
    {'eve': ['eve_0'], 'bob': ['bob'], 'alice_x': ['alice_x']}
    """
    groups: dict[str, list[str]] = {}
    for agent in agents:
        match = re.fullmatch(r"(.+)_[+-]?\d+", agent)
        groups.setdefault(match.group(1) if match else agent, []).append(agent)
    return groups


def coalition_labels_v0(
    env: ParallelEnv | AECEnv,
    layout: Any,
    encoding: str = "scalar",
    aggregate: bool = False,
    *,
    dynamic: Any = None,
) -> CoalitionLabelsParallel | AECCoalitionLabels:
    """Append each agent's coalition label (and with ``aggregate`` its coalition's mean
    observation) to its observation, and every agent's label to the state.

    Args:
        env: a PettingZoo ``ParallelEnv`` or ``AECEnv``; the wrapper is of the same kind.
        layout: what ``coalition.layout`` takes: a list of labels, ``contiguous:K``,
            ``roundrobin:K``, ``single``, ``individual``, a mapping of agent group to layout
            (:func:`agent_groups` names the groups), or a dynamic layout ``se`` / ``shuffle``,
            whose labels start from ``dynamic.start`` and change by :meth:`set_labels`.
        encoding: ``scalar`` (the raw label, eq. 3.1 of the paper) or ``onehot``.
        aggregate: also append the mean observation of the agent's coalition (the paper's
            Table 2 "Aggr."), over the coalition's agents present at that step.
        dynamic: with ``se`` or ``shuffle``, a :class:`~collabmarl.labeling.DynamicConfig` or a
            mapping of its fields; its ``max_coalitions`` K is the one-hot width and the most
            coalitions :meth:`set_labels` may use.

    Raises:
        CollabError: for a layout ``coalition.layout`` refuses, one that does not fit the
            env's groups, ``auto`` or ``none``, a space that cannot take a label (naming the
            agent and the space), or ``aggregate`` over a coalition whose agents' spaces differ.
    """
    if not isinstance(env, ParallelEnv | AECEnv):
        raise CollabError(
            f"env is a {type(env).__name__}, not a PettingZoo ParallelEnv or AECEnv; wrap the "
            "env that pettingzoo's parallel_env() or env() returns."
        )
    labeler = CoalitionLabels(env, layout, encoding=encoding, aggregate=aggregate, dynamic=dynamic)
    if isinstance(env, ParallelEnv):
        return CoalitionLabelsParallel(env, labeler)
    return AECCoalitionLabels(env, labeler)


class CoalitionLabels:
    """The labels of one env's agents and what they append: the part the parallel and the AEC
    wrappers share. Build it with :func:`coalition_labels_v0`."""

    def __init__(
        self, env: Any, layout: Any, *, encoding: str, aggregate: bool, dynamic: Any
    ) -> None:
        if isinstance(layout, str) and layout.strip() in ("auto", "none"):
            raise CollabError(
                f"coalition.layout={layout!r}: "
                + (
                    "auto stands for a BenchMARL task's default (conf/task_coalitions.yaml); "
                    "give the layout itself, e.g. 'roundrobin:3' for simple_spread."
                    if layout.strip() == "auto"
                    else "none adds nothing; use the env unwrapped."
                )
            )
        self.config = CoalitionConfig(
            layout=layout, encoding=encoding, aggregate=aggregate, dynamic=dynamic
        )
        self.encoding = encoding
        self.aggregate = aggregate
        self.agents: list[str] = list(env.possible_agents)
        self.groups = agent_groups(self.agents)
        kind, arg = self.config.parsed_layout
        unknown = [g for g, _ in arg if g not in self.groups] if kind == "groups" else []
        if unknown:
            raise CollabError(
                f"coalition.layout={brief(layout)} names the group {unknown[0]!r}, which this "
                f"env does not have; its groups are {', '.join(self.groups)} (agent_groups)."
            )
        self.group_of = {a: g for g, members in self.groups.items() for a in members}
        self.n_coalitions: dict[str, int] = {}
        """K of each group: labels lie in 0..K-1; the one-hot width."""
        start: dict[str, int] = {}
        for group, members in self.groups.items():
            labels = self.config.initial_labels(len(members), group=group)
            assert labels is not None  # none is refused above
            self.n_coalitions[group] = self.config.n_coalitions or int(labels.max()) + 1
            start.update(zip(members, labels.tolist(), strict=True))
        self.base = {a: _checked_space(a, env.observation_space(a), aggregate) for a in self.agents}
        self.bounded = {
            a: bool(np.isfinite(b.low).any() or np.isfinite(b.high).any())
            for a, b in self.base.items()
        }
        """Whether an agent's space has a finite bound, the only case where clipping can act."""
        self.width = {g: 1 if encoding == "scalar" else k for g, k in self.n_coalitions.items()}
        self.spaces = {a: self._space(a) for a in self.agents}
        state = getattr(env, "state_space", None)
        self.state_space = None if state is None else self._state_space(state)
        self.labels: dict[str, int] = {}
        self.features: dict[str, np.ndarray] = {}
        """Each agent's label features [k] (float32)."""
        self.rows: dict[str, np.ndarray] = {}
        """The same in the agent's dtype and shape: [k], or [H, W, k] planes for an image."""
        self.set_labels(start)

    def set_labels(self, labels: Mapping[str, int] | Sequence[int] | np.ndarray) -> None:
        """New labels: a label per agent of ``possible_agents`` (in that order), or a mapping
        of agent to label for some of them (the others keep theirs). Each group's labels must
        lie in 0..K-1, K fixed when the env was wrapped."""
        new = dict(self.labels)
        new.update(self._as_mapping(labels))
        for group, members in self.groups.items():
            values = [new[a] for a in members]
            k = self.n_coalitions[group]
            if min(values) < 0 or max(values) >= k:
                if min(values) < 0:
                    fix = "a label is its coalition's index, counted from 0"
                elif self.config.is_dynamic:
                    fix = f"wrap with dynamic={{'max_coalitions': {max(values) + 1}}} or more"
                else:
                    fix = "wrap with layout='se' and dynamic={'max_coalitions': K} for K coalitions"
                raise CollabError(
                    f"labels {values} of group '{group}' must lie in 0..{k - 1}: the "
                    f"observation space holds {k} coalitions, fixed when the env was wrapped; "
                    f"{fix}."
                )
        if self.aggregate:
            self._check_coalition_spaces(new)
        self.labels = new
        for group, members in self.groups.items():
            rows = encode_labels(
                torch.as_tensor([new[a] for a in members]), self.encoding, self.n_coalitions[group]
            ).numpy()
            for agent, row in zip(members, rows, strict=True):
                space = self.base[agent]
                self.features[agent] = row
                self.rows[agent] = np.broadcast_to(
                    row.astype(space.dtype), (*space.shape[:-1], row.size)
                )
        self.coalition = {
            a: [m for m in self.groups[self.group_of[a]] if new[m] == new[a]] for a in self.agents
        }

    def coalitions(self) -> np.ndarray:
        """A coalition id per agent of ``possible_agents`` (int64): its label plus the K of the
        groups before its own."""
        offset, start = {}, 0
        for group, k in self.n_coalitions.items():
            offset[group], start = start, start + k
        return np.array([offset[self.group_of[a]] + self.labels[a] for a in self.agents])

    def label(
        self,
        agent: str,
        obs: np.ndarray,
        observe: Callable[[str], Any],
        present: Any,
        means: dict[tuple[str, int], np.ndarray] | None = None,
    ) -> Any:
        """``obs`` of ``agent`` with its label features, then with ``aggregate`` the mean
        observation of its coalition, ``observe(m)`` over the coalition's agents m in
        ``present`` and the agent itself (:func:`~collabmarl.labeling.coalition_means`, over
        those agents). The mean is clipped to the space's bounds, which it lies within but
        for rounding. ``means`` caches each coalition's mean by (group, label), for callers
        whose agents all see the same ``present``."""
        space = self.base[agent]
        if not self.aggregate:
            return np.concatenate((obs, self.rows[agent]), axis=-1).astype(space.dtype, copy=False)
        key = (self.group_of[agent], self.labels[agent])
        mean = None if means is None else means.get(key)
        if mean is None:
            mean = self._coalition_mean(agent, obs, observe, present)
            if means is not None:
                means[key] = mean
        return np.concatenate((obs, self.rows[agent], mean), axis=-1).astype(
            space.dtype, copy=False
        )

    def _coalition_mean(
        self, agent: str, obs: np.ndarray, observe: Callable[[str], Any], present: Any
    ) -> np.ndarray:
        peers = [obs if m == agent else observe(m) for m in self.coalition[agent]
                 if m == agent or m in present]  # fmt: skip
        space = self.base[agent]
        if len(peers) == 1:  # the mean of one observation is itself, bit for bit
            mean = np.asarray(obs)
        else:
            mean = np.add.reduce(np.stack(peers), axis=0, dtype=np.float64) / len(peers)
        if self.bounded[agent]:
            mean = np.clip(mean, space.low, space.high)
        return mean

    def label_all(self, observations: dict[str, Any]) -> dict[str, Any]:
        """A parallel env's observations, each labeled (keys that are not agents pass as they
        are); with ``aggregate`` each coalition's mean is taken once."""
        out = dict(observations)
        means: dict[tuple[str, int], np.ndarray] = {}
        for agent, obs in observations.items():
            if agent in self.rows:
                out[agent] = self.label(agent, obs, observations.__getitem__, observations, means)
        return out

    def strip(self, agent: str, obs: np.ndarray) -> np.ndarray:
        """An observation this wrapper returned, without what it appended: the env's own."""
        return obs[..., : self.base[agent].shape[-1]]

    def label_state(self, state: np.ndarray) -> np.ndarray:
        """The global state with every agent's label features appended to its last dimension
        (as constant planes for an image state), agents in ``possible_agents`` order."""
        state = np.asarray(state)
        values = np.concatenate([self.features[a] for a in self.agents]).astype(state.dtype)
        planes = np.broadcast_to(values, (*state.shape[:-1], values.size))
        return np.concatenate([state, planes], axis=-1)

    def _as_mapping(self, labels: Any) -> dict[str, int]:
        if isinstance(labels, Mapping):
            unknown = [a for a in labels if a not in self.group_of]
            if unknown:
                raise CollabError(
                    f"labels name {brief(unknown)}, which are not agents of this env; its "
                    f"possible_agents are {brief(self.agents, 200)}."
                )
            items = list(labels.items())
        else:
            values = np.asarray(labels).ravel().tolist()
            if len(values) != len(self.agents):
                raise CollabError(
                    f"labels {brief(values)} has {len(values)} entries but the env has "
                    f"{len(self.agents)} possible_agents; give one label per agent, in "
                    "possible_agents order, or a mapping of agent to label."
                )
            items = list(zip(self.agents, values, strict=True))
        out = {}
        for agent, value in items:
            if isinstance(value, bool) or not isinstance(value, int | np.integer):
                if isinstance(value, float) and value.is_integer():
                    value = int(value)
                else:
                    raise CollabError(
                        f"labels give agent {agent!r} the label {value!r}, which is not an "
                        "integer; labels are coalition indices 0, 1, 2, ..."
                    )
            out[agent] = int(value)
        return out

    def _check_coalition_spaces(self, labels: dict[str, int]) -> None:
        for group, members in self.groups.items():
            for label in sorted({labels[a] for a in members}):
                inside = [a for a in members if labels[a] == label]
                first = self.base[inside[0]]
                other = next((a for a in inside if self.base[a] != first), None)
                if other is not None:
                    raise CollabError(
                        f"aggregate=True averages the observations of a coalition, but "
                        f"coalition {label} of group '{group}' holds {inside[0]!r}, which "
                        f"observes {first}, and {other!r}, which observes {self.base[other]}; "
                        "put agents whose spaces differ in different coalitions, or "
                        "aggregate=False."
                    )

    def _space(self, agent: str) -> gymnasium.spaces.Box:
        space = self.base[agent]
        k = self.width[self.group_of[agent]]
        high = 1 if self.encoding == "onehot" else self.n_coalitions[self.group_of[agent]] - 1
        _check_fits(f"agent {agent!r}", space, high)
        shape = (*space.shape[:-1], k)
        lows = [space.low, np.zeros(shape, space.dtype)]
        highs = [space.high, np.full(shape, high, space.dtype)]
        if self.aggregate:
            lows.append(space.low)
            highs.append(space.high)
        return gymnasium.spaces.Box(
            np.concatenate(lows, axis=-1),
            np.concatenate(highs, axis=-1),
            dtype=space.dtype,  # type: ignore[arg-type]  # gymnasium 1.2 hints scalar types only
        )

    def _state_space(self, state: Any) -> gymnasium.spaces.Box:
        if not isinstance(state, gymnasium.spaces.Box) or len(state.shape) not in (1, 3):
            raise CollabError(
                f"the env's state_space is {state}; coalition_labels_v0 labels a flat Box [d] "
                "or an image Box [H, W, C] state."
            )
        lows, highs = [state.low], [state.high]
        for agent in self.agents:
            group = self.group_of[agent]
            high = 1 if self.encoding == "onehot" else self.n_coalitions[group] - 1
            _check_fits("the state", state, high)
            shape = (*state.shape[:-1], self.width[group])
            lows.append(np.zeros(shape, state.dtype))
            highs.append(np.full(shape, high, state.dtype))
        return gymnasium.spaces.Box(
            np.concatenate(lows, axis=-1),
            np.concatenate(highs, axis=-1),
            dtype=state.dtype,  # type: ignore[arg-type]  # gymnasium 1.2 hints scalar types only
        )


def _checked_space(agent: str, space: Any, aggregate: bool) -> gymnasium.spaces.Box:
    if not isinstance(space, gymnasium.spaces.Box) or len(space.shape) not in (1, 3):
        raise CollabError(f"agent {agent!r} observes {space}; {_SPACES}.")
    if aggregate and not np.issubdtype(space.dtype, np.floating):
        raise CollabError(
            f"agent {agent!r} observes {space}, of integer dtype {space.dtype}, which cannot hold "
            "a coalition's mean observation (aggregate=True); cast it to float first "
            "(supersuit.dtype_v0(env, np.float32)), or aggregate=False."
        )
    return space


def _check_fits(what: str, space: gymnasium.spaces.Box, high: int) -> None:
    dtype: Any = space.dtype
    if np.issubdtype(dtype, np.integer) and high > np.iinfo(dtype).max:
        raise CollabError(
            f"{what} has dtype {dtype}, which cannot hold the label {high}; cast it first "
            "(supersuit.dtype_v0(env, np.float32)) or use fewer coalitions."
        )


class _Labeled:
    """What both wrappers add to the PettingZoo API: the labels, read and set."""

    coalition_labels: CoalitionLabels

    @property
    def labels(self) -> dict[str, int]:
        """The label of each agent of ``possible_agents``, in that order."""
        return dict(self.coalition_labels.labels)

    def coalitions(self) -> np.ndarray:
        """A coalition per agent of ``possible_agents`` across all groups: the label plus the
        K of the groups before the agent's (with one group, the labels themselves)."""
        return self.coalition_labels.coalitions()

    def set_labels(self, labels: Mapping[str, int] | Sequence[int] | np.ndarray) -> None:
        """Change the labels, by the rules of ``coalition=se``: each group's labels in
        0..K-1, K fixed when the env was wrapped (``dynamic.max_coalitions``, or a static
        layout's largest label + 1). ``labels``: a label per agent of ``possible_agents``,
        in that order, or a mapping of agent to label for some of them.

        Meant between episodes. Mid-episode it takes effect at once: every observation and
        state returned after the call (``step``, ``observe``, ``last``, ``state``) carries the
        new labels, and those already returned keep the old ones (a parallel wrapper's
        ``relabel`` re-encodes them)."""
        self.coalition_labels.set_labels(labels)


class CoalitionLabelsParallel(_Labeled, BaseParallelWrapper):
    """A ``ParallelEnv`` whose observations (and state) carry coalition labels
    (:func:`coalition_labels_v0`)."""

    def __init__(self, env: ParallelEnv, labels: CoalitionLabels) -> None:
        super().__init__(env)
        self.coalition_labels = labels
        self.observation_spaces = labels.spaces
        if labels.state_space is not None:
            self.state_space = labels.state_space

    def relabel(self, observations: dict[str, Any]) -> dict[str, Any]:
        """Observations this wrapper returned, re-encoded with the current labels (the env's
        own columns kept), as an observation carried over a :meth:`set_labels` needs."""
        lab = self.coalition_labels
        return lab.label_all(
            {a: lab.strip(a, o) if a in lab.rows else o for a, o in observations.items()}
        )

    def reset(self, seed: int | None = None, options: dict | None = None) -> Any:
        observations, infos = self.env.reset(seed=seed, options=options)
        return self.coalition_labels.label_all(observations), infos

    def step(self, actions: dict[str, Any]) -> Any:
        observations, rewards, terminations, truncations, infos = self.env.step(actions)
        observations = self.coalition_labels.label_all(observations)
        return observations, rewards, terminations, truncations, infos

    def observation_space(self, agent: str) -> gymnasium.spaces.Space:
        return self.coalition_labels.spaces[agent]

    def state(self) -> np.ndarray:
        return self.coalition_labels.label_state(self.env.state())


class AECCoalitionLabels(_Labeled, BaseWrapper):
    """An ``AECEnv`` whose observations (and state) carry coalition labels
    (:func:`coalition_labels_v0`)."""

    def __init__(self, env: AECEnv, labels: CoalitionLabels) -> None:
        super().__init__(env)
        self.coalition_labels = labels
        self.observation_spaces = labels.spaces
        if labels.state_space is not None:
            self.state_space = labels.state_space

    def observe(self, agent: str) -> Any:
        obs = self.env.observe(agent)
        if obs is None:
            return None
        return self.coalition_labels.label(agent, obs, self.env.observe, set(self.env.agents))

    def observation_space(self, agent: str) -> gymnasium.spaces.Space:
        return self.coalition_labels.spaces[agent]

    def state(self) -> np.ndarray:
        return self.coalition_labels.label_state(self.env.state())
