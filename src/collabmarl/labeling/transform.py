"""The COLLAB TorchRL transform: append coalition labels (and aggregates) to observations."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from tensordict import TensorDictBase
from torch import Tensor
from torchrl.data import Composite, TensorSpec, Unbounded
from torchrl.envs import Transform

from collabmarl.errors import CollabError
from collabmarl.labeling.config import ENCODINGS

__all__ = ["CoalitionLabel", "encode_labels", "coalition_means"]


def encode_labels(labels: Tensor, encoding: str, n_coalitions: int) -> Tensor:
    """Label features ``[n_agents, k]``: the raw label (eq. 3.1, k = 1) or one-hot (k = K).

    >>> encode_labels(torch.tensor([0, 0, 1]), "onehot", 2).tolist()
    [[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]]
    >>> encode_labels(torch.tensor([0, 0, 1]), "scalar", 2).tolist()
    [[0.0], [0.0], [1.0]]
    """
    if encoding == "scalar":
        return labels.to(torch.float32).unsqueeze(-1)
    return torch.nn.functional.one_hot(labels, n_coalitions).to(torch.float32)


def coalition_means(labels: Tensor) -> Tensor:
    """Averaging matrix ``M [n, n]`` with ``(M @ obs)_i`` the mean observation of i's coalition.

    .. math:: M_{ij} = \\frac{[c_i = c_j]}{|C_{c_i}|}

    >>> coalition_means(torch.tensor([0, 0, 1])).tolist()
    [[0.5, 0.5, 0.0], [0.5, 0.5, 0.0], [0.0, 0.0, 1.0]]
    """
    same = (labels.unsqueeze(0) == labels.unsqueeze(1)).to(torch.float32)
    return same / same.sum(dim=1, keepdim=True)


class CoalitionLabel(Transform):
    """Append each agent's coalition label, and optionally its coalition's mean observation.

    Reads and rewrites ``(group, "observation")`` of shape ``[*batch, n_agents, *features]``,
    extending its last dimension by k + (d with ``aggregate``): first the label features (k = 1
    for ``scalar``, K for ``onehot``), then d more holding the mean observation of the agent's
    coalition (the paper's Table 2 "Aggr."). A flat observation ``[..., n_agents, d]`` becomes
    ``[..., n_agents, d + k]``; an image ``[..., n_agents, H, W, C]`` (``feature_dims=3``) gets
    k constant label planes, ``[..., n_agents, H, W, C + k]``.

    With ``state_key``, the label features of all the group's agents, flattened (n_agents * k
    values), are appended to the last dimension of that global state as well (as constant
    planes, for an image state): the centralised critics and mixers of a task with a state read
    it instead of the observations (``docs/stack.md``). The coalition means are not: they are a
    function of the observations, which the state stands in for.

    Labels live in buffers, so that :meth:`set_labels` can change them during training (in the
    observation and the state alike) and they follow ``.to(device)``.

    Args:
        labels: one integer coalition label per agent of ``group``.
        group: the agent group whose observation is labeled.
        encoding: ``scalar`` or ``onehot``.
        label: whether to append the label features.
        aggregate: whether to append the coalition-mean observation.
        n_coalitions: one-hot width; defaults to ``max(labels) + 1``.
        feature_dims: dimensions of one agent's observation (1 for a vector, 3 for an image).
        state_key: the env's global state, to label too; None: no state is labeled.
    """

    def __init__(
        self,
        labels: Sequence[int] | np.ndarray | Tensor,
        *,
        group: str,
        encoding: str = "scalar",
        label: bool = True,
        aggregate: bool = False,
        n_coalitions: int | None = None,
        feature_dims: int = 1,
        state_key: str | tuple[str, ...] | None = None,
    ) -> None:
        if encoding not in ENCODINGS:
            raise CollabError(f"encoding={encoding!r} is unknown; use one of {list(ENCODINGS)}.")
        if not (label or aggregate):
            raise CollabError("CoalitionLabel with label=False and aggregate=False does nothing.")
        key = (group, "observation")
        super().__init__(in_keys=[key], out_keys=[key])
        self.group = group
        self.encoding = encoding
        self.label = label
        self.aggregate = aggregate
        if isinstance(feature_dims, bool) or not isinstance(feature_dims, int) or feature_dims < 1:
            raise CollabError(f"feature_dims={feature_dims!r} must be an integer of at least 1.")
        self.feature_dims = feature_dims
        self.state_key = state_key if label else None
        labels_t = torch.as_tensor(np.asarray(labels), dtype=torch.long)
        self.n_agents = int(labels_t.numel())
        self.n_coalitions = int(labels_t.max()) + 1 if n_coalitions is None else n_coalitions
        self.register_buffer("labels", torch.empty(self.n_agents, dtype=torch.long))
        self.register_buffer("rows", torch.empty(self.n_agents, self.label_width))
        self.register_buffer("means", torch.empty(self.n_agents, self.n_agents))
        self.set_labels(labels_t)

    @property
    def label_width(self) -> int:
        """Columns taken by the label features."""
        if not self.label:
            return 0
        return 1 if self.encoding == "scalar" else self.n_coalitions

    def extra_width(self, obs_dim: int) -> int:
        """Columns this transform appends to an observation of width ``obs_dim``."""
        return self.label_width + (obs_dim if self.aggregate else 0)

    def set_labels(self, labels: Sequence[int] | np.ndarray | Tensor) -> None:
        """Replace the labels in place; the observation width cannot change."""
        new = torch.as_tensor(np.asarray(labels), dtype=torch.long).flatten()
        if new.numel() != self.n_agents:
            raise CollabError(
                f"labels {new.tolist()} has {new.numel()} entries but group '{self.group}' has "
                f"{self.n_agents} agents."
            )
        if new.min() < 0 or new.max() >= self.n_coalitions:
            raise CollabError(
                f"labels {new.tolist()} must lie in 0..{self.n_coalitions - 1}, the coalitions "
                "this transform was built for."
            )
        self.labels.copy_(new)
        self.rows.copy_(encode_labels(new, self.encoding, self.n_coalitions))
        self.means.copy_(coalition_means(new))

    def relabel(self, observation: Tensor) -> Tensor:
        """An observation this transform already extended, re-encoded with the current labels:
        its env columns kept, the appended ones computed again (for an observation taken
        before :meth:`set_labels`, such as the one a collector carries between batches).

        >>> t = CoalitionLabel([0, 0], group="agents", n_coalitions=2)
        >>> seen = t._apply_transform(torch.zeros(2, 3))
        >>> t.set_labels([0, 1])
        >>> t.relabel(seen)[:, -1].tolist()
        [0.0, 1.0]
        """
        width = observation.shape[-1] - self.label_width
        obs_dim = width // 2 if self.aggregate else width
        return self._apply_transform(observation[..., :obs_dim])

    def _apply_transform(self, obs: Tensor) -> Tensor:
        parts = [obs]
        if self.label:
            # [n, k] -> [n, 1, ..., 1, k]: the same label at every position of an image
            rows = self.rows.to(obs.dtype).reshape(
                self.n_agents, *[1] * (self.feature_dims - 1), self.label_width
            )
            parts.append(rows.expand(*obs.shape[:-1], self.label_width))
        if self.aggregate:
            flat = obs.flatten(-self.feature_dims)  # [..., n, d]: an image as one row per agent
            parts.append(torch.matmul(self.means.to(obs.dtype), flat).reshape(obs.shape))
        return torch.cat(parts, dim=-1)

    def _label_state(self, state: Tensor) -> Tensor:
        """The global state with every agent's label features appended to its last dimension."""
        values = self.rows.to(state.dtype).flatten()
        return torch.cat([state, values.expand(*state.shape[:-1], values.numel())], dim=-1)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        next_tensordict = super()._call(next_tensordict)
        if self.state_key is not None:
            state = next_tensordict.get(self.state_key, None)
            if state is not None:
                next_tensordict.set(self.state_key, self._label_state(state))
        return next_tensordict

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: TensorSpec) -> TensorSpec:
        assert isinstance(observation_spec, Composite)
        key = self.in_keys[0]
        spec = observation_spec[key]
        observed = spec.shape[-1 - self.feature_dims]
        if observed != self.n_agents:
            raise CollabError(
                f"group '{self.group}' observes {observed} agents but the coalition labels "
                f"cover {self.n_agents}."
            )
        shape = (*spec.shape[:-1], spec.shape[-1] + self.extra_width(spec.shape[-1]))
        observation_spec[key] = Unbounded(shape=shape, dtype=spec.dtype, device=spec.device)
        if self.state_key is not None:
            if self.state_key not in observation_spec.keys(True, True):
                raise CollabError(
                    f"the env has no global state {self.state_key!r} for the coalition labels "
                    f"of group '{self.group}'; its observation keys are "
                    f"{sorted(map(str, observation_spec.keys(True, True)))}."
                )
            state = observation_spec[self.state_key]
            shape = (*state.shape[:-1], state.shape[-1] + self.n_agents * self.label_width)
            observation_spec[self.state_key] = Unbounded(
                shape=shape, dtype=state.dtype, device=state.device
            )
        return observation_spec

    def __repr__(self) -> str:
        state = "" if self.state_key is None else f", state_key={self.state_key!r}"
        return (
            f"{type(self).__name__}(group={self.group!r}, labels={self.labels.tolist()}, "
            f"encoding={self.encoding!r}, label={self.label}, aggregate={self.aggregate}{state})"
        )
