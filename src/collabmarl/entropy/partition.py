"""Greedy partitions for the two-level cost of structural entropy, at any level of a tree.

A *unit* u is an agent or a group of agents, with volume vol_u, cut g_u (the weight of its edges
to other units) and a weight s_u; a *module* X is a set of units, with vol_X, g_X and
s_X = sum of s_u over its units. Putting the units into modules that hang under a node P of volume
vol_P costs, up to a constant that does not depend on the partition,

    phi(X) = [ g_X · log2(vol_P / vol_X) + s_X · log2(vol_X) ] / vol(G)        (summed over X)

- Agents as units (s_u = d_u) under the root: the sum is H^2 (``docs/paper-notes.md`` §1, §6).
- Modules as units (s_u = g_u) under the root: the change of H when a level of groups is put
  between the root and its children, so the same search builds a tree bottom up.
- Agents of one module P as units: the change of H when P's agents are split into sub-modules.

Two searches, both on adjacent pairs only (merging modules with no edge between them never lowers
the cost, ``docs/paper-notes.md`` §6):

- :func:`merge_units`: the heap merge of the adjacent pair with the most negative change (the
  greedy of HISEvent);
- :func:`refine_units`: local moves from that merge and from single units (the node-moving phase of
  Louvain, with each change O(deg) from vol, g and s), merges of whole modules at coarser levels,
  and perturbations of the best partition (iterated local search).

Both run in numba (:mod:`collabmarl.entropy.partition_kernels`). A search can also start from a
given partition, e.g. the previous frame's communities (a warm start, :func:`greedy_partition`
with ``start``).

References
----------
Li & Pan (2016), IEEE Trans. Inf. Theory 62(6). doi:10.1109/TIT.2016.2555904
Blondel, Guillaume, Lambiotte & Lefebvre, "Fast unfolding of communities in large networks",
J. Stat. Mech. (2008) P10008. doi:10.1088/1742-5468/2008/10/P10008
Lourenço, Martin & Stützle, "Iterated Local Search", Handbook of Metaheuristics (2003).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from collabmarl.entropy import partition_kernels as PK
from collabmarl.entropy.partition_kernels import STOP, Graph, Scale

__all__ = [
    "Units",
    "binary_merges",
    "entropy_change",
    "greedy_partition",
    "merge_units",
    "modules_of",
    "refine_units",
]


@dataclass(frozen=True)
class Units:
    """Units to partition: the graph between them (CSR arrays) and their statistics (module
    docstring). The graph holds the edges between distinct units only; an edge to anything
    outside the units (outside P) counts in ``cut`` but not in the graph.
    """

    indptr: np.ndarray
    """[m + 1] int64: the edges of unit u are entries indptr[u]:indptr[u + 1]."""
    indices: np.ndarray
    """int64: the other unit of each edge."""
    weights: np.ndarray
    """float64: the weight of each edge (each edge is stored from both ends)."""
    vol: np.ndarray
    """[m] volume of each unit."""
    cut: np.ndarray
    """[m] weight of the edges leaving each unit (to other units or outside P)."""
    s: np.ndarray
    """[m] the weight s_u of the cost: the degree for agents, the cut for modules."""
    log_parent: float
    """log2 vol_P of the node the modules hang under."""
    vol_total: float
    """vol(G) of the whole graph."""

    @property
    def tol(self) -> float:
        """A change must be below -tol to be taken."""
        return STOP * (1.0 + abs(self.log_parent))

    def arrays(self) -> Graph:
        """The tuple the numba kernels take."""
        return (self.indptr, self.indices, self.weights, self.vol, self.cut, self.s)

    @property
    def scale(self) -> Scale:
        """(log2 vol_P, 1 / vol(G), tolerance), as the numba kernels take it."""
        return (self.log_parent, 1.0 / self.vol_total, self.tol)

    @staticmethod
    def agents(w: sp.csr_array, deg: np.ndarray, vol_total: float) -> Units:
        """The agents of ``w`` as units under the root (the H^2 problem)."""
        d = np.ascontiguousarray(deg, dtype=np.float64)
        graph = (w.indptr.astype(np.int64), w.indices.astype(np.int64), w.data.astype(np.float64))
        return Units(*graph, d, d, d, math.log2(vol_total), vol_total)

    def subset(self, index: np.ndarray, vol_parent: float) -> Units:
        """The units ``index`` alone, under a node of volume ``vol_parent``; their edges to the
        other units still count in their cut."""
        graph = PK.restrict(self.arrays(), np.ascontiguousarray(index, dtype=np.int64))
        return Units(*graph, math.log2(vol_parent), self.vol_total)

    def coarsen(self, label: np.ndarray) -> tuple[Units, np.ndarray]:
        """The modules of ``label`` as the units of the level above (s = cut), and the index of
        each unit's module among them (modules numbered by first appearance)."""
        (ip, ix, wx, vol, cut, _), unit = PK.aggregate(self.arrays(), PK.renumber(label))
        return Units(ip, ix, wx, vol, cut, cut, self.log_parent, self.vol_total), unit


