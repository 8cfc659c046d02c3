"""Greedy encoding trees of height at most k, for any k >= 3: a hierarchy of greedy partitions,
cut down to height k by an exact dynamic programme over the ways to contract it.

The hierarchy is built in four steps; the first three are greedy partitions of
:mod:`collabmarl.entropy.partition`:

1. the communities, the greedy H^2 partition of the agents (as ``greedy_tree(height=2)``, from
   given communities with a warm start);
2. above them, groups of the root's children, put in as long as a partition lowers H;
3. below them, each community split into sub-communities, recursively, as long as a split
   lowers H;
4. then, under every node, adjacent children put under new binary nodes as long as that lowers
   H (``docs/paper-notes.md`` §3).

Contracting a node α (its children become children of its parent π) changes H by

    ΔH = (sum of g_c over the children c of α  -  g_α) / vol(G) · log2( vol(π) / vol(α) )  ≥ 0,

so the whole hierarchy is best when it fits the height. Otherwise a dynamic programme finds the
set of nodes to contract that fits with the least entropy: f(α, A, r) is the least cost of the
subtree of α when its nearest kept ancestor is A and r more levels fit below A's children. A kept
node pays its term against A and leaves r - 1 levels to its children; a contracted one passes A
and r on. That is O(k · sum of depths) time.

Every tree the programme may return for height k is allowed for k + 1, and contracting every
node but the communities gives the H^2 partition, so H^k of the result never rises with k and is
never above ``greedy_tree(height=2)``.

References
----------
Li & Pan (2016), IEEE Trans. Inf. Theory 62(6). doi:10.1109/TIT.2016.2555904
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp
from numba import njit

from collabmarl.entropy.partition import Units, binary_merges, greedy_partition, modules_of
from collabmarl.entropy.validation import Tree

__all__ = ["greedy_hierarchy"]


def greedy_hierarchy(
    w: sp.csr_array,
    deg: np.ndarray,
    height: int,
    *,
    refine: bool,
    restarts: int,
    seed: int,
    start: np.ndarray | None = None,
) -> tuple[Tree, float]:
    r"""A tree of height <= ``height`` (>= 2) and its entropy, for a graph with vol(G) > 0.

    .. math:: H^T(G) = -\sum_{\alpha \neq \lambda} \frac{g_\alpha}{\mathrm{vol}(G)}
              \log_2 \frac{\mathrm{vol}(\alpha)}{\mathrm{vol}(\alpha^-)}

    ``refine``, ``restarts`` and ``seed`` go to every partition
    (:func:`~collabmarl.entropy.partition.greedy_partition`); ``start``, communities to start
    from, to the first (a warm start).

    >>> W = np.zeros((6, 6))
    >>> for i, j in [(0, 1), (0, 2), (1, 2), (3, 4), (3, 5), (4, 5), (2, 3)]:
    ...     W[i, j] = W[j, i] = 1.0
    >>> tree, h = greedy_hierarchy(sp.csr_array(W), W.sum(1), 3, refine=True, restarts=5, seed=0)
    >>> tree, round(h, 6)
    ((((0, 1), 2), (3, (4, 5))), 1.468841)
    """
    opts: dict[str, Any] = {"refine": refine, "restarts": restarts, "seed": seed}
    n = w.shape[0]
    vol_g = float(deg.sum())
    agents = Units.agents(w, deg, vol_g)
    table = _Table(deg)
    label = greedy_partition(agents, **opts, start=start)
    top, _ = agents.coarsen(label)
    nodes = []
    for j, members in enumerate(modules_of(label)):
        if len(members) == 1:
            nodes.append(members[0])
        else:
            nodes.append(table.add(members, top.vol[j], top.cut[j]))
            table.split(agents, np.asarray(members), nodes[-1], opts)
    while len(nodes) > 1:
        label = greedy_partition(top, **opts)
        groups = modules_of(label)
        if len(groups) in (1, len(nodes)):
            break
        top, _ = top.coarsen(label)
        nodes = [
            nodes[g[0]] if len(g) == 1 else table.add([nodes[i] for i in g], top.vol[j], top.cut[j])
            for j, g in enumerate(groups)
        ]
    root = table.add(nodes, vol_g, 0.0)
    for a in range(n, root + 1):
        table.binarize(agents, a)
    parent = np.full(len(table.kids), -1, dtype=np.int64)
    order = [root]  # breadth first: parents before children
    for a in order:
        for c in table.kids[a]:
            parent[c] = a
            order.append(c)
    bfs = np.asarray(order, dtype=np.int64)
    vol, cut = np.asarray(table.vol), np.asarray(table.cut)
    keep = _contract(bfs, parent, vol, cut, height, 1.0 / vol_g)
    up = _kept_parent(bfs, parent, keep)
    kept = bfs[1:][keep[bfs[1:]] & (cut[bfs[1:]] > 0)]
    entropy = -float(np.sum(cut[kept] / vol_g * np.log2(vol[kept] / vol[up[kept]])))
    return _as_tuples(bfs, up, keep, n), max(entropy, 0.0)


class _Table:
    """The hierarchy's nodes: agents are nodes 0..n-1, internal nodes follow."""

    def __init__(self, deg: np.ndarray) -> None:
        self.kids: list[list[int]] = [[] for _ in range(deg.size)]
        self.vol: list[float] = deg.tolist()
        self.cut: list[float] = deg.tolist()

    def add(self, children: list[int], vol: float, cut: float) -> int:
        """A new node over ``children``, with its vol and g."""
        self.kids.append(children)
        self.vol.append(float(vol))
        self.cut.append(float(cut))
        return len(self.kids) - 1

    def split(self, agents: Units, members: np.ndarray, node: int, opts: dict[str, Any]) -> None:
        """Split community ``node`` (agents ``members``) into sub-communities, and those again,
        while a split lowers H."""
        stack = [(members, node)]
        while stack:
            members, node = stack.pop()
            if members.size < 3:
                continue
            sub = agents.subset(members, vol_parent=self.vol[node])
            label = greedy_partition(sub, **opts)
            groups = modules_of(label)
            if len(groups) in (1, members.size):
                continue
            parts, _ = sub.coarsen(label)
            children = []
            for j, g in enumerate(groups):
                if len(g) == 1:
                    children.append(int(members[g[0]]))
                else:
                    children.append(self.add(members[g].tolist(), parts.vol[j], parts.cut[j]))
                    stack.append((members[g], children[-1]))
            self.kids[node] = children

    def binarize(self, agents: Units, node: int) -> None:
        """Put adjacent children of ``node`` under new binary nodes while that lowers H
        (:func:`~collabmarl.entropy.partition.binary_merges`); the height limit decides later
        which of them stay."""
        kids = self.kids[node]
        if len(kids) < 3:
            return
        under = [self._agents_under(c) for c in kids]
        label = np.repeat(np.arange(len(kids)), [len(u) for u in under])
        sub = agents.subset(np.concatenate(under), vol_parent=self.vol[node])
        children, _ = sub.coarsen(label)  # numbered as kids: each first appears in that order
        ids, vol, cut = list(kids), children.vol.tolist(), children.cut.tolist()
        top = set(range(len(kids)))
        for x, y, w_xy, _ in binary_merges(children):
            vol.append(vol[x] + vol[y])
            cut.append(max(cut[x] + cut[y] - 2.0 * w_xy, 0.0))
            ids.append(self.add([ids[x], ids[y]], vol[-1], cut[-1]))
            top -= {x, y}
            top.add(len(ids) - 1)
        self.kids[node] = [ids[t] for t in sorted(top)]

    def _agents_under(self, node: int) -> list[int]:
        out, stack = [], [node]
        while stack:
            x = stack.pop()
            stack.extend(self.kids[x])
            if not self.kids[x]:
                out.append(x)
        return out


