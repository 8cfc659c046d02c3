"""a(n) against OEIS A000311 and an independent generating-function count."""

from __future__ import annotations

import math
from fractions import Fraction

import pytest

from collabmarl.entropy import count_encoding_trees, encoding_trees_asymptotic, enumerate_trees
from collabmarl.errors import CollabError

# OEIS A000311, n = 1..20, copied from https://oeis.org/A000311 (offset: a(1) = 1).
A000311 = [
    1, 1, 4, 26, 236, 2752, 39208, 660032, 12818912, 282137824, 6939897856, 188666182784,
    5617349020544, 181790703209728, 6353726042486272, 238513970965257728,
    9571020586419012608, 408837905660444010496, 18522305410364986906624,
    887094711304119347388416,
]  # fmt: skip


def test_recurrence_matches_oeis() -> None:
    assert [count_encoding_trees(n) for n in range(1, 21)] == A000311
    assert all(isinstance(count_encoding_trees(n), int) for n in range(1, 21))


def _egf_counts(n_max: int) -> list[int]:
    """Independent count: the EGF A(x) of series-reduced trees solves e^A = 2A - x + 1, i.e.
    A = x + (e^A - 1 - A). Iterate on truncated power series with exact fractions."""
    a = [Fraction(0)] * (n_max + 1)
    for _ in range(n_max + 1):
        e = [Fraction(0)] * (n_max + 1)  # e = exp(A), by e' = A' e
        e[0] = Fraction(1)
        for m in range(1, n_max + 1):
            e[m] = sum(k * a[k] * e[m - k] for k in range(1, m + 1)) / m
        new = [e[m] - a[m] for m in range(n_max + 1)]
        new[0] = Fraction(0)
        new[1] += 1
        a = new
    return [int(a[n] * math.factorial(n)) for n in range(1, n_max + 1)]


def test_independent_generating_function_agrees() -> None:
    assert _egf_counts(20) == A000311


@pytest.mark.parametrize("n", range(1, 8))
def test_enumeration_yields_a_n_distinct_trees(n: int) -> None:
    trees = list(enumerate_trees(n))
    assert len(trees) == len(set(trees)) == A000311[n - 1]


def test_enumeration_height_filter() -> None:
    assert list(enumerate_trees(4, max_height=1)) == [(0, 1, 2, 3)]
    assert len(list(enumerate_trees(3, max_height=2))) == 4


def test_corrected_asymptotic() -> None:
    assert encoding_trees_asymptotic(10) / A000311[9] == pytest.approx(0.956, abs=5e-4)
    ratios = [encoding_trees_asymptotic(n) / A000311[n - 1] for n in (5, 10, 20)]
    assert ratios == sorted(ratios) and ratios[-1] < 1  # tends to 1 from below
    # As printed (e instead of e^n) it is off by e^(n-1), docs/paper-notes.md §5.
    printed = encoding_trees_asymptotic(10) * math.e**9
    assert printed / A000311[9] > 1000


def test_wrong_start_of_recurrence_is_not_what_we_compute() -> None:
    # docs/paper-notes.md §4: starting from a(1) alone gives 3, 12, ... ; a(3) must be 4.
    assert count_encoding_trees(3) == 4


@pytest.mark.parametrize("n", [0, -3, 2.0, True])
def test_bad_n(n: object) -> None:
    with pytest.raises(CollabError, match=r"n=.* is not a number of agents"):
        count_encoding_trees(n)  # type: ignore[arg-type]


def test_enumeration_refuses_large_n() -> None:
    with pytest.raises(CollabError, match=r"enumerate_trees\(n=9\) would yield 12818912"):
        next(enumerate_trees(9))