def greedy_partition(
    units: Units,
    *,
    refine: bool,
    restarts: int,
    seed: int,
    start: np.ndarray | None = None,
    active: np.ndarray | None = None,
    split: np.ndarray | None = None,
) -> np.ndarray:
    """Module of each unit [m]: :func:`merge_units`, then :func:`refine_units` if ``refine``.

    With ``start`` (a module per unit, any integers) there are no merges: the modules of
    ``start`` are split into their connected parts (units of volume 0 alone), which never
    raises the cost (``docs/paper-notes.md`` §6); with ``refine``, each module is searched again
    from its single units and split where that lowers the cost (the move that undoes an earlier
    merge, :func:`~collabmarl.entropy.partition_kernels.split_modules`), and
    :func:`refine_units` searches from there (``warm=True``): a warm start, e.g. from the
    previous frame's communities.

    ``active`` (with ``start``; a bool per unit, None: all) limits that search to a region:
    only modules with an active unit are searched from single units, the unit moves start from
    the active units (a unit that moves makes its neighbours active, as in the fast local
    moving of Louvain), and the perturbations pick their region from the active units; the
    other modules keep their ``start`` (after the split into connected parts) unless a move
    reaches them. The moves at coarser levels still see every module. No active unit: only the
    split into connected parts. ``split`` (a bool per unit; default ``active``) picks the
    modules searched from single units instead. The cost is still at most that of ``start``.

    >>> w = sp.csr_array(np.array([[0, 1, .1, 0], [1, 0, 0, 0], [.1, 0, 0, 1], [0, 0, 1, 0.]]))
    >>> d = w.sum(axis=1)
    >>> greedy_partition(Units.agents(w, d, 4.2), refine=True, restarts=5, seed=0).tolist()
    [0, 0, 2, 2]
    >>> u = Units.agents(w, d, 4.2)
    >>> greedy_partition(u, refine=False, restarts=0, seed=0, start=np.zeros(4)).tolist()
    [0, 0, 0, 0]
    """
    if start is None:
        label = merge_units(units)
        return refine_units(units, label, restarts, seed) if refine else label
    label = PK.connected_parts(units.arrays(), PK.renumber(np.asarray(start, dtype=np.int64)))
    if not refine:
        return label
    every = active is None
    active = np.ones(label.size, dtype=np.bool_) if every else np.asarray(active, dtype=np.bool_)
    if not active.any():
        return label
    hot = active if split is None else np.asarray(split, dtype=np.bool_)
    PK.split_modules(units.arrays(), label, units.scale, hot)
    return refine_units(units, label, restarts, seed, warm=True, active=None if every else active)


def entropy_change(units: Units, label: np.ndarray) -> float:
    r"""Change of H when the units, each a child of P, are grouped into the modules of ``label``
    (a module of one unit adds no node):

    .. math:: \Delta H = \sum_X \phi(X) - \sum_u \phi(\{u\})

    For the agents under the root, :math:`H^2 = H^1 + \Delta H`.

    >>> w = sp.csr_array(np.array([[0, 1, .1, 0], [1, 0, 0, 0], [.1, 0, 0, 1], [0, 0, 1, 0.]]))
    >>> d = w.sum(axis=1)
    >>> round(entropy_change(Units.agents(w, d, 4.2), np.array([0, 0, 2, 2])), 4)
    -0.9524
    """
    graph, scale = units.arrays(), units.scale
    single = np.arange(units.vol.size, dtype=np.int64)
    grouped = PK.partition_cost(graph, np.ascontiguousarray(label, dtype=np.int64), scale)
    return float(grouped - PK.partition_cost(graph, single, scale))


def merge_units(units: Units) -> np.ndarray:
    r"""Module of each unit [m] after greedy merging: from single units, merge the adjacent pair
    of modules with the most negative change of :math:`\sum_X \phi(X)`, until none is negative.

    A merge of X and Y with weight w_XY between them changes the cost by
    :math:`\phi(X \cup Y) - \phi(X) - \phi(Y)`, with
    :math:`g_{X \cup Y} = g_X + g_Y - 2 w_{XY}`, O(1) per candidate; a step costs O(deg log m).

    >>> w = sp.csr_array(np.array([[0, 1, .1, 0], [1, 0, 0, 0], [.1, 0, 0, 1], [0, 0, 1, 0.]]))
    >>> d = w.sum(axis=1)
    >>> merge_units(Units.agents(w, d, float(d.sum()))).tolist()
    [0, 0, 2, 2]
    """
    return PK.merges(units.arrays(), units.scale, False)[0]


