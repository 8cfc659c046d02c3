"""Input checks shared by the entropy toolkit: weight matrices and encoding trees.

Every check raises :class:`~collabmarl.errors.CollabError` with a message that names the
parameter, the offending value and the fix, never ``assert``.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import scipy.sparse as sp

from collabmarl.errors import CollabError

__all__ = [
    "Tree",
    "check_agent_count",
    "check_height",
    "check_tree",
    "check_weights",
    "tree_height",
    "tree_leaves",
]

#: An encoding tree as nested tuples of agent indices, e.g. ``((0, 2), (1, 3))``.
Tree = Any

_SYM_RTOL = 1e-9


def check_weights(
    weights: Any, *, name: str = "W", allow_self_loops: bool = False
) -> np.ndarray | sp.csr_array:
    """Validate a weight matrix and return it as float64 (dense ndarray or CSR array).

    The matrix must be square, finite, non-negative, symmetric (to a relative 1e-9) and, unless
    ``allow_self_loops``, have a zero diagonal. With ``allow_self_loops=True`` the diagonal is
    dropped: a self-loop changes vol but never g, and self-interaction is not cooperation
    (``docs/paper-notes.md`` §2).

    >>> check_weights([[0, 1], [1, 0]]).dtype
    dtype('float64')
    """
    if sp.issparse(weights):
        return _check_sparse(weights, name=name, allow_self_loops=allow_self_loops)
    try:
        w = np.array(weights, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise CollabError(f"{name} must be a numeric matrix; converting it failed: {exc}") from exc
    if w.ndim != 2 or w.shape[0] != w.shape[1]:
        raise CollabError(
            f"{name} must be a square matrix [n, n], got shape {w.shape}; pass one frame's "
            "weight matrix (index a [T, n, n] stack by frame)"
        )
    if w.shape[0] == 0:
        raise CollabError(f"{name} has shape {w.shape}: a graph needs at least one agent")
    bad = ~np.isfinite(w)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise CollabError(
            f"{name}[{i}, {j}] = {w[i, j]} is not finite; weights must be finite numbers "
            "(check the trajectory for NaN/inf)"
        )
    if (w < 0).any():
        i, j = np.argwhere(w < 0)[0]
        raise CollabError(
            f"{name}[{i}, {j}] = {w[i, j]} is negative; structural entropy needs "
            "non-negative weights"
        )
    diff = np.abs(w - w.T)
    tol = _SYM_RTOL * max(float(np.abs(w).max()), 1.0)
    if (diff > tol).any():
        i, j = np.argwhere(diff > tol)[0]
        raise _asymmetric(name, i, j, w[i, j], w[j, i])
    diag = np.diagonal(w)
    if (diag != 0).any():
        if not allow_self_loops:
            i = int(np.flatnonzero(diag)[0])
            raise _self_loop(name, i, diag[i])
        w = w.copy()
        np.fill_diagonal(w, 0.0)
    # Exact symmetry, so that the fast solvers and tree_entropy see the same graph.
    return (w + w.T) / 2.0


def _check_sparse(weights: Any, *, name: str, allow_self_loops: bool) -> sp.csr_array:
    w = sp.csr_array(weights, dtype=np.float64)
    n, m = w.shape
    if n != m or n == 0:
        raise CollabError(f"{name} must be a square, non-empty sparse matrix, got shape {w.shape}")
    w.sum_duplicates()
    data = w.data
    if not np.isfinite(data).all():
        k = int(np.flatnonzero(~np.isfinite(data))[0])
        raise CollabError(f"{name} holds a non-finite weight {data[k]}; weights must be finite")
    if (data < 0).any():
        k = int(np.flatnonzero(data < 0)[0])
        raise CollabError(
            f"{name} holds a negative weight {data[k]}; structural entropy needs non-negative "
            "weights"
        )
    asym = abs(w - w.T)
    tol = _SYM_RTOL * max(float(np.abs(data).max()) if data.size else 0.0, 1.0)
    if asym.nnz and asym.max() > tol:
        coo = sp.coo_array(asym)
        k = int(np.argmax(coo.data))
        i, j = int(coo.row[k]), int(coo.col[k])
        raise _asymmetric(name, i, j, w[i, j], w[j, i])
    diag = w.diagonal()
    if (diag != 0).any():
        if not allow_self_loops:
            i = int(np.flatnonzero(diag)[0])
            raise _self_loop(name, i, diag[i])
        w = w - sp.diags_array(diag, format="csr")
    w = sp.csr_array((w + w.T) / 2.0)
    w.eliminate_zeros()
    return w


def check_height(height: Any) -> int | None:
    """Validate a tree height limit and return it as a plain ``int``, or None.

    The height of an encoding tree is the depth of its deepest leaf, the root being at depth 0,
    so the rule is: ``height`` is None (no limit, H^inf) or an integer >= 1 (1: the flat tree of
    H^1, 2: a partition into communities, H^2); ``bool`` is refused although it is an ``int``.
    See ``docs/paper-notes.md`` §1.

    >>> check_height(np.int64(2)), check_height(None)
    (2, None)
    """
    if height is None:
        return None
    if isinstance(height, bool) or not isinstance(height, int | np.integer) or height < 1:
        raise CollabError(
            f"height={height!r} is not a tree height; use an int >= 1 (1: flat, 2: communities) "
            "or None for the unrestricted minimum"
        )
    return int(height)


def check_agent_count(n: Any) -> None:
    """Validate a number of agents ``n``: an integer >= 1 (``bool`` is refused).

    >>> check_agent_count(3)
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise CollabError(f"n={n!r} is not a number of agents; use an int >= 1")


