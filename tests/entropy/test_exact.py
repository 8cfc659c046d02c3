"""Exact solvers against brute force over all a(n) trees, plus invariants."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from collabmarl.entropy import (
    EXACT_MAX_AGENTS,
    brute_force_minimum,
    canonical_tree,
    count_encoding_trees,
    enumerate_trees,
    exhaustive_minimum,
    optimal_tree,
    tree_entropy,
    tree_height,
)
from collabmarl.errors import CollabError

HEIGHTS = [1, 2, 3, None]
KINDS = ["dense", "sparse", "disconnected", "empty", "integer", "kernel", "inverse"]


def _cases(n_per: dict[int, int]) -> list[tuple[int, str, int]]:
    return [(n, kind, s) for n, k in n_per.items() for kind in KINDS for s in range(k)]


# 7 families x (12 + 12 + 10 + 8 + 6 + 4) = 364 graphs, each checked at 4 heights.
@pytest.mark.parametrize("n,kind,seed", _cases({2: 12, 3: 12, 4: 10, 5: 8, 6: 6, 7: 4}))
def test_optimal_equals_brute_force(n: int, kind: str, seed: int, make_graph) -> None:  # type: ignore[no-untyped-def]
    w = make_graph(np.random.default_rng([n, seed, KINDS.index(kind)]), n, kind)
    for height in HEIGHTS:
        fast = optimal_tree(w, height=height)
        slow = brute_force_minimum(w, height=height)
        assert fast.entropy == pytest.approx(slow.entropy, abs=1e-9), (height, w)
        assert tree_entropy(w, fast.as_tuple()) == pytest.approx(fast.entropy, abs=1e-9)
        if height is not None:
            assert tree_height(fast.as_tuple()) <= height
        assert sorted(np.ravel([*_leaves(fast.as_tuple())])) == list(range(n))


def _leaves(tree):  # type: ignore[no-untyped-def]
    if isinstance(tree, int):
        yield tree
    else:
        for c in tree:
            yield from _leaves(c)


@pytest.mark.parametrize("seed", range(6))
def test_general_height_dp_at_heights_4_and_5(seed: int, make_graph) -> None:  # type: ignore[no-untyped-def]
    w = make_graph(np.random.default_rng(seed), 7, "dense" if seed % 2 else "sparse")
    for height in (4, 5):
        assert optimal_tree(w, height).entropy == pytest.approx(
            brute_force_minimum(w, height).entropy, abs=1e-9
        )


@pytest.mark.parametrize("n", [2, 5, 8])
def test_exhaustive_enumerator_scores_every_tree_and_agrees(n: int, make_graph) -> None:  # type: ignore[no-untyped-def]
    w = make_graph(np.random.default_rng(n), n, "dense")
    best, count = exhaustive_minimum(w)
    assert count == count_encoding_trees(n)
    assert best.entropy == pytest.approx(optimal_tree(w).entropy, abs=1e-9)
    assert tree_entropy(w, best.as_tuple()) == pytest.approx(best.entropy, abs=1e-9)


def test_hand_computed_two_triangles() -> None:
    w = np.zeros((6, 6))
    for i, j in [(0, 1), (0, 2), (1, 2), (3, 4), (3, 5), (4, 5), (2, 3)]:
        w[i, j] = w[j, i] = 1.0
    d = w.sum(1)
    vol = d.sum()
    h2 = 2 * (1 / vol) * np.log2(vol / 7) + np.sum(d / vol * np.log2(7 / d))
    best = optimal_tree(w, height=2)
    assert best.as_tuple() == ((0, 1, 2), (3, 4, 5))
    assert best.entropy == pytest.approx(h2, abs=1e-12)
    assert optimal_tree(w, 1).entropy == pytest.approx(-np.sum(d / vol * np.log2(d / vol)))


def test_empty_graph_and_isolated_agents_hang_under_the_root() -> None:
    assert optimal_tree(np.zeros((4, 4))).entropy == 0.0
    assert optimal_tree(np.zeros((4, 4))).as_tuple() == (0, 1, 2, 3)
    w = np.zeros((5, 5))
    w[1, 3] = w[3, 1] = 2.0
    for h in HEIGHTS:  # one edge: the two leaves each cost (1/2) log2 2; isolated agents cost 0
        t = optimal_tree(w, height=h)
        assert t.entropy == pytest.approx(1.0)
        assert {0, 2, 4} <= set(t.as_tuple())
    assert optimal_tree(np.zeros((1, 1))).as_tuple() == (0,)


def _mask(agents) -> int:  # type: ignore[no-untyped-def]
    return sum(1 << int(i) for i in agents)


def _symmetric(edges: list[tuple[int, int]], n: int) -> np.ndarray:
    w = np.zeros((n, n))
    for i, j in edges:
        w[i, j] = w[j, i] = 1.0
    return w


def _cycle(n: int, offset: int = 0) -> list[tuple[int, int]]:
    return [(offset + i, offset + (i + 1) % n) for i in range(n)]


def _clique(agents: range) -> list[tuple[int, int]]:
    return [(i, j) for i in agents for j in agents if i < j]


# Graphs with several optimal trees: symmetric ones, and isolated agents, which fit anywhere at
# no cost. The expected tree comes from enumerating every tree, not from the dynamic programmes.
TIE_GRAPHS = {
    "K6": _symmetric(_clique(range(6)), 6),
    "C5": _symmetric(_cycle(5), 5),
    "C6": _symmetric(_cycle(6), 6),
    "C7": _symmetric(_cycle(7), 7),
    "two triangles": _symmetric(_clique(range(3)) + _clique(range(3, 6)), 6),
    "three edges": _symmetric([(0, 1), (2, 3), (4, 5)], 6),
    "C6 and an isolated agent": _symmetric(_cycle(6, offset=1), 7),
    "C4, K3 and an isolated agent": _symmetric(_cycle(4) + _clique(range(5, 8)), 8),
}
# Those with several optimal partitions, and those (no isolated agent, n <= 6 for enumeration)
# with several optimal binary trees.
TIES_H2 = ["K6", "C5", "C6", "C7", "C6 and an isolated agent", "C4, K3 and an isolated agent"]
TIES_HINF = ["K6", "C5", "C6", "two triangles", "three edges"]


def _brute_entropy(w: np.ndarray):  # type: ignore[no-untyped-def]
    """H^T straight from the definition, from vol and cut of every subset of agents."""
    n = len(w)
    bits = ((np.arange(1 << n)[:, None] >> np.arange(n)) & 1).astype(float)
    vol = bits @ w.sum(axis=1)
    cut = ((bits @ w) * (1.0 - bits)).sum(axis=1)

    def entropy(tree) -> float:  # type: ignore[no-untyped-def]
        total, stack = 0.0, [tree]
        while stack:
            node = stack.pop()
            if isinstance(node, int):
                continue
            parent = _mask(_leaves(node))
            for child in node:
                m = _mask(_leaves(child))
                if cut[m] > 0:
                    total -= cut[m] / vol[-1] * np.log2(vol[m] / vol[parent])
                stack.append(child)
        return total

    return entropy


def _partitions(agents: tuple[int, ...]):  # type: ignore[no-untyped-def]
    """Every set partition, blocks in order of their smallest agent."""
    if not agents:
        yield []
        return
    first, rest = agents[0], agents[1:]
    for mask in range(1 << len(rest)):
        block = (first, *(a for k, a in enumerate(rest) if mask >> k & 1))
        others = tuple(a for k, a in enumerate(rest) if not mask >> k & 1)
        for tail in _partitions(others):
            yield [block, *tail]


def _optima(scored: list, best: float) -> list:  # type: ignore[type-arg]
    return [item for score, item in scored if score <= best + 1e-9]


def _permuted(name: str, seed: int) -> np.ndarray:
    w = TIE_GRAPHS[name]
    perm = np.random.default_rng(seed).permutation(len(w)) if seed else np.arange(len(w))
    return w[np.ix_(perm, perm)]


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("name", TIES_H2)
def test_height_two_tie_rule_picks_the_smallest_masks_among_all_optima(
    name: str, seed: int
) -> None:
    """optimal_tree's documented rule: of all optimal partitions, the blocks (by smallest agent)
    with the lexicographically smallest masks sum 2^i, whatever the labelling."""
    w = _permuted(name, seed)
    entropy = _brute_entropy(w)
    scored = []
    for blocks in _partitions(tuple(range(len(w)))):
        tree = canonical_tree(tuple(b if len(b) > 1 else b[0] for b in blocks))
        scored.append((entropy(tree), (tuple(_mask(b) for b in blocks), tree)))
    best = min(score for score, _ in scored)
    optima = _optima(scored, best)
    assert len(optima) > 1  # the graph really has ties
    got = optimal_tree(w, height=2)
    assert got.entropy == pytest.approx(best, abs=1e-9)
    assert got.as_tuple() == min(optima, key=lambda item: item[0])[1]


def _preorder_masks(tree) -> tuple[int, ...]:  # type: ignore[no-untyped-def]
    """Masks of the non-root nodes in preorder, children by smallest agent (canonical order)."""
    out: list[int] = []

    def visit(node) -> None:  # type: ignore[no-untyped-def]
        if isinstance(node, tuple):
            for child in node:
                out.append(_mask(_leaves(child)))
                visit(child)

    visit(tree)
    return tuple(out)


def _is_binary(tree) -> bool:  # type: ignore[no-untyped-def]
    return isinstance(tree, int) or (len(tree) == 2 and all(_is_binary(c) for c in tree))


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("name", TIES_HINF)
def test_unrestricted_tie_rule_splits_off_the_smallest_mask(name: str, seed: int) -> None:
    """optimal_tree's documented rule for H^inf: a binary tree in which, at every node, the
    child holding the smallest agent has the smallest mask among the optimal splits; that is the
    optimal binary tree whose node masks in canonical preorder are lexicographically smallest."""
    w = _permuted(name, seed)
    entropy = _brute_entropy(w)
    scored = [(entropy(t), t) for t in enumerate_trees(len(w))]
    best = min(score for score, _ in scored)
    binary = [t for t in _optima(scored, best) if _is_binary(t)]
    assert len(binary) > 1
    got = optimal_tree(w)
    assert got.entropy == pytest.approx(best, abs=1e-9)
    assert got.as_tuple() == min(binary, key=_preorder_masks)


def test_exact_range_error_names_greedy() -> None:
    n = EXACT_MAX_AGENTS[None] + 1
    w = np.ones((n, n)) - np.eye(n)
    with pytest.raises(CollabError, match=r"exact only up to 20 .* has 21; use .*greedy_tree"):
        optimal_tree(w)
    m = EXACT_MAX_AGENTS["k"] + 1
    with pytest.raises(CollabError, match=r"height=3\) is exact only up to 14 .*greedy_tree"):
        optimal_tree(np.ones((m, m)) - np.eye(m), height=3)
    # Isolated agents do not count against the range.
    big = np.zeros((30, 30))
    big[:4, :4] = 1.0 - np.eye(4)
    assert optimal_tree(big).entropy == pytest.approx(optimal_tree(big[:4, :4]).entropy)


@pytest.mark.parametrize(
    "bad,match",
    [
        (np.array([[0.0, 1.0], [2.0, 0.0]]), r"not symmetric: W\[0, 1\] = 1.0 but W\[1, 0\] = 2.0"),
        (np.array([[0.0, -1.0], [-1.0, 0.0]]), r"W\[0, 1\] = -1.0 is negative"),
        (np.array([[0.0, np.nan], [np.nan, 0.0]]), r"W\[0, 1\] = nan is not finite"),
        (np.array([[0.0, np.inf], [np.inf, 0.0]]), r"W\[0, 1\] = inf is not finite"),
        (np.array([[1.0, 1.0], [1.0, 0.0]]), r"W\[0, 0\] = 1.0 is a self-loop"),
        (np.ones(3), r"must be a square matrix \[n, n\], got shape \(3,\)"),
        (np.zeros((2, 3)), r"got shape \(2, 3\)"),
    ],
)
def test_bad_weights_raise_naming_the_value(bad: np.ndarray, match: str) -> None:
    with pytest.raises(CollabError, match=match):
        optimal_tree(bad)
    with pytest.raises(CollabError, match=match):
        tree_entropy(bad, (0, 1))


def test_self_loops_can_be_dropped() -> None:
    w = np.array([[5.0, 1.0, 0.0], [1.0, 0.0, 2.0], [0.0, 2.0, 3.0]])
    clean = w - np.diag(np.diag(w))
    got = optimal_tree(w, allow_self_loops=True).entropy
    assert got == optimal_tree(clean).entropy


@pytest.mark.parametrize(
    "tree,match",
    [
        (((0, 1), 1), r"holds agent 1 more than once"),
        ((0, 1), r"misses agent 2"),
        ((0, 1, 5), r"leaf 5 outside 0..2"),
        ((0, (), (1, 2)), r"empty node"),
        ((0, "a", 2), r"holds 'a' of type str"),
    ],
)
def test_bad_trees_raise(tree: object, match: str) -> None:
    with pytest.raises(CollabError, match=match):
        tree_entropy(np.ones((3, 3)) - np.eye(3), tree)


@pytest.mark.parametrize("height", [0, -1, 2.5, True, "2"])
def test_bad_height_raises(height: object) -> None:
    with pytest.raises(CollabError, match=r"height=.* is not a tree height"):
        optimal_tree(np.zeros((2, 2)), height=height)  # type: ignore[arg-type]


_weights = st.integers(2, 7).flatmap(
    lambda n: arrays(np.float64, (n, n), elements=st.floats(0, 10, allow_subnormal=False))
)


def _sym(a: np.ndarray) -> np.ndarray:
    w = np.triu(a, 1)
    return w + w.T


@settings(max_examples=40, deadline=None)
@given(_weights, st.randoms(use_true_random=False))
def test_permutation_invariance(a: np.ndarray, rnd) -> None:  # type: ignore[no-untyped-def]
    w = _sym(a)
    perm = np.array(rnd.sample(range(len(w)), len(w)))
    for h in HEIGHTS:
        assert optimal_tree(w[np.ix_(perm, perm)], h).entropy == pytest.approx(
            optimal_tree(w, h).entropy, abs=1e-9
        )


@settings(max_examples=40, deadline=None)
@given(_weights, st.floats(1e-3, 1e3))
def test_scaling_invariance(a: np.ndarray, scale: float) -> None:
    w = _sym(a)
    for h in HEIGHTS:
        assert optimal_tree(w * scale, h).entropy == pytest.approx(
            optimal_tree(w, h).entropy, abs=1e-9
        )


@settings(max_examples=60, deadline=None)
@given(_weights)
def test_monotone_in_height(a: np.ndarray) -> None:
    w = _sym(a)
    h = {k: optimal_tree(w, k).entropy for k in (1, 2, 3, 4, None)}
    tol = 1e-9
    assert h[None] <= h[4] + tol <= h[3] + 2 * tol <= h[2] + 3 * tol <= h[1] + 4 * tol
    assert h[None] >= -tol


def _reference_binary_dp(big_g, big_l, c):  # type: ignore[no-untyped-def]
    """The H^inf DP as the solver ran it before issue 14 (pure Python, the same sums in the same
    order): f[S] = min over splits, the first candidate lower by more than a relative 1e-12."""
    size = len(big_g)
    f, h, split = np.zeros(size), c.copy(), np.zeros(size, dtype=np.int64)
    for s in range(1, size):
        lowbit = s & -s
        r = s ^ lowbit
        if r == 0:
            continue
        best, arg, sub = np.inf, 0, 0
        while sub != r:
            a = lowbit | sub
            cand = (big_g[a] + big_g[s ^ a]) * big_l[s] + h[a] + h[s ^ a]
            if cand < best - 1e-12 * (1.0 + abs(cand)):
                best, arg = cand, a
            sub = (sub - r) & r
        f[s], h[s], split[s] = best, c[s] + best, arg
    return f, split


def _reference_partition_dp(universe, lam, big_g, h):  # type: ignore[no-untyped-def]
    """The partition DP as the solver ran it before issue 14 (pure Python)."""
    p, choice = np.zeros(universe + 1), np.zeros(universe + 1, dtype=np.int64)
    r = 0
    while True:
        r = (r - universe) & universe
        if r == 0:
            return p, choice
        lowbit = r & -r
        rest = r ^ lowbit
        best, arg, sub = np.inf, 0, 0
        while True:
            x = lowbit | sub
            cand = lam * big_g[x] + h[x] + p[r ^ x]
            if cand < best - 1e-12 * (1.0 + abs(cand)):
                best, arg = cand, x
            if sub == rest:
                break
            sub = (sub - rest) & rest
        p[r], choice[r] = best, arg


@pytest.mark.parametrize("kind", ["dense", "sparse", "integer", "kernel"])
def test_subset_dps_equal_todays_solver_bit_for_bit(kind: str, make_graph) -> None:  # type: ignore[no-untyped-def]
    """Issue 14's faster DPs (one array for G and h; part costs summed once) give exactly the
    values and choices of the DPs they replaced, ties included, on random graphs."""
    from collabmarl.entropy import kernels as K

    for seed in range(3):
        w = make_graph(np.random.default_rng([seed, 14]), 9, kind)
        if not w.any():
            continue
        big_g, big_l, c, sum_g, sum_c = K.subset_stats(w, float(w.sum()))
        f, split = K.binary_dp(big_g, big_l, c)
        ref_f, ref_split = _reference_binary_dp(big_g, big_l, c)
        np.testing.assert_array_equal(f, ref_f)
        np.testing.assert_array_equal(split, ref_split)
        module = c + K.flat_cost(big_l, sum_g, sum_c)
        size = len(big_g)
        p, choice, q = np.zeros(size), np.zeros(size, dtype=np.int64), np.zeros(size)
        K.partition_dp(size - 1, float(np.log2(w.sum())), big_g, module, p, choice, q)
        ref_p, ref_choice = _reference_partition_dp(
            size - 1, float(np.log2(w.sum())), big_g, module
        )
        np.testing.assert_array_equal(p, ref_p)
        np.testing.assert_array_equal(choice, ref_choice)
