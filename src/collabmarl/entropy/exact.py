"""Exact minimum structural entropy: H^1, H^2, H^k and H^inf by dynamic programmes over subsets.

The unrestricted minimum is always reached by a binary tree (``docs/paper-notes.md`` §3), so
H^inf needs no enumeration of the a(n) encoding trees: splitting every set in two costs O(3^n).
H^2 is a set-partition DP, O(3^n), run per connected component (merging two modules with no edge
between them never lowers H^2, ``docs/paper-notes.md`` §6). A general height k costs O(4^n) per
level. Isolated agents change no vol and no g, so they are set aside and hung under the root.

References
----------
Li & Pan (2016), IEEE Trans. Inf. Theory 62(6):3290-3339. doi:10.1109/TIT.2016.2555904
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from collabmarl.entropy import kernels as K
from collabmarl.entropy.tree import EncodingTree, canonical_tree, degree_entropy
from collabmarl.entropy.validation import Tree, check_height, check_weights
from collabmarl.errors import CollabError

__all__ = ["optimal_tree", "optimal_tree_unchecked", "minimum_entropy", "EXACT_MAX_AGENTS"]

#: Largest number of non-isolated agents each exact solver accepts, by height
#: (None: H^inf; 2: per connected component; "k": any other height >= 3).
EXACT_MAX_AGENTS: dict[int | str | None, int] = {None: 20, 2: 20, "k": 14}


def optimal_tree(
    weights: Any, height: int | None = None, *, allow_self_loops: bool = False
) -> EncodingTree:
    r"""Encoding tree of minimum structural entropy among trees of height <= ``height``.

    .. math:: H^k(G) = \min_{T:\ \mathrm{height}(T) \le k} H^T(G), \qquad
              H^\infty(G) = \min_T H^T(G)

    The root is at depth 0 and leaves (single agents) at depth <= k; ``height=1`` is the flat
    tree (H^1, Shannon entropy of the degrees), ``height=2`` a partition into communities.

    Parameters
    ----------
    weights : array_like, shape [n, n]
        Symmetric, non-negative, finite weights with a zero diagonal.
    height : int >= 1 or None, default None
        Height limit; None is unrestricted (H^inf, a binary tree, ``docs/paper-notes.md`` §3).
    allow_self_loops : bool, default False
        Drop a non-zero diagonal instead of raising.

    Returns
    -------
    EncodingTree
        ``.entropy`` (bits) and ``.as_tuple()``, in :func:`canonical_tree` form. Isolated agents
        (degree 0) are children of the root.

    Notes
    -----
    **Ties.** The optimal tree is often not unique (``docs/paper-notes.md`` §3); which one is
    returned depends only on the agents' indices. Write :math:`\mathrm{mask}(S) = \sum_{i \in S}
    2^i` for a set S of agents and m for the number of non-isolated agents.

    - ``height=1``: the flat tree, the only tree of height 1.
    - ``height=None``, or ``height >= m - 1``: the non-isolated agents form a binary tree, and at
      each of its internal nodes S the child that holds S's smallest agent has the smallest mask
      among the optimal splits of S.
    - ``height=2`` with m >= 4: of all optimal partitions, the one whose blocks, listed by their
      smallest agent, give the lexicographically smallest sequence of masks. So a block that can
      be split at no cost is split, and isolated agents are singletons.
    - Any other height (3 <= height < m - 1): the same matrix always gives the same tree.

    Relabelling the agents can therefore change which optimal tree comes back, never its entropy.

    Raises
    ------
    CollabError
        For an invalid matrix or height, or when the graph exceeds the exact range
        :data:`EXACT_MAX_AGENTS` (use :func:`collabmarl.entropy.greedy_tree` then).

    References
    ----------
    Li & Pan (2016), IEEE Trans. Inf. Theory 62(6). doi:10.1109/TIT.2016.2555904

    Examples
    --------
    >>> import numpy as np
    >>> W = np.zeros((4, 4))
    >>> W[0, 1] = W[1, 0] = W[2, 3] = W[3, 2] = 1.0
    >>> W[1, 2] = W[2, 1] = 0.1
    >>> t = optimal_tree(W, height=2)
    >>> t.as_tuple(), round(t.entropy, 4)
    (((0, 1), (2, 3)), 1.046)
    >>> optimal_tree(W).entropy <= t.entropy <= optimal_tree(W, height=1).entropy
    True
    """
    height = check_height(height)
    checked = check_weights(weights, allow_self_loops=allow_self_loops)
    w = checked.toarray() if isinstance(checked, sp.csr_array) else checked
    return optimal_tree_unchecked(np.ascontiguousarray(w), height)


def minimum_entropy(
    weights: Any, height: int | None = None, *, allow_self_loops: bool = False
) -> float:
    """Shorthand for ``optimal_tree(weights, height).entropy``.

    >>> bool(minimum_entropy(np.ones((3, 3)) - np.eye(3), height=1) == np.log2(3))
    True
    """
    return optimal_tree(weights, height, allow_self_loops=allow_self_loops).entropy


def optimal_tree_unchecked(w: np.ndarray | sp.csr_array, height: int | None) -> EncodingTree:
    r""":func:`optimal_tree` without its input checks, for matrices that are valid already.

    Same minimum, same tree and same tie rule as :func:`optimal_tree`:

    .. math:: H^k(G) = \min_{T:\ \mathrm{height}(T) \le k} H^T(G)

    Use it in loops over many frames whose weights are valid by construction, e.g. the output of
    :func:`~collabmarl.entropy.graphs.interaction_graph`; anything else goes through
    :func:`optimal_tree`.

    Parameters
    ----------
    w : numpy.ndarray or scipy.sparse.csr_array, shape [n, n]
        Float64 weights as :func:`~collabmarl.entropy.validation.check_weights` returns them:
        symmetric, non-negative, finite, zero diagonal. Not checked. A sparse matrix becomes
        dense only over its agents with an edge.
    height : int >= 1 or None
        As :func:`~collabmarl.entropy.validation.check_height` returns it. Not checked.

    Raises
    ------
    CollabError
        Only when the graph exceeds the exact range :data:`EXACT_MAX_AGENTS`.

    References
    ----------
    Li & Pan (2016), IEEE Trans. Inf. Theory 62(6). doi:10.1109/TIT.2016.2555904

    >>> W = np.ones((5, 5)) - np.eye(5)
    >>> optimal_tree_unchecked(W, 2) == optimal_tree(W, 2)
    True
    """
    n = w.shape[0]
    deg = np.asarray(w.sum(axis=1)).ravel()
    vol_total = float(deg.sum())
    active = np.flatnonzero(deg > 0)
    isolated = [int(i) for i in np.flatnonzero(deg <= 0)]
    if active.size == 0 or height == 1:
        entropy = degree_entropy(deg) if active.size else 0.0
        return EncodingTree(tuple(range(n)), entropy, n, "exact", height)
    m = active.size
    if height != 2 and m > EXACT_MAX_AGENTS[None]:  # refuse before a dense copy
        _check_range(m, None if height is None or height >= m - 1 else "k", height)
    if isinstance(w, np.ndarray):
        sub = np.ascontiguousarray(w[np.ix_(active, active)])
    else:
        sub = np.ascontiguousarray(w[np.ix_(active, active)].toarray())
    if height is None or height >= m - 1:
        _check_range(m, None, height)
        entropy, local = _solve_inf(sub, vol_total)
        children = list(local)
    elif height == 2:
        entropy, children = _solve_two(sub, vol_total)
    else:
        _check_range(m, "k", height)
        entropy, local = _solve_k(sub, vol_total, height)
        children = list(local)
    root = tuple(_relabel(c, active) for c in children) + tuple(isolated)
    return EncodingTree(canonical_tree(root), float(entropy), n, "exact", height)


def _check_range(m: int, key: int | str | None, height: int | None) -> None:
    limit = EXACT_MAX_AGENTS[key]
    if m > limit:
        what = "component" if key == 2 else "graph"
        raise CollabError(
            f"optimal_tree(height={height}) is exact only up to {limit} non-isolated agents per "
            f"{what}, this one has {m}; use collabmarl.entropy.greedy_tree for larger graphs"
        )


def _relabel(tree: Tree, index: np.ndarray) -> Tree:
    if isinstance(tree, int):
        return int(index[tree])
    return tuple(_relabel(c, index) for c in tree)


def _bits(mask: int) -> list[int]:
    return [i for i in range(mask.bit_length()) if (mask >> i) & 1]


def _solve_inf(w: np.ndarray, vol_total: float) -> tuple[float, Tree]:
    big_g, big_l, c, _, _ = K.subset_stats(w, vol_total)
    f, split = K.binary_dp(big_g, big_l, c)
    full = (1 << w.shape[0]) - 1
    return float(f[full]), _binary_tree(full, split)


def _binary_tree(mask: int, split: np.ndarray) -> Tree:
    if mask & (mask - 1) == 0:
        return mask.bit_length() - 1
    a = int(split[mask])
    return (_binary_tree(a, split), _binary_tree(mask ^ a, split))


def _solve_two(w: np.ndarray, vol_total: float) -> tuple[float, list[Tree]]:
    """Partition DP per connected component; modules are priced against the whole graph."""
    n_comp, comp = connected_components(sp.csr_array(w), directed=False)
    lam = np.log2(vol_total)
    entropy = 0.0
    modules: list[Tree] = []
    for k in range(n_comp):
        idx = np.flatnonzero(comp == k)
        _check_range(idx.size, 2, 2)
        sub = np.ascontiguousarray(w[np.ix_(idx, idx)])
        big_g, big_l, c, sum_g, sum_c = K.subset_stats(sub, vol_total)
        # Cost of module X as a root child whose own children are its agents.
        module = c + K.flat_cost(big_l, sum_g, sum_c)
        size = 1 << idx.size
        p, q = np.zeros(size), np.zeros(size)
        choice = np.zeros(size, dtype=np.int64)
        entropy += K.partition_dp(size - 1, lam, big_g, module, p, choice, q)
        rest = size - 1
        while rest:
            x = int(choice[rest])
            members = tuple(int(idx[i]) for i in _bits(x))
            modules.append(members if len(members) > 1 else members[0])
            rest ^= x
    return entropy, modules


def _solve_k(w: np.ndarray, vol_total: float, height: int) -> tuple[float, Tree]:
    big_g, big_l, c, sum_g, sum_c = K.subset_stats(w, vol_total)
    f_inf, split = K.binary_dp(big_g, big_l, c)
    levels = [K.flat_cost(big_l, sum_g, sum_c)]  # levels[j - 1] = F_j
    for level in range(2, height):
        levels.append(K.height_level(big_l, big_g, c, c + levels[-1], f_inf, level))
    size = 1 << w.shape[0]
    full = size - 1
    p, q = np.zeros(size), np.zeros(size)
    choice = np.zeros(size, dtype=np.int64)
    entropy = K.partition_dp(full, big_l[full], big_g, c + levels[-1], p, choice, q)

    def build(mask: int, level: int) -> Tree:
        k = bin(mask).count("1")
        if k == 1:
            return mask.bit_length() - 1
        if k - 1 <= level:
            return _binary_tree(mask, split)
        if level == 1:
            return tuple(_bits(mask))
        h_prev = c + levels[level - 2]
        pp = np.zeros(size)
        ch = np.zeros(size, dtype=np.int64)
        K.partition_dp(mask, big_l[mask], big_g, h_prev, pp, ch, q)
        parts = []
        rest = mask
        while rest:
            parts.append(int(ch[rest]))
            rest ^= parts[-1]
        if parts == [mask]:
            return build(mask, level - 1)
        return tuple(build(x, level - 1) for x in parts)

    parts = []
    rest = full
    while rest:
        parts.append(int(choice[rest]))
        rest ^= parts[-1]
    top = build(full, height - 1) if parts == [full] else tuple(build(x, height - 1) for x in parts)
    if isinstance(top, int):
        top = (top,)
    return float(entropy), top
