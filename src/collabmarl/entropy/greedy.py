r"""Greedy low-entropy encoding trees for swarms of hundreds to tens of thousands of agents.

- ``height=2``: communities, by merging adjacent pairs on a heap and then a local search
  (:mod:`collabmarl.entropy.partition`). Merging two communities with no edge between them never
  lowers H^2 (``docs/paper-notes.md`` §6), so on a sparse graph each step costs O(deg log m).
- ``height=k >= 3``: a hierarchy of such partitions, cut to height k
  (:mod:`collabmarl.entropy.hierarchy`).
- ``height=None``: root children merged under a new binary node, whose change is
  :math:`(2 w_{XY} / \mathrm{vol}\,G) \log_2 (\mathrm{vol}(X \cup Y) / \mathrm{vol}\,G) \le 0`
  (``docs/paper-notes.md`` §3), giving a full hierarchy.

References
----------
Li & Pan (2016), IEEE Trans. Inf. Theory 62(6). doi:10.1109/TIT.2016.2555904
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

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

__all__ = ["greedy_tree"]


def greedy_tree(
    weights: Any,
    height: int | None = 2,
    *,
    refine: bool = True,
    restarts: int = 50,
    seed: int = 0,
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

    Parameters
    ----------
    weights : scipy.sparse matrix or array_like, shape [n, n]
        Symmetric, non-negative, finite, zero diagonal. Use
        :func:`collabmarl.entropy.proximity_graph` to build one without a dense n x n matrix.
    height : int >= 1 or None, default 2
    refine : bool, default True
        Local search after the merges (height >= 2). False gives the merges alone.
    restarts : int >= 0, default 50
        Perturbations of the local search (with ``refine``, in every partition of the tree);
        each costs O(n) plus a search of one community and its neighbours.
    seed : int >= 0, default 0
        Seed of the perturbations: the same seed gives the same tree.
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
    """
    height = check_height(height)
    _check_search(refine, restarts, seed)
    w = sp.csr_array(check_weights(weights, allow_self_loops=allow_self_loops))
    n = w.shape[0]
    deg = np.asarray(w.sum(axis=1)).ravel()
    vol_g = float(deg.sum())
    if height == 1 or vol_g <= 0:
        entropy = degree_entropy(deg) if vol_g > 0 else 0.0
        return EncodingTree(tuple(range(n)), entropy, n, "greedy", height)
    opts: dict[str, Any] = {"refine": refine, "restarts": restarts, "seed": seed}
    if height is None:
        root, entropy = _merge_binary(w, deg, vol_g)
    elif height == 2:
        agents = Units.agents(w, deg, vol_g)
        label = greedy_partition(agents, **opts)
        root = tuple(tuple(m) if len(m) > 1 else m[0] for m in modules_of(label))
        entropy = max(degree_entropy(deg) + entropy_change(agents, label), 0.0)
    else:
        root, entropy = greedy_hierarchy(w, deg, height, **opts)
    return EncodingTree(root, entropy, n, "greedy", height)


def _check_search(refine: Any, restarts: Any, seed: Any) -> None:
    if not isinstance(refine, bool | np.bool_):
        raise CollabError(f"refine={refine!r} must be True or False (False: the merges alone)")
    for name, value in (("restarts", restarts), ("seed", seed)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
            raise CollabError(
                f"{name}={value!r} is not allowed; use an int >= 0"
                + (" (0: no perturbations)" if name == "restarts" else "")
            )


def _merge_binary(w: sp.csr_array, deg: np.ndarray, vol_g: float) -> tuple[Tree, float]:
    n = w.shape[0]
    merges = binary_merges(Units.agents(w, deg, vol_g))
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
