r"""Greedy low-entropy encoding trees for swarms of hundreds to tens of thousands of agents.

- ``height=2``: communities, by merging adjacent pairs on a heap and then a local search
  (:mod:`collabmarl.entropy.partition`). Merging two communities with no edge between them never
  lowers H^2 (``docs/paper-notes.md`` §6), so on a sparse graph each step costs O(deg log m).
- ``height=k >= 3``: a hierarchy of such partitions, cut to height k
  (:mod:`collabmarl.entropy.hierarchy`).
- ``height=None``: root children merged under a new binary node, whose change is
  :math:`(2 w_{XY} / \mathrm{vol}\,G) \log_2 (\mathrm{vol}(X \cup Y) / \mathrm{vol}\,G) \le 0`
  (``docs/paper-notes.md`` §3), giving a full hierarchy.
- ``start``: a warm start from given communities (e.g. the previous frame's), searched locally
  instead of merged from single agents (``docs/paper-notes.md`` §6).

References
----------
Li & Pan (2016), IEEE Trans. Inf. Theory 62(6). doi:10.1109/TIT.2016.2555904
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from collabmarl.entropy import partition_kernels as PK
from collabmarl.entropy.hierarchy import greedy_hierarchy
from collabmarl.entropy.partition import (
    Units,
    binary_merges,
    entropy_change,
    greedy_partition,
    modules_of,
)
from collabmarl.entropy.tree import EncodingTree, degree_entropy
from collabmarl.entropy.validation import Tree, check_height, check_weights
from collabmarl.errors import CollabError

__all__ = ["Levels", "greedy_levels", "greedy_tree", "greedy_tree_unchecked", "warm_levels"]


def greedy_tree(
    weights: Any,
    height: int | None = 2,
    *,
    refine: bool = True,
    restarts: int = 50,
    seed: int = 0,
    start: Any = None,
    allow_self_loops: bool = False,
) -> EncodingTree:
    r"""A low-entropy encoding tree of height <= ``height`` for a large swarm (not exact).

    ``height=2`` returns communities, a partition that lowers

    .. math::

        H^2 = \sum_X \left[ \frac{g_X}{\mathrm{vol}\,G}
              \log_2\frac{\mathrm{vol}\,G}{\mathrm{vol}\,X}
              + \sum_{i \in X} \frac{d_i}{\mathrm{vol}\,G}\log_2\frac{\mathrm{vol}\,X}{d_i}\right]

    First the adjacent pair of communities whose merge lowers H^2 the most is merged, from single
    agents, until no merge lowers it. With ``refine`` a local search follows (single agents move
    to the adjacent community, or a new one, that lowers H^2 the most; whole communities dissolve
    into their neighbours or merge; ``restarts`` random perturbations of the best partition are
    searched again, from ``seed``); it never raises H^2 (:mod:`collabmarl.entropy.partition`).

    ``height=k >= 3`` adds groups of communities above them and sub-communities below them, and
    cuts that hierarchy to height k by an exact dynamic programme over its contractions
    (:mod:`collabmarl.entropy.hierarchy`); its H^k never rises with k and never exceeds the
    ``height=2`` result. ``height=None`` merges root children under new binary nodes, whose change
    is :math:`(2 w_{XY} / \mathrm{vol}\,G) \log_2 (\mathrm{vol}(X \cup Y) / \mathrm{vol}\,G)
    \le 0` (``docs/paper-notes.md`` §3), giving a full hierarchy; ``height=1`` is the flat tree.

    **Warm start.** With ``start`` (a community label per agent, e.g. the ``communities()`` of
    the previous frame's tree) nothing is merged from single agents: each community of ``start``
    is split into its connected parts in ``weights`` (an agent without edges alone), which never
    raises H^2 (merging parts with no edge between them never lowers it); each community is
    searched again from its own single agents and split where that lowers H^2 (the move that
    undoes a merge); then the local search runs from there (without dissolving and without its
    second run from single agents). So edges may appear, vanish or change weight between
    ``start``'s graph and this one; H^2 is at most that of ``start`` in ``weights``.
    ``height=k >= 3`` takes the result as its communities; ``height=None`` puts binary nodes
    inside each community and then over the communities (the same binary merges, under each
    community and then under the root), so its entropy is at most the communities' H^2
    (``docs/paper-notes.md`` §6).

    Parameters
    ----------
    weights : scipy.sparse matrix or array_like, shape [n, n]
        Symmetric, non-negative, finite, zero diagonal. Use
        :func:`collabmarl.entropy.proximity_graph` to build one without a dense n x n matrix.
    height : int >= 1 or None, default 2
    refine : bool, default True
        Local search after the merges (height >= 2). False gives the merges alone (with
        ``start``: its connected parts alone).
    restarts : int >= 0, default 50
        Perturbations of the local search (with ``refine``, in every partition of the tree);
        each costs O(n) plus a search of one community and its neighbours.
    seed : int >= 0, default 0
        Seed of the perturbations: the same seed gives the same tree.
    start : array_like [n] of int, optional
        Communities to start from (warm start); None: merge from single agents.
    allow_self_loops : bool, default False
        Drop a non-zero diagonal instead of raising.

    Returns
    -------
    EncodingTree
        With ``method="greedy"``: an upper bound on H^k (or H^inf).

    References
    ----------
    Li & Pan (2016), IEEE Trans. Inf. Theory 62(6). doi:10.1109/TIT.2016.2555904

    Examples
    --------
    >>> import numpy as np
    >>> W = np.zeros((4, 4))
    >>> W[0, 1] = W[1, 0] = W[2, 3] = W[3, 2] = 1.0
    >>> W[1, 2] = W[2, 1] = 0.1
    >>> greedy_tree(W).as_tuple()
    ((0, 1), (2, 3))
    >>> greedy_tree(W, start=[0, 0, 0, 0]).as_tuple()  # one community to start: split again
    ((0, 1), (2, 3))
    """
    height = check_height(height)
    _check_search(refine, restarts, seed)
    w = sp.csr_array(check_weights(weights, allow_self_loops=allow_self_loops))
    return greedy_tree_unchecked(
        w, height, refine=refine, restarts=restarts, seed=seed, start=_check_start(start, w)
    )


def greedy_tree_unchecked(
    w: sp.csr_array,
    height: int | None,
    *,
    refine: bool = True,
    restarts: int = 50,
    seed: int = 0,
    start: np.ndarray | None = None,
) -> EncodingTree:
    r""":func:`greedy_tree` without its input checks, for graphs that are valid already (the
    timeline's own, frame after frame); the same tree for the same input.

    .. math:: H^T(G) = -\sum_{\alpha \neq \lambda} \frac{g_\alpha}{\mathrm{vol}(G)}
              \log_2 \frac{\mathrm{vol}(\alpha)}{\mathrm{vol}(\alpha^-)}

    Parameters
    ----------
    w : scipy.sparse.csr_array [n, n]
        As :func:`~collabmarl.entropy.validation.check_weights` returns it: symmetric,
        non-negative, finite, zero diagonal, no stored zeros. Not checked.
    height, refine, restarts, seed, start
        As :func:`greedy_tree` takes them (``start`` an int array [n] or None). Not checked.

    References
    ----------
    Li & Pan (2016), IEEE Trans. Inf. Theory 62(6). doi:10.1109/TIT.2016.2555904

    >>> W = sp.csr_array(np.ones((4, 4)) - np.eye(4))
    >>> greedy_tree_unchecked(W, 2) == greedy_tree(W)
    True
    """
    n = w.shape[0]
    deg = np.asarray(w.sum(axis=1)).ravel()
    vol_g = float(deg.sum())
    if height == 1 or vol_g <= 0:
        entropy = degree_entropy(deg) if vol_g > 0 else 0.0
        return EncodingTree(tuple(range(n)), entropy, n, "greedy", height)
    opts: dict[str, Any] = {"refine": refine, "restarts": restarts, "seed": seed}
    agents = Units.agents(w, deg, vol_g)
    if height is None:
        if start is None:
            root, entropy = _merge_binary(agents, deg)
        else:
            root, entropy = _binary_over(agents, deg, greedy_partition(agents, **opts, start=start))
    elif height == 2:
        label = greedy_partition(agents, **opts, start=start)
        root = tuple(tuple(m) if len(m) > 1 else m[0] for m in modules_of(label))
        entropy = _two_level(agents, deg, label)
    else:
        root, entropy = greedy_hierarchy(w, deg, height, **opts, start=start)
    return EncodingTree(root, entropy, n, "greedy", height)


def greedy_levels(
    w: sp.csr_array, start: np.ndarray | None = None, *, restarts: int = 50, seed: int = 0
) -> tuple[np.ndarray, float, float]:
    r"""The greedy communities of ``w``, their H^2 and the H^inf bound of the binary hierarchy
    over them, without building the trees: ``greedy_tree_unchecked(w, 2, start=start)`` and
    ``greedy_tree_unchecked(w, None, start=labels, refine=False)`` in one go (the same
    numbers), for a timeline's frames.

    .. math:: H^\infty \le H^2 + \sum \frac{2 w_{XY}}{\mathrm{vol}\,G}
              \log_2 \frac{\mathrm{vol}(X \cup Y)}{\mathrm{vol}\,P}

    over the binary merges inside each community P and then over the communities under the
    root (``docs/paper-notes.md`` §3, §6). ``w`` as :func:`greedy_tree_unchecked` takes it, with
    at least one edge.

    Returns
    -------
    labels : numpy.ndarray [n]
        Community per agent, numbered by smallest agent (as ``EncodingTree.communities``).
    h2, h_inf : float

    >>> W = sp.csr_array(np.ones((4, 4)) - np.eye(4))
    >>> labels, h2, h_inf = greedy_levels(W)
    >>> labels.tolist(), round(h2, 4) == round(greedy_tree(W).entropy, 4), h_inf <= h2
    ([0, 0, 1, 1], True, True)
    """
    levels = warm_levels(w, start, restarts=restarts, seed=seed)
    return levels.labels, levels.h2, levels.h_inf


@dataclass(frozen=True)
class Levels:
    """What :func:`warm_levels` returns: the communities, their H^2, the H^inf bound and the
    binary hierarchy behind it, which the next frame may reuse."""

    labels: np.ndarray
    """[n] community per agent, numbered by smallest agent."""
    h2: float
    h_inf: float
    module: np.ndarray
    """[n] the connected part of its community each agent's binary subtree hangs under."""
    start: np.ndarray
    """[k + 1] part j's merges are rows start[j]:start[j + 1] of ``pairs``."""
    pairs: np.ndarray
    """[K, 2] the binary merges inside the parts, as agent ids (the set of the first absorbs
    the set of the second)."""


def warm_levels(
    w: sp.csr_array,
    start: np.ndarray | None = None,
    *,
    restarts: int = 50,
    seed: int = 0,
    active: np.ndarray | None = None,
    split: np.ndarray | None = None,
    previous: Levels | None = None,
) -> Levels:
    r""":func:`greedy_levels` with two savings for a timeline's warm frames
    (``docs/paper-notes.md`` §6); with neither it is :func:`greedy_levels`, the same numbers.

    - ``active`` (a bool per agent, with ``start``): only that region is searched
      (``greedy_partition(..., active=..., split=...)``, ``split`` the modules searched
      from single agents); H^2 is still at most that of ``start``.
    - ``previous`` (the last frame's result): each connected part of a community with exactly
      the agents of one of ``previous``'s parts keeps its binary subtree, whose changes
      :math:`rac{2 w_{XY}}{\mathrm{vol}\,G} \log_2 rac{\mathrm{vol}(X \cup Y)}{\mathrm{vol}\,P}`
      are summed again on ``w``; the other parts and the communities under the root are merged
      afresh (:func:`~collabmarl.entropy.partition_kernels.binarize_warm`). The result is the
      exact entropy of a binary tree below the communities, so still an upper bound on
      H^inf and at most H^2, but not always the tree the greedy would build on ``w``.

    >>> W = sp.csr_array(np.ones((4, 4)) - np.eye(4))
    >>> a = warm_levels(W)
    >>> b = warm_levels(W, a.labels, active=np.zeros(4, dtype=bool), previous=a)
    >>> b.labels.tolist(), b.h2 == a.h2, b.h_inf == a.h_inf
    ([0, 0, 1, 1], True, True)
    """
    deg = np.asarray(w.sum(axis=1)).ravel()
    agents = Units.agents(w, deg, float(deg.sum()))
    label = greedy_partition(
        agents, refine=True, restarts=restarts, seed=seed, start=start, active=active, split=split
    )
    h1 = degree_entropy(deg)
    single = PK.partition_cost(agents.arrays(), np.arange(deg.size, dtype=np.int64), agents.scale)
    h2 = _two_level(agents, deg, label, (h1, single))
    parts = PK.connected_parts(agents.arrays(), label)
    if previous is None:
        prev = (np.full(deg.size, -1, dtype=np.int64), np.zeros(1, dtype=np.int64))
        prev_pairs = np.empty((0, 2), dtype=np.int64)
    else:
        prev, prev_pairs = (previous.module, previous.start), previous.pairs
    pairs, first, inner_d, outer_d, module, _, cost = PK.binarize_warm(
        agents.arrays(), parts, agents.scale, *prev, prev_pairs
    )
    h_parts = max(h1 + float(cost - single), 0.0)  # _two_level of parts, up to rounding
    h_inf = h_parts + float(inner_d.sum()) + float(outer_d.sum())
    return Levels(PK.renumber(label), h2, max(h_inf, 0.0), module, first, pairs)


def _two_level(
    agents: Units, deg: np.ndarray, label: np.ndarray, base: tuple[float, float] | None = None
) -> float:
    """H^2 of the partition ``label`` of the agents: H^1 plus the change of grouping them.
    ``base``: H^1 and the cost of the single agents, where the caller has them already (the
    same number)."""
    if base is None:
        return max(degree_entropy(deg) + entropy_change(agents, label), 0.0)
    grouped = PK.partition_cost(
        agents.arrays(), np.ascontiguousarray(label, np.int64), agents.scale
    )
    return max(base[0] + float(grouped - base[1]), 0.0)


def _check_search(refine: Any, restarts: Any, seed: Any) -> None:
    if not isinstance(refine, bool | np.bool_):
        raise CollabError(f"refine={refine!r} must be True or False (False: the merges alone)")
    for name, value in (("restarts", restarts), ("seed", seed)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
            raise CollabError(
                f"{name}={value!r} is not allowed; use an int >= 0"
                + (" (0: no perturbations)" if name == "restarts" else "")
            )


def _check_start(start: Any, w: sp.csr_array) -> np.ndarray | None:
    if start is None:
        return None
    lab = np.asarray(start)
    n = w.shape[0]
    if lab.shape != (n,) or lab.dtype.kind not in "iu":
        raise CollabError(
            f"start has shape {lab.shape} and dtype {lab.dtype}; give one integer community "
            f"label per agent ({n}), e.g. the previous tree's communities()"
        )
    return lab.astype(np.int64)


def _merge_binary(agents: Units, deg: np.ndarray) -> tuple[Tree, float]:
    n = deg.size
    merges = binary_merges(agents)
    node: list[Tree] = list(range(n))
    first = list(range(n))  # smallest agent under each node, to order children
    top = set(range(n))
    for x, y, _, _ in merges:
        left, right = (x, y) if first[x] < first[y] else (y, x)
        node.append((node[left], node[right]))
        first.append(first[left])
        top -= {x, y}
        top.add(len(node) - 1)
    entropy = max(degree_entropy(deg) + sum(delta for *_, delta in merges), 0.0)
    children = [node[i] for i in sorted(top, key=first.__getitem__)]
    if len(children) == 1 and isinstance(children[0], tuple):
        return children[0], entropy
    return tuple(children), entropy


def _binary_over(agents: Units, deg: np.ndarray, label: np.ndarray) -> tuple[Tree, float]:
    """Binary nodes inside each community of ``label`` and then over the communities
    (:func:`~collabmarl.entropy.partition_kernels.binarize`); H = H^2 of ``label`` plus the
    changes of those merges."""
    inner, inner_d, top, outer, outer_d, module = PK.binarize(agents.arrays(), label, agents.scale)
    entropy = _two_level(agents, deg, label) + float(inner_d.sum()) + float(outer_d.sum())
    entropy = max(entropy, 0.0)
    node: dict[int, Tree] = {}
    for a, b in inner.tolist():
        x, y = node.pop(a, a), node.pop(b, b)
        node[a] = (x, y) if _first(x) < _first(y) else (y, x)
    kids: dict[int, list[Tree]] = {}
    for u in sorted(set(top.tolist())):  # each community's children
        kids.setdefault(int(module[u]), []).append(node.get(u, u))
    part: list[Tree] = [
        tuple(sorted(kids[j], key=_first)) if len(kids[j]) > 1 else kids[j][0]
        for j in range(len(kids))
    ]
    for a, b in outer.tolist():
        x, y = part[a], part[b]
        part[a] = (x, y) if _first(x) < _first(y) else (y, x)
        part[b] = None
    children = sorted((c for c in part if c is not None), key=_first)
    if len(children) == 1 and isinstance(children[0], tuple):
        return children[0], entropy
    return tuple(children), entropy


def _first(tree: Tree) -> int:
    """The smallest agent of a tree whose children are ordered by their smallest agent."""
    while not isinstance(tree, int):
        tree = tree[0]
    return tree
