"""Counting and enumerating encoding trees (series-reduced rooted trees with labelled leaves).

The number a(n) of encoding trees on n agents is Schroeder's fourth problem, OEIS A000311.
Recurrence 3.7 of the paper is right for n >= 2 only when both a(1) = 1 and a(2) = 1 are given
(``docs/paper-notes.md`` §4), and its asymptotic 4.8 needs e^n for e (``docs/paper-notes.md``
§5).

References
----------
OEIS A000311, https://oeis.org/A000311. Li & Pan (2016), doi:10.1109/TIT.2016.2555904
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from functools import lru_cache

from collabmarl.entropy.validation import Tree, check_agent_count, tree_height
from collabmarl.errors import CollabError

__all__ = [
    "count_encoding_trees",
    "encoding_trees_asymptotic",
    "enumerate_trees",
    "ENUMERATE_MAX_AGENTS",
]

#: Largest n that :func:`enumerate_trees` and the brute-force minimum accept (a(8) = 660032).
ENUMERATE_MAX_AGENTS = 8


def count_encoding_trees(n: int) -> int:
    r"""Number a(n) of encoding trees on n labelled agents, an exact int (OEIS A000311).

    Recurrence 3.7 with :math:`a(1) = a(2) = 1`:

    .. math:: a(m+1) = (m+2)\,a(m) + 2\sum_{k=2}^{m-1} \binom{m}{k} a(k)\,a(m-k+1)

    Parameters
    ----------
    n : int >= 1
        Number of agents.

    Examples
    --------
    >>> [count_encoding_trees(n) for n in range(1, 8)]
    [1, 1, 4, 26, 236, 2752, 39208]
    """
    check_agent_count(n)
    return _table(n)[n]


@lru_cache(maxsize=8)
def _table(n: int) -> tuple[int, ...]:
    a = [0, 1, 1]
    for m in range(2, n):
        s = sum(math.comb(m, k) * a[k] * a[m - k + 1] for k in range(2, m))
        a.append((m + 2) * a[m] + 2 * s)
    return tuple(a)


def encoding_trees_asymptotic(n: int) -> float:
    r"""Asymptotic of a(n), eq. 4.8 corrected (e^n, not e: ``docs/paper-notes.md`` §5).

    .. math:: a(n) \sim \frac{n^{n-1}}{\sqrt{2}\, e^n\, (2\ln 2 - 1)^{n - 1/2}}

    >>> round(encoding_trees_asymptotic(10) / count_encoding_trees(10), 3)
    0.956
    """
    check_agent_count(n)
    log_a = (
        (n - 1) * math.log(n) - 0.5 * math.log(2) - n - (n - 0.5) * math.log(2 * math.log(2) - 1)
    )
    return math.exp(log_a)


def enumerate_trees(n: int, *, max_height: int | None = None) -> Iterator[Tree]:
    """Yield every encoding tree on agents ``0..n-1`` once, as canonical nested tuples.

    Every internal node has at least two children, children are ordered by their smallest
    agent, and the root is a tuple (``(0,)`` for n = 1). There are exactly a(n) of them.

    Parameters
    ----------
    n : int, 1 <= n <= ENUMERATE_MAX_AGENTS
    max_height : int or None
        Only trees whose deepest leaf is at depth <= max_height (root at depth 0).

    Examples
    --------
    >>> list(enumerate_trees(3))
    [(0, 1, 2), (0, (1, 2)), ((0, 1), 2), ((0, 2), 1)]
    """
    check_agent_count(n)
    if n > ENUMERATE_MAX_AGENTS:
        raise CollabError(
            f"enumerate_trees(n={n}) would yield {count_encoding_trees(n)} trees; it is meant for "
            f"n <= {ENUMERATE_MAX_AGENTS}. Use optimal_tree for exact minima at larger n"
        )
    if n == 1:
        yield (0,)
        return
    for tree in _trees(tuple(range(n))):
        if max_height is None or tree_height(tree) <= max_height:
            yield tree


def _trees(agents: tuple[int, ...]) -> Iterator[Tree]:
    """Encoding trees on ``agents`` whose root has at least two children."""
    for blocks in _set_partitions(agents):
        if len(blocks) >= 2:
            yield from _products([_subtrees(b) for b in blocks])


@lru_cache(maxsize=4096)
def _subtrees(agents: tuple[int, ...]) -> tuple[Tree, ...]:
    if len(agents) == 1:
        return (agents[0],)
    return tuple(_trees(agents))


def _products(options: list[tuple[Tree, ...]]) -> Iterator[Tree]:
    if not options:
        yield ()
        return
    for head in options[0]:
        for tail in _products(options[1:]):
            yield (head, *tail)


def _set_partitions(items: tuple[int, ...]) -> Iterator[list[tuple[int, ...]]]:
    """Set partitions, blocks ordered by smallest element."""
    if not items:
        yield []
        return
    first, rest = items[0], items[1:]
    for mask in range(1 << len(rest)):
        block = (first, *(x for k, x in enumerate(rest) if (mask >> k) & 1))
        others = tuple(x for k, x in enumerate(rest) if not (mask >> k) & 1)
        for tail in _set_partitions(others):
            yield [block, *tail]
