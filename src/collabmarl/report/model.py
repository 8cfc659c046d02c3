"""The report as data: what :func:`~collabmarl.report.pipeline.make_report` computed, and its
problems grouped for reading. The renderers (``html_page``, the printed summary) read a
:class:`Report`; none of them knows how it was made."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from collabmarl.report.loading import Problem, Results
from collabmarl.stats.normalise import Normalisation

__all__ = ["NAMES_SHOWN", "ProblemGroup", "Report", "group_problems"]

NAMES_SHOWN = 3
"""How many names a group of problems lists before it says how many more there are."""


@dataclass
class Report:
    """What :func:`~collabmarl.report.pipeline.make_report` computed and wrote."""

    out: Path
    results: Results
    normalisation: Normalisation
    metrics: dict[str, Any]
    files: list[Path] = field(default_factory=list)
    summary: str = ""

    @property
    def problems(self) -> list[Problem]:
        """Damaged runs and incomplete cells, loading's and the statistics' together."""
        return [Problem(**p) for p in self.metrics["problems"]]

    @property
    def problem_groups(self) -> list[ProblemGroup]:
        """:attr:`problems`, one entry per distinct note (see :func:`group_problems`)."""
        return group_problems(self.problems, runs=self.results.runs["run"])


@dataclass(frozen=True)
class ProblemGroup:
    """Problems with the same reason and verdict: one line of the report's problem list."""

    reason: str
    excluded: bool
    wheres: tuple[str, ...]
    """Each problem's :attr:`~collabmarl.report.loading.Problem.where`, in report order."""
    names: tuple[str, ...]
    """What a line shows of each ``where``: a run's folder name, a cell's ``task/algorithm``."""
    noun: str
    """``runs``, ``cells``, or ``runs and cells``."""

    def label(self, code: Callable[[str], str] = str) -> str:
        """Where the problem is: the ``where`` itself for one problem, else e.g.
        ``12 runs (a, b, c, ... 9 more)``. ``code`` renders each name (HTML: escaped, in
        ``<code>``); the rest of the label is plain words and digits.

        >>> ProblemGroup("r", False, ("x/a", "x/b"), ("a", "b"), "runs").label()
        '2 runs (a, b)'
        """
        if len(self.wheres) == 1:
            return code(self.wheres[0])
        # Listing one more name costs no more room than saying "1 more".
        shown = self.names if len(self.names) <= NAMES_SHOWN + 1 else self.names[:NAMES_SHOWN]
        listed = ", ".join(code(n) for n in shown)
        hidden = len(self.names) - len(shown)
        more = f", ... {hidden} more" if hidden else ""
        return f"{len(self.wheres)} {self.noun} ({listed}{more})"


def group_problems(problems: Sequence[Problem], *, runs: Iterable[str]) -> list[ProblemGroup]:
    """One :class:`ProblemGroup` per distinct ``(reason, excluded)``, in the order each first
    appears. ``runs`` are the usable runs' folders: a ``where`` among them, or an excluded one,
    is a run (shown by its folder name); any other is a cell (shown as ``task/algorithm``).
    """
    usable = set(runs)
    grouped: dict[tuple[str, bool], list[Problem]] = {}
    for p in problems:
        grouped.setdefault((p.reason, p.excluded), []).append(p)
    return [_group(reason, excluded, members, usable)
            for (reason, excluded), members in grouped.items()]  # fmt: skip


def _group(reason: str, excluded: bool, members: list[Problem], runs: set[str]) -> ProblemGroup:
    is_run = [p.excluded or p.where in runs for p in members]
    names = [Path(p.where).name if run else p.where for p, run in zip(members, is_run, strict=True)]
    noun = "runs" if all(is_run) else "cells" if not any(is_run) else "runs and cells"
    return ProblemGroup(reason, excluded, tuple(p.where for p in members), tuple(names), noun)