def check_tree(tree: Tree, n: int, *, name: str = "tree") -> Tree:
    """Validate an encoding tree on agents ``0..n-1`` and return it with plain ``int`` leaves.

    A tree is an agent index (a leaf) or a non-empty tuple/list of trees. Each agent must appear
    exactly once.

    >>> check_tree([[0, 2], (1, 3)], 4)
    ((0, 2), (1, 3))
    """
    canon = _canon(tree, name)
    leaves = list(tree_leaves(canon))
    outside = [i for i in leaves if not 0 <= i < n]
    if outside:
        raise CollabError(
            f"{name} has leaf {outside[0]} outside 0..{n - 1}; the graph has {n} agents"
        )
    counts = np.bincount(np.asarray(leaves, dtype=np.int64), minlength=n)
    dup = np.flatnonzero(counts > 1)
    if dup.size:
        raise CollabError(f"{name} holds agent {int(dup[0])} more than once: {tree!r}")
    missing = np.flatnonzero(counts == 0)
    if missing.size:
        raise CollabError(
            f"{name} misses agent {int(missing[0])}; an encoding tree must cover each of the "
            f"{n} agents exactly once"
        )
    return canon


def _canon(tree: Tree, name: str) -> Tree:
    """Plain-int leaves and tuples, iteratively (greedy trees can be deeper than the stack)."""
    if not isinstance(tree, tuple | list):
        return _leaf(tree, name)
    done: dict[int, Tree] = {}
    stack: list[tuple[Any, bool]] = [(tree, False)]
    while stack:
        node, expanded = stack.pop()
        if not isinstance(node, tuple | list):
            done[id(node)] = _leaf(node, name)
        elif expanded:
            done[id(node)] = tuple(done[id(c)] for c in node)
        else:
            if len(node) == 0:
                raise CollabError(f"{name} holds an empty node (); every node needs a child")
            stack.append((node, True))
            stack.extend((c, False) for c in node)
    return done[id(tree)]


def _leaf(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise CollabError(
            f"{name} holds {value!r} of type {type(value).__name__}; use nested tuples of agent "
            "indices, e.g. ((0, 2), (1, 3))"
        )
    return int(value)


def tree_leaves(tree: Tree) -> Iterator[int]:
    """Agent indices of a tree, left to right.

    >>> list(tree_leaves(((0, 2), 1)))
    [0, 2, 1]
    """
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, tuple | list):
            stack.extend(reversed(node))
        else:
            yield int(node)


def tree_height(tree: Tree) -> int:
    """Depth of the deepest leaf, the root being at depth 0 (a flat tuple has height 1).

    >>> tree_height((0, 1, 2)), tree_height(((0, 1), 2)), tree_height(0)
    (1, 2, 0)
    """
    best = 0
    stack = [(tree, 0)]
    while stack:
        node, depth = stack.pop()
        if isinstance(node, tuple | list):
            stack.extend((c, depth + 1) for c in node)
        else:
            best = max(best, depth)
    return best


def _asymmetric(name: str, i: int, j: int, wij: float, wji: float) -> CollabError:
    return CollabError(
        f"{name} is not symmetric: {name}[{i}, {j}] = {wij} but {name}[{j}, {i}] = {wji}; "
        "symmetrise it, e.g. (W + W.T) / 2"
    )


def _self_loop(name: str, i: int, value: float) -> CollabError:
    return CollabError(
        f"{name}[{i}, {i}] = {value} is a self-loop; an agent's interaction with itself is not "
        "cooperation, so the diagonal must be zero (docs/paper-notes.md §2): set it to 0, or "
        "pass allow_self_loops=True to drop it"
    )
