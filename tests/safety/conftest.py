"""Prints how many hostile inputs the safety tests tried, per reader, after the run."""

from __future__ import annotations

import sys


def pytest_terminal_summary(terminalreporter) -> None:  # type: ignore[no-untyped-def]
    hostile = sys.modules.get("collabmarl_safety_hostile")
    if hostile is not None and hostile.TALLY:
        terminalreporter.section("hostile inputs tried")
        terminalreporter.write_line(hostile.summary())
