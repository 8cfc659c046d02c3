"""Coalitions from structural entropy during training: from an interaction graph and the labels
in use to the next labels (``coalition.layout=se``, and its control ``shuffle``).

One update, for one agent group (``docs/paper-notes.md`` §14):

1. :func:`window_graph`: the interaction graph of the policy's rollouts, each episode's graph
   aggregated over its last ``window`` frames (as :func:`~collabmarl.entropy.interaction_graph`
   aggregates a window), averaged over the episodes;
2. the H^2 communities of that graph (:func:`~collabmarl.entropy.communities`);
3. :func:`merge_communities`: merges until every coalition is cohesive and there are at most K;
4. ``shuffle`` only: the agents are dealt at random into coalitions of the same sizes
   (:func:`shuffle_labels`);
5. :func:`match_labels`: each coalition keeps the label of the previous coalition it overlaps
   most, so that label meanings do not flip between updates.

:func:`coalition_update` does all of it and measures the change. Everything here is a pure
function of arrays; the rollout and the transforms are :mod:`collabmarl.experiment.relabel`.

References
----------
Li & Pan (2016), IEEE Trans. Inf. Theory 62(6). doi:10.1109/TIT.2016.2555904
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np
from scipy.optimize import linear_sum_assignment

from collabmarl.entropy import (
    GraphConfig,
    Trajectory,
    communities,
    community_nmi,
    interaction_graph,
    tree_entropy,
)
from collabmarl.errors import CollabError

__all__ = [
    "CoalitionUpdate",
    "coalition_update",
    "match_labels",
    "merge_communities",
    "partition_entropy",
    "shuffle_labels",
    "window_graph",
]

_TIE = 1e-12
"""Changes of H (bits) closer than this count as equal in :func:`merge_communities`."""


def window_graph(trajectories: Sequence[Trajectory], graph: GraphConfig) -> np.ndarray:
    r"""The interaction graph ``[n, n]`` that an update measures.

    Each episode e gives the graphs :math:`W_e(t)` of eq. 3.5/3.6 (:func:`interaction_graph`
    with ``graph``); its last frame T, aggregated over the window as the timeline does, is
    averaged over the E episodes:

    .. math:: \bar W = \frac{1}{E} \sum_{e} \frac{1}{w} \sum_{t=T-w+1}^{T} W_e(t)

    (``reduce=sum`` drops the 1/w).

    >>> x = np.zeros((3, 3, 2))
    >>> x[:, 2, 0] = 10.0  # agent 2 far from agents 0 and 1
    >>> w = window_graph([Trajectory(x, dt=0.1)], GraphConfig(beta=0, gamma=0, window=2))
    >>> w.round(3).tolist()
    [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    """
    trajs = list(trajectories)
    if not trajs:
        raise CollabError("window_graph needs at least one trajectory (episode)")
    sizes = {t.n_agents for t in trajs}
    if len(sizes) != 1:
        raise CollabError(f"the episodes have different numbers of agents: {sorted(sizes)}")
    if graph.window > min(t.n_frames for t in trajs):
        raise CollabError(
            f"window={graph.window} frames is longer than the shortest episode, "
            f"{min(t.n_frames for t in trajs)} frames"
        )
    last = [
        interaction_graph(t.positions, t.velocities, t.accelerations, dt=t.dt, **asdict(graph))[-1]
        for t in trajs
    ]
    return np.mean(last, axis=0)


def partition_entropy(weights: Any, labels: Any) -> float:
    r"""Structural entropy :math:`H^{\mathcal P}(G)` of the height-2 tree whose modules are the
    coalitions of ``labels`` (:func:`~collabmarl.entropy.tree_entropy`), in bits.

    For the H^2 communities of a graph this is :math:`H^2(G)`.

    >>> W = np.zeros((4, 4))
    >>> W[0, 1] = W[1, 0] = W[2, 3] = W[3, 2] = 1.0
    >>> partition_entropy(W, [0, 0, 1, 1])
    1.0
    """
    lab = np.asarray(labels).ravel()
    tree = tuple(tuple(int(i) for i in np.flatnonzero(lab == a)) for a in np.unique(lab))
    return tree_entropy(weights, tree)


def merge_communities(weights: Any, labels: Any, max_coalitions: int) -> np.ndarray:
    r"""Merge communities into coalitions: until each is cohesive, then down to ``max_coalitions``.

    Write :math:`d_i` for the degree of agent i, :math:`\mathrm{vol}(X) = \sum_{i \in X} d_i` and
    :math:`g_X` for the weight of the edges leaving X (Li & Pan's notation, as in
    :func:`~collabmarl.entropy.tree_entropy`).

    - **Cohesive.** A coalition X is cohesive when it keeps more than half of its volume inside,
      :math:`g_X < \mathrm{vol}(X) / 2`, or has no edge at all (an isolated agent). H^2 alone
      splits even a clique in two (``docs/paper-notes.md`` §14), and neither half of it is
      cohesive.
    - **The merge.** Each step merges the pair of coalitions X, Y whose merge raises the
      entropy of the partition least: the smallest

      .. math::

          \Delta H = c(X \cup Y) - c(X) - c(Y), \quad
          c(X) = -\frac{g_X}{\mathrm{vol}\,G}\log_2\frac{\mathrm{vol}(X)}{\mathrm{vol}\,G}
                 + \frac{\mathrm{vol}(X)}{\mathrm{vol}\,G}\log_2 \mathrm{vol}(X),

      with :math:`g_{X \cup Y} = g_X + g_Y - 2 w(X, Y)`, w(X, Y) the weight between them (the
      terms of :math:`H^{\mathcal P}` that do not change cancel). While some coalition is not
      cohesive, only pairs holding one are candidates; then any pair, while there are more
      than ``max_coalitions``. So the coalitions that the fewest bits tell apart go first:
      strongly linked pairs, and isolated agents (:math:`\Delta H = 0`).
    - **Ties** (:math:`\Delta H` within 1e-12 bits): the pair with more weight between them,
      then the pair whose smallest agents come first.

    Returns coalition labels 0, 1, ... numbered by smallest agent.

    >>> W = np.ones((4, 4)) - np.eye(4)  # a clique, whose H^2 communities are two halves
    >>> merge_communities(W, [0, 0, 1, 1], 4).tolist()
    [0, 0, 0, 0]
    >>> merge_communities(np.zeros((4, 4)), [0, 1, 2, 3], 2).tolist()  # no edges at all
    [0, 0, 0, 1]
    """
    if isinstance(max_coalitions, bool) or not isinstance(max_coalitions, int | np.integer):
        raise CollabError(f"max_coalitions={max_coalitions!r} must be an integer >= 1")
    if max_coalitions < 1:
        raise CollabError(f"max_coalitions={max_coalitions} must be at least 1")
    w = _square(weights)
    lab = _canonical(labels, w.shape[0])
    m = int(lab.max()) + 1
    member = np.zeros((m, w.shape[0]))
    member[lab, np.arange(w.shape[0])] = 1.0
    deg = w.sum(axis=1)
    vol_g = float(deg.sum())
    vol = member @ deg
    between = member @ w @ member.T  # diagonal: twice the weight inside
    first = [int(np.flatnonzero(lab == a)[0]) for a in range(m)]
    alive = list(range(m))
    while len(alive) > 1:
        loose = {a for a in alive if vol[a] > 0 and 2 * (vol[a] - between[a, a]) >= vol[a]}
        if not loose and len(alive) <= max_coalitions:
            break
        pairs = [
            (a, b)
            for i, a in enumerate(alive)
            for b in alive[i + 1 :]
            if not loose or a in loose or b in loose
        ]
        cost = {
            (a, b): _merged_cost(vol[a] + vol[b], _leaving(vol, between, a, b), vol_g)
            - _merged_cost(vol[a], vol[a] - between[a, a], vol_g)
            - _merged_cost(vol[b], vol[b] - between[b, b], vol_g)
            for a, b in pairs
        }
        low = min(cost.values())
        a, b = min(
            (p for p in pairs if cost[p] <= low + _TIE),
            key=lambda p: (-between[p], first[p[0]], first[p[1]]),
        )
        vol[a] += vol[b]
        between[a, :] += between[b, :]
        between[:, a] += between[:, b]
        lab[lab == b] = a
        alive.remove(b)
    return _canonical(lab, w.shape[0])


def _leaving(vol: np.ndarray, between: np.ndarray, a: int, b: int) -> float:
    """g of the merge of modules a and b."""
    inside = between[a, a] + between[b, b] + 2 * between[a, b]
    return float(vol[a] + vol[b] - inside)


def _merged_cost(vol_x: float, g_x: float, vol_g: float) -> float:
    """c(X) of :func:`merge_communities`; 0 log 0 = 0."""
    if vol_x <= 0 or vol_g <= 0:
        return 0.0
    g_x = max(g_x, 0.0)
    return float(-g_x / vol_g * np.log2(vol_x / vol_g) + vol_x / vol_g * np.log2(vol_x))


def match_labels(labels: Any, previous: Any, max_coalitions: int) -> np.ndarray:
    r"""Give each coalition of ``labels`` the label of the ``previous`` coalition it overlaps
    most, as a maximum-overlap assignment.

    With :math:`O_{ak} = |\{i : \text{labels}_i = a,\ \text{previous}_i = k\}|`, the coalitions
    a get distinct labels :math:`\pi(a) \in 0..K-1` maximising :math:`\sum_a O_{a\pi(a)}`
    (``scipy.optimize.linear_sum_assignment``). A coalition that overlaps no free label gets one
    that is free. The coalitions are taken in order of their smallest agent, so the result
    depends on the partition and the previous labels only, never on how ``labels`` numbers its
    coalitions; ties go to scipy's solver on that order.

    >>> match_labels([5, 5, 7, 7], [1, 1, 0, 0], 2).tolist()
    [1, 1, 0, 0]
    """
    k = int(max_coalitions)
    prev = np.asarray(previous).ravel()
    lab = _canonical(labels, prev.size)
    if prev.size and (prev.min() < 0 or prev.max() >= k):
        raise CollabError(
            f"previous labels {prev.tolist()} must lie in 0..{k - 1} (max_coalitions={k})"
        )
    m = int(lab.max()) + 1
    if m > k:
        raise CollabError(
            f"{m} coalitions do not fit max_coalitions={k}; merge them first (merge_communities)"
        )
    overlap = np.zeros((m, k))
    np.add.at(overlap, (lab, prev), 1.0)
    rows, cols = linear_sum_assignment(overlap, maximize=True)
    mapping = np.empty(m, dtype=np.int64)
    mapping[rows] = cols
    return mapping[lab]


def shuffle_labels(labels: Any, rng: np.random.Generator) -> np.ndarray:
    """The control of ``se``: the agents dealt uniformly at random into coalitions of the sizes
    that ``labels`` has (a random permutation of the label vector).

    >>> np.bincount(shuffle_labels([0, 0, 0, 1], np.random.default_rng(0))).tolist()
    [3, 1]
    """
    lab = np.asarray(labels, dtype=np.int64).ravel()
    return lab[rng.permutation(lab.size)]


@dataclass(frozen=True)
class CoalitionUpdate:
    """One relabeling of one agent group, and what changed."""

    labels: np.ndarray
    """The new label per agent, in 0..K-1."""
    communities: np.ndarray
    """The H^2 communities of the graph, before merging (numbered by smallest agent)."""
    h2: float
    """H^2 of the graph: the entropy of its communities' partition, in bits."""
    n_coalitions: int
    """Distinct labels in ``labels``."""
    changed: int
    """Agents whose label differs from the previous one."""
    nmi: float
    """Normalised mutual information between the new and the previous labels."""

    def as_dict(self) -> dict[str, Any]:
        """Plain data for a JSON line."""
        return {
            "labels": self.labels.tolist(),
            "communities": self.communities.tolist(),
            "h2": self.h2,
            "n_coalitions": self.n_coalitions,
            "changed": self.changed,
            "nmi": self.nmi,
        }


def coalition_update(
    weights: Any,
    previous: Any,
    max_coalitions: int,
    *,
    shuffle: np.random.Generator | None = None,
    method: Literal["exact", "greedy", "auto"] = "auto",
) -> CoalitionUpdate:
    """The next labels of a group from its interaction graph and its ``previous`` labels.

    The H^2 communities (:func:`~collabmarl.entropy.communities`, ``method="auto"``: exact up
    to 20 agents per connected component, greedy beyond), merged (:func:`merge_communities`),
    with ``shuffle`` dealt at random into the same sizes (:func:`shuffle_labels`), then matched
    to the previous labels (:func:`match_labels`).

    >>> W = np.zeros((4, 4))
    >>> W[0, 1] = W[1, 0] = W[2, 3] = W[3, 2] = 1.0
    >>> coalition_update(W, [0, 0, 0, 0], 4).labels.tolist()
    [0, 0, 1, 1]
    """
    w = _square(weights)
    prev = np.asarray(previous, dtype=np.int64).ravel()
    if prev.size != w.shape[0]:
        raise CollabError(
            f"previous labels {prev.tolist()} have {prev.size} entries but the graph has "
            f"{w.shape[0]} agents"
        )
    found = communities(w, method=method)
    merged = merge_communities(w, found, max_coalitions)
    if shuffle is not None:
        merged = shuffle_labels(merged, shuffle)
    labels = match_labels(merged, prev, max_coalitions)
    return CoalitionUpdate(
        labels=labels,
        communities=found,
        h2=partition_entropy(w, found),
        n_coalitions=int(np.unique(labels).size),
        changed=int(np.count_nonzero(labels != prev)),
        nmi=community_nmi(labels, prev),
    )


def _square(weights: Any) -> np.ndarray:
    w = np.asarray(weights, dtype=np.float64)
    if w.ndim != 2 or w.shape[0] != w.shape[1] or w.shape[0] < 1:
        raise CollabError(f"weights must be a square matrix [n, n], got shape {w.shape}")
    return w


def _canonical(labels: Any, n: int) -> np.ndarray:
    """Labels renumbered 0, 1, ... in order of each coalition's smallest agent."""
    lab = np.asarray(labels).ravel()
    if lab.size != n or lab.size == 0:
        raise CollabError(f"labels has {lab.size} entries but there are {n} agents")
    _, first, inverse = np.unique(lab, return_index=True, return_inverse=True)
    rank = np.empty(first.size, dtype=np.int64)
    rank[np.argsort(first)] = np.arange(first.size)
    return rank[inverse.ravel()]