def binary_merges(units: Units) -> list[tuple[int, int, float, float]]:
    r"""A greedy binary hierarchy over the units, all children of P: repeatedly put the adjacent
    pair of P's children X, Y whose new parent X ∪ Y lowers H the most under that new node, until
    none lowers it. The change (``docs/paper-notes.md`` §3) is

    .. math:: \Delta H = \frac{2 w_{XY}}{\mathrm{vol}\,G}
              \log_2 \frac{\mathrm{vol}(X \cup Y)}{\mathrm{vol}\,P} \le 0

    Returns the merges in order, (x, y, w_XY, ΔH): ids below m are units, the t-th merge makes
    node m + t. On a sparse graph a step costs O(deg log m).

    >>> w = sp.csr_array(np.array([[0, 1, .1, 0], [1, 0, 0, 0], [.1, 0, 0, 1], [0, 0, 1, 0.]]))
    >>> d = w.sum(axis=1)
    >>> [(x, y) for x, y, _, _ in binary_merges(Units.agents(w, d, 4.2))]
    [(0, 1), (2, 3)]
    """
    _, pairs, weight, delta = PK.merges(units.arrays(), units.scale, True)
    m = units.vol.size
    node = list(range(m))  # the node each module stands for
    out = []
    for t, (x, y) in enumerate(pairs.tolist()):
        out.append((node[x], node[y], float(weight[t]), float(delta[t])))
        node[x] = m + t
    return out


def refine_units(
    units: Units,
    start: np.ndarray,
    restarts: int,
    seed: int,
    *,
    warm: bool = False,
    active: np.ndarray | None = None,
) -> np.ndarray:
    r"""Improve the partition ``start`` [m] of ``units`` by local search; never raises its cost.

    The cost is :math:`\sum_X \phi(X)` (module docstring). Three moves, each taken only when it
    lowers the cost by more than a relative 1e-12, repeated until none does:

    1. **Unit moves**: visit the units in order and move each to the adjacent module (or to a new
       module of its own) with the most negative change,
       :math:`\phi(A \setminus u) - \phi(A) + \phi(B \cup u) - \phi(B)`, where
       :math:`g_{A \setminus u} = g_A - g_u + 2 w(u, A \setminus u)` and
       :math:`g_{B \cup u} = g_B + g_u - 2 w(u, B)`: O(deg u) per unit. A module with no edge to
       u is never better than a new one (the merge argument above).
    2. **Dissolving a module**: move its units one by one to their best other adjacent module and
       keep the result if the total change is negative; this undoes a module that single moves
       cannot empty.
    3. **Coarser levels**: the modules become units and move as in 1 (merges of whole modules, and
       moves of merged blocks), as in Louvain's aggregation.

    The search runs from ``start`` and from single units, and keeps the better; a ``warm``
    search (``start`` a near-optimal partition, e.g. the previous frame's) runs from ``start``
    alone and without move 2, which changed nothing there in the benchmark's swarms and costs a
    third of the search. Then, ``restarts`` times (iterated local search, draws from
    ``numpy.random.default_rng(seed)``): pick a random unit, take its module and the modules
    adjacent to it, move 3 of their units at random to a neighbour's module (or a new one),
    search those modules again as above, and keep the result if their cost is lower. Only those
    modules change, so their cost decides; a perturbation costs O(m) plus the search of that
    region. ``start`` holds module ids in 0..m-1. ``active`` (a bool per unit, with ``warm``)
    starts the unit moves from those units only and draws the perturbed regions among them
    (:func:`greedy_partition`).

    Returns
    -------
    numpy.ndarray [m]
        Module of each unit; its cost is at most that of ``start``.

    >>> w = sp.csr_array(np.array([[0, 1, .1, 0], [1, 0, 0, 0], [.1, 0, 0, 1], [0, 0, 1, 0.]]))
    >>> d = w.sum(axis=1)
    >>> u = Units.agents(w, d, float(d.sum()))
    >>> modules_of(refine_units(u, np.arange(4), restarts=2, seed=0))
    [[0, 1], [2, 3]]
    """
    graph, scale = units.arrays(), units.scale
    best = np.ascontiguousarray(start, dtype=np.int64).copy()
    if active is not None and warm:
        pool = np.flatnonzero(np.asarray(active, dtype=np.bool_) & (units.vol > 0))
        PK.improve_local(graph, best, scale, np.array(active, dtype=np.bool_))
    else:
        pool = np.flatnonzero(units.vol > 0)
        PK.improve(graph, best, scale, not warm)
    if not warm:
        best_cost = PK.partition_cost(graph, best, scale)
        single = np.arange(best.size, dtype=np.int64)
        PK.improve(graph, single, scale)
        if PK.partition_cost(graph, single, scale) < best_cost - units.tol:
            best = single
    if restarts == 0:
        return best
    # Per restart: the unit that picks the region, then (unit, join?, neighbour) per kicked unit.
    draws = np.random.default_rng(seed).random((restarts, 1 + 3 * PK.KICK))
    PK.perturb_and_search(graph, best, scale, draws, pool)
    return best


def modules_of(label: np.ndarray) -> list[list[int]]:
    """The modules of a labelling, each sorted, ordered by their smallest member.

    >>> modules_of(np.array([3, 0, 3, 1]))
    [[0, 2], [1], [3]]
    """
    order = np.argsort(label, kind="stable")
    cuts = np.flatnonzero(np.diff(label[order])) + 1
    groups = [sorted(part.tolist()) for part in np.split(order, cuts)]
    return sorted(groups, key=lambda group: group[0])
