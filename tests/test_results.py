"""The generated tables of the studies: each committed Markdown file is what its script prints
over the committed reports, and the READMEs (the studies', the root one) and the Results page
quote the tables of the ones they show verbatim, so that a stage which adds runs cannot leave a
hand-copied number behind."""

from __future__ import annotations

import re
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


RESULTS = FOLDER.parent
ROOT = RESULTS.parent
FINDINGS = RESULTS / "findings.md"
NUMBER = re.compile(r"\d+(?:\.\d+)?[kM]?")


def test_the_findings_are_what_their_script_prints():
    printed = subprocess.run([sys.executable, str(RESULTS / "findings.py")],
                             capture_output=True, text=True, check=True).stdout  # fmt: skip
    assert printed == FINDINGS.read_text()


@pytest.mark.parametrize("page", ["README.md", "docs/results.md"])
def test_the_readme_and_the_results_page_quote_the_findings_verbatim(page):
    assert _unquoted(FINDINGS, ROOT / page) == []


def _section(text: str, heading: str) -> str:
    """The text under ``heading`` (a level-2 heading) to the next level-2 heading."""
    return text.split(f"\n## {heading}\n", 1)[1].split("\n## ", 1)[0]


def test_every_number_the_readme_findings_give_is_one_of_the_findings_table():
    """The prose around the quoted table may only repeat the table's numbers (its seeds, frames,
    run counts and intervals), so that it too is the committed reports' and cannot drift."""
    prose = _section((ROOT / "README.md").read_text(), "What the studies found")
    prose = "\n".join(line for line in prose.splitlines() if not line.startswith(("|", "![")))
    table = "\n".join(_tables(FINDINGS.read_text()))
    assert len(NUMBER.findall(prose)) > 10
    assert sorted(set(NUMBER.findall(prose)) - set(NUMBER.findall(table))) == []


WHEEL = RESULTS / "wheel"


def test_the_wheel_tuning_table_is_what_its_script_prints_and_the_readme_quotes_it():
    printed = subprocess.run([sys.executable, str(WHEEL / "tuning_runs.py")],
                             capture_output=True, text=True, check=True).stdout  # fmt: skip
    assert printed == (WHEEL / "tuning_runs.md").read_text()
    assert _unquoted(WHEEL / "tuning_runs.md", WHEEL / "README.md") == []


def test_the_wheel_verdicts_are_what_their_script_prints_and_the_readme_quotes_them():
    printed = subprocess.run([sys.executable, str(WHEEL / "verdicts.py")],
                             capture_output=True, text=True, check=True).stdout  # fmt: skip
    assert printed == (WHEEL / "verdicts.md").read_text()
    assert len(_tables(printed)) == 2
    assert _unquoted(WHEEL / "verdicts.md", WHEEL / "README.md") == []
