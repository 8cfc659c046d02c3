"""The generated tables of the reproduction and the budget study: each committed Markdown file
is what its script prints over the committed report, and the README quotes the tables of the
ones it shows verbatim, so that a stage which adds runs cannot leave a hand-copied number behind."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

FOLDER = Path(__file__).resolve().parents[1] / "results" / "reproduction"
METRICS = FOLDER / "report" / "metrics.json"
GENERATED = {"side_by_side.py": "table1_side_by_side.md", "figure4_ranks.py": "figure4_ranks.md",
             "main_grid.py": "main_grid.md", "controls.py": "controls.md",
             "compute.py": "compute.md"}  # fmt: skip
QUOTED = ("main_grid.md", "controls.md")
"""The generated files whose tables the README holds (the others it points to)."""


def _tables(text: str) -> list[str]:
    """The Markdown tables of ``text``: runs of lines that start with ``|``."""
    blocks = [block.strip() for block in text.split("\n\n")]
    return [block for block in blocks if block.startswith("|")]


@pytest.mark.parametrize(("script", "output"), GENERATED.items())
def test_committed_table_is_what_its_script_prints(script, output):
    printed = subprocess.run([sys.executable, str(FOLDER / script), str(METRICS)],
                             capture_output=True, text=True, check=True).stdout  # fmt: skip
    assert printed == (FOLDER / output).read_text()


def _unquoted(generated: Path, readme: Path) -> list[str]:
    """The tables of ``generated`` (which must hold one) that ``readme`` does not quote
    verbatim."""
    tables = _tables(generated.read_text())
    assert tables, f"{generated} has no table"
    text = readme.read_text()
    return [table for table in tables if table not in text]


@pytest.mark.parametrize("output", QUOTED)
def test_readme_quotes_the_generated_tables_verbatim(output):
    assert _unquoted(FOLDER / output, FOLDER / "README.md") == []


BUDGET = FOLDER.parent / "budget"


def test_the_budget_studys_table_1_side_by_side_is_what_its_script_prints():
    names = ("report", "report-wheel", "report-ippo-qmix")
    reports = [str(BUDGET / name / "metrics.json") for name in names]
    printed = subprocess.run([sys.executable, str(BUDGET / "side_by_side.py"), *reports],
                             capture_output=True, text=True, check=True).stdout  # fmt: skip
    assert printed == (BUDGET / "table1_side_by_side.md").read_text()


def test_the_budget_studys_wheel_runs_are_what_their_script_prints_and_draws(tmp_path):
    figure = tmp_path / "wheel_runs.png"
    printed = subprocess.run(
        [sys.executable, str(BUDGET / "wheel_runs.py"), str(BUDGET / "sweep"), str(figure)],
        capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    assert printed == (BUDGET / "wheel_runs.md").read_text()
    assert figure.read_bytes() == (BUDGET / "wheel_runs.png").read_bytes()


def test_the_budget_readme_quotes_the_wheel_runs_table_verbatim():
    (table,) = _tables((BUDGET / "wheel_runs.md").read_text())
    assert table in (BUDGET / "README.md").read_text()


@pytest.mark.parametrize("table", ["budget_improvement.md", "budget_iqm_difference.md"])
def test_the_budget_readme_quotes_the_ippo_and_qmix_budget_tables_verbatim(table):
    generated = BUDGET / "report-ippo-qmix" / "tables" / table
    assert _unquoted(generated, BUDGET / "README.md") == []


WHEEL = FOLDER.parent / "wheel"


def test_the_wheel_tuning_table_is_what_its_script_prints_and_the_readme_quotes_it():
    printed = subprocess.run([sys.executable, str(WHEEL / "tuning_runs.py")],
                             capture_output=True, text=True, check=True).stdout  # fmt: skip
    assert printed == (WHEEL / "tuning_runs.md").read_text()
    assert _unquoted(WHEEL / "tuning_runs.md", WHEEL / "README.md") == []