def _kept_parent(bfs: np.ndarray, parent: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Each node's nearest kept proper ancestor (-1 for the root)."""
    up = parent.copy()
    for a in bfs[1:]:
        if not keep[up[a]]:
            up[a] = up[up[a]]
    return up


def _as_tuples(bfs: np.ndarray, up: np.ndarray, keep: np.ndarray, n: int) -> Tree:
    """The kept nodes as nested tuples, children ordered by their smallest agent."""
    low = np.full(up.size, np.iinfo(np.int64).max)
    low[:n] = np.arange(n)
    built: dict[int, list[tuple[int, Tree]]] = {int(a): [] for a in bfs if keep[a]}
    for a in bfs[:0:-1]:  # children before parents
        if a < n:
            built[int(up[a])].append((int(a), int(a)))
        elif keep[a]:
            children = sorted(built.pop(int(a)))
            built[int(up[a])].append((int(low[a]), tuple(c for _, c in children)))
        low[up[a]] = min(low[up[a]], low[a])
    return tuple(c for _, c in sorted(built[int(bfs[0])]))


@njit(cache=True)
def _contract(
    bfs: np.ndarray, parent: np.ndarray, vol: np.ndarray, g: np.ndarray, k: int, inv: float
) -> np.ndarray:  # pragma: no cover
    """Which nodes to keep [N] so that the tree has height <= k with the least entropy.

    f[a, j, r]: least cost of a's subtree when a's nearest kept ancestor is its ancestor at depth
    j and r more levels fit below that ancestor's children; sum_c f[c, j, r] over a's children
    is ``pass_on`` (a contracted) and sum_c f[c, depth a, r] is ``below`` (a kept)."""
    n_nodes = bfs.shape[0]
    depth = np.zeros(n_nodes, dtype=np.int64)
    leaf = np.ones(n_nodes, dtype=np.bool_)
    for a in bfs[1:]:
        depth[a] = depth[parent[a]] + 1
        leaf[parent[a]] = False
    off = np.zeros(n_nodes + 1, dtype=np.int64)
    for a in range(n_nodes):
        off[a + 1] = off[a] + depth[a] * k
    f = np.zeros(off[n_nodes])
    pass_on = np.zeros(off[n_nodes])
    kept = np.zeros(off[n_nodes], dtype=np.bool_)
    below = np.zeros((n_nodes, k))
    anc_vol = np.empty(depth.max() + 1)
    for q in range(n_nodes - 1, 0, -1):
        a = bfs[q]
        b = parent[a]
        for j in range(depth[a] - 1, -1, -1):
            anc_vol[j] = vol[b]
            b = parent[b]
        for j in range(depth[a]):
            term = 0.0
            if g[a] > 0.0:
                term = -g[a] * inv * np.log2(vol[a] / anc_vol[j])
            for r in range(k):
                x = off[a] + j * k + r
                if leaf[a]:
                    f[x] = term
                elif r >= 1 and term + below[a, r - 1] < pass_on[x]:
                    f[x] = term + below[a, r - 1]
                    kept[x] = True
                else:
                    f[x] = pass_on[x]
        p = parent[a]
        for j in range(depth[p]):
            for r in range(k):
                pass_on[off[p] + j * k + r] += f[off[a] + j * k + r]
        for r in range(k):
            below[p, r] += f[off[a] + depth[p] * k + r]
    keep = np.zeros(n_nodes, dtype=np.bool_)
    keep[bfs[0]] = True
    at_j = np.zeros(n_nodes, dtype=np.int64)
    at_r = np.zeros(n_nodes, dtype=np.int64)
    at_r[bfs[0]] = k
    for a in bfs[1:]:
        p = parent[a]
        j, r = (depth[p], at_r[p] - 1) if keep[p] else (at_j[p], at_r[p])
        at_j[a], at_r[a] = j, r
        keep[a] = leaf[a] or kept[off[a] + j * k + r]
    return keep
