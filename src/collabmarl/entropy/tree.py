"""Structural entropy of a given encoding tree, and the tree object the solvers return.

References
----------
A. Li and Y. Pan, "Structural Information and Dynamical Complexity of Networks",
IEEE Trans. Inf. Theory 62(6):3290-3339, 2016. doi:10.1109/TIT.2016.2555904
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from collabmarl.entropy.validation import Tree, check_tree, check_weights, tree_height, tree_leaves

__all__ = ["EncodingTree", "tree_entropy", "one_dim_entropy", "degree_entropy", "canonical_tree"]


def tree_entropy(weights: Any, tree: Tree, *, allow_self_loops: bool = False) -> float:
    r"""Structural entropy :math:`H^T(G)` of ``weights`` under encoding tree ``tree``, in bits.

    .. math::

        H^T(G) = -\sum_{\alpha \neq \lambda} \frac{g_\alpha}{\mathrm{vol}(G)}
                 \log_2 \frac{\mathrm{vol}(\alpha)}{\mathrm{vol}(\alpha^-)}

    where the sum runs over the non-root nodes :math:`\alpha`, :math:`\alpha^-` is the parent,
    :math:`g_\alpha` the weight of the edges leaving :math:`\alpha` and vol the sum of weighted
    degrees. Conventions (``docs/paper-notes.md`` §2): a term with :math:`g_\alpha = 0` is 0, and
    a graph with no edge has :math:`H = 0`.

    Parameters
    ----------
    weights : array_like or scipy.sparse matrix, shape [n, n]
        Symmetric, non-negative, finite weights with a zero diagonal.
    tree : nested tuples of int
        Leaves are agent indices, each agent exactly once, e.g. ``((0, 2), (1, 3))``. A node with
        one child is allowed; it changes nothing.
    allow_self_loops : bool, default False
        Drop a non-zero diagonal instead of raising.

    Returns
    -------
    float
        :math:`H^T(G)` in bits.

    References
    ----------
    Li & Pan (2016), IEEE Trans. Inf. Theory 62(6). doi:10.1109/TIT.2016.2555904

    Examples
    --------
    Two triangles joined by one edge, split into the two triangles:

    >>> import numpy as np
    >>> W = np.zeros((6, 6))
    >>> for i, j in [(0, 1), (0, 2), (1, 2), (3, 4), (3, 5), (4, 5), (2, 3)]:
    ...     W[i, j] = W[j, i] = 1.0
    >>> round(tree_entropy(W, ((0, 1, 2), (3, 4, 5))), 6)
    1.699514
    >>> round(tree_entropy(W, (0, 1, 2, 3, 4, 5)), 6)  # H^1: Shannon entropy of d / vol
    2.556657
    """
    w = check_weights(weights, allow_self_loops=allow_self_loops)
    n = w.shape[0]
    canon = check_tree(tree, n)
    return _tree_entropy_unchecked(w, canon)


def _tree_entropy_unchecked(w: np.ndarray | sp.csr_array, tree: Tree) -> float:
    n = w.shape[0]
    deg = np.asarray(w.sum(axis=1)).ravel()
    vol_g = float(deg.sum())
    if vol_g <= 0.0 or isinstance(tree, int):
        return 0.0
    # Every node as a row of a 0/1 membership matrix M: vol = M d, internal weight = (M W M^T)_aa.
    rows: list[np.ndarray] = []
    parent: list[int] = []
    stack: list[tuple[Tree, int]] = [(tree, -1)]
    while stack:
        node, par = stack.pop()
        me = len(rows)
        rows.append(np.fromiter(tree_leaves(node), dtype=np.int64))
        parent.append(par)
        if not isinstance(node, int):
            stack.extend((child, me) for child in node)
    lengths = np.array([r.size for r in rows])
    m = sp.csr_array(
        (np.ones(int(lengths.sum())), np.concatenate(rows), np.r_[0, np.cumsum(lengths)]),
        shape=(len(rows), n),
    )
    vol = m @ deg
    inner = np.asarray((sp.csr_array(m @ w)).multiply(m).sum(axis=1)).ravel()
    g = np.maximum(vol - inner, 0.0)
    parents = np.array(parent)
    child = np.flatnonzero(parents >= 0)
    gc, vc, vp = g[child], vol[child], vol[parents[child]]
    live = gc > 0
    return float(-np.sum(gc[live] / vol_g * np.log2(vc[live] / vp[live])))


def one_dim_entropy(weights: Any, *, allow_self_loops: bool = False) -> float:
    r"""H^1 of a weighted graph: Shannon entropy of :math:`d_i / \mathrm{vol}(G)`, in bits.

    .. math:: H^1(G) = -\sum_i \frac{d_i}{\mathrm{vol}(G)} \log_2 \frac{d_i}{\mathrm{vol}(G)}

    References: Li & Pan, IEEE Trans. Inf. Theory 62(6), 2016. doi:10.1109/TIT.2016.2555904

    >>> one_dim_entropy(np.ones((4, 4)) - np.eye(4))
    2.0
    """
    w = check_weights(weights, allow_self_loops=allow_self_loops)
    return degree_entropy(np.asarray(w.sum(axis=1)).ravel())


def degree_entropy(degrees: np.ndarray) -> float:
    r"""H^1 from the weighted degrees ``d [n]``: Shannon entropy of :math:`d_i / \mathrm{vol}(G)`.

    .. math:: H^1(G) = -\sum_{i:\ d_i > 0} \frac{d_i}{\mathrm{vol}(G)}
              \log_2 \frac{d_i}{\mathrm{vol}(G)}, \qquad \mathrm{vol}(G) = \sum_i d_i

    An agent with :math:`d_i = 0` contributes 0, and :math:`\mathrm{vol}(G) = 0` gives 0
    (``docs/paper-notes.md`` §2). The degrees are not checked: pass the row sums of a matrix that
    :func:`~collabmarl.entropy.validation.check_weights` accepts (finite, non-negative), or use
    :func:`one_dim_entropy`, which checks the matrix.

    References: Li & Pan, IEEE Trans. Inf. Theory 62(6), 2016. doi:10.1109/TIT.2016.2555904

    >>> degree_entropy(np.array([1.0, 1.0, 2.0, 0.0]))
    1.5
    """
    vol = float(degrees.sum())
    if vol <= 0.0:
        return 0.0
    p = degrees[degrees > 0] / vol
    return float(-np.sum(p * np.log2(p)))


def canonical_tree(tree: Tree) -> Tree:
    """Order children by their smallest agent and collapse one-child nodes (entropy unchanged).

    >>> canonical_tree(((3, (2,)), (1, 0)))
    ((0, 1), (2, 3))
    """
    top = _canonical(tree)
    return (top,) if isinstance(top, int) else top


def _canonical(tree: Tree) -> Tree:
    if isinstance(tree, int | np.integer):
        return int(tree)
    kids = [_canonical(c) for c in tree]
    if len(kids) == 1:
        return kids[0]
    return tuple(sorted(kids, key=_min_leaf))


def _min_leaf(tree: Tree) -> int:
    return min(tree_leaves(tree))


@dataclass(frozen=True)
class EncodingTree:
    """An encoding tree together with its structural entropy, as returned by the solvers.

    >>> t = EncodingTree(tree=((0, 1), 2), entropy=0.5, n=3, method="exact", height_limit=None)
    >>> t.as_tuple(), t.height, t.communities().tolist()
    (((0, 1), 2), 2, [0, 0, 1])
    """

    tree: Tree
    """The tree as nested tuples; the root is always a tuple."""
    entropy: float
    """:math:`H^T(G)` in bits."""
    n: int
    """Number of agents (leaves)."""
    method: str
    """``"exact"`` or ``"greedy"``."""
    height_limit: int | None
    """The height the tree was optimised under (None: unrestricted)."""

    def as_tuple(self) -> Tree:
        """The tree as nested tuples of agent indices."""
        return self.tree

    @property
    def height(self) -> int:
        """Depth of the deepest leaf; the root is at depth 0."""
        return tree_height(self.tree)

    def communities(self) -> np.ndarray:
        """Community label per agent [n]: the children of the root, numbered by smallest agent."""
        labels = np.empty(self.n, dtype=np.int64)
        kids = sorted(self.tree, key=_min_leaf)
        for k, child in enumerate(kids):
            labels[list(tree_leaves(child))] = k
        return labels
