"""``collab report`` over a committed sweep redraws its committed report byte for byte: every
file of ``report/`` (metrics, tables, figures, the HTML page) and ``summary.txt``, the printed
summary. The sweep and the output are named as the results' READMEs name them, relative to
the repository, since the printed summary's last line names the output as given (the report
names its runs and records its arguments relative to itself): the test draws into a scratch
folder laid out as the repository, whose ``results/NAME/sweep`` is a link to the committed one.
These reports were drawn with ``--normalise minmax``, the default before marl-eval's rule was."""

from __future__ import annotations

import filecmp
import json
import shutil
from pathlib import Path

import pytest

from collabmarl.cli import main

ROOT = Path(__file__).resolve().parents[2]


def _same_tree(ours: Path, committed: Path) -> list[str]:
    """Paths under ``committed`` whose copy under ``ours`` is missing or differs, and back."""
    ours_files = {p.relative_to(ours) for p in ours.rglob("*") if p.is_file()}
    committed_files = {p.relative_to(committed) for p in committed.rglob("*") if p.is_file()}
    differ = [str(p) for p in sorted(ours_files ^ committed_files)]
    for path in sorted(ours_files & committed_files):
        if not filecmp.cmp(ours / path, committed / path, shallow=False):
            differ.append(str(path))
    return differ


def _redraw(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = Path("results") / name
    (tmp_path / folder).mkdir(parents=True)
    (tmp_path / folder / "sweep").symlink_to(ROOT / folder / "sweep", target_is_directory=True)
    monkeypatch.chdir(tmp_path)
    out = folder / "report"
    recorded = json.loads((ROOT / out / "metrics.json").read_text())["arguments"]
    assert recorded["normalisation"] == "minmax"  # drawn before marl-eval's was the default
    argv = ["report", str(folder / "sweep"), "--out", str(out), "--normalise", "minmax"]
    assert main([*argv, "--no-progress"]) == 0
    printed = capsys.readouterr().out.splitlines()
    committed = (ROOT / folder / "summary.txt").read_text().splitlines()
    assert printed == committed
    assert _same_tree(tmp_path / out, ROOT / folder / "report") == []


def test_the_drones_report_redraws_byte_for_byte(tmp_path, capsys, monkeypatch):
    _redraw("cpu-drones", tmp_path, capsys, monkeypatch)


def test_a_copy_redrawn_from_any_folder_is_the_committed_report_byte_for_byte(
    tmp_path, capsys, monkeypatch
):
    """A report names its runs relative to itself, as it records its arguments: a copy of the
    study's folder elsewhere, redrawn from a working folder outside it (the report named by
    its absolute path) and from inside the report (named ``.``), holding only its
    metrics.json each time, gives the committed files, and prints the committed summary but
    for the last line, which names the report as it was given."""
    committed = ROOT / "results" / "cpu-drones"
    copy = tmp_path / "elsewhere" / "drones"
    shutil.copytree(committed, copy)
    report = copy / "report"
    for cwd, given in ((tmp_path, str(report)), (report, ".")):
        metrics = (report / "metrics.json").read_bytes()
        shutil.rmtree(report)
        report.mkdir()
        (report / "metrics.json").write_bytes(metrics)
        monkeypatch.chdir(cwd)
        assert main(["report", "--redraw", given, "--no-progress"]) == 0
        printed = capsys.readouterr().out.splitlines()
        assert printed[:-1] == (committed / "summary.txt").read_text().splitlines()[:-1]
        assert printed[-1].startswith(f"wrote {Path(given) / 'index.html'}, ")
        assert _same_tree(report, committed / "report") == []


@pytest.mark.heavy
@pytest.mark.parametrize(
    ("study", "report", "summary"),
    [
        ("budget", "report", "summary.txt"),
        ("budget", "report-wheel", "summary-wheel.txt"),
        ("budget", "report-ippo-qmix", "summary-ippo-qmix.txt"),
        ("wheel", "report-qmix", "summary-qmix.txt"),
        ("wheel", "report-mappo", "summary-mappo.txt"),
    ],
)
def test_the_budget_reports_redraw_byte_for_byte_from_their_recorded_arguments(
    study, report, summary, tmp_path, capsys, monkeypatch
):
    """The budget and wheel studies' reports were drawn with --budget and the budget study's
    fixed bounds: ``--redraw`` draws each from what its metrics.json records alone, into a copy
    that holds only that file."""
    folder = Path("results") / study
    (tmp_path / folder / report).mkdir(parents=True)
    (tmp_path / folder / "sweep").symlink_to(ROOT / folder / "sweep", target_is_directory=True)
    bounds = Path("results") / "budget" / "bounds.yaml"
    (tmp_path / bounds).parent.mkdir(parents=True, exist_ok=True)
    (tmp_path / bounds).symlink_to(ROOT / bounds)
    metrics = ROOT / folder / report / "metrics.json"
    (tmp_path / folder / report / "metrics.json").write_bytes(metrics.read_bytes())
    monkeypatch.chdir(tmp_path)
    assert main(["report", "--redraw", str(folder / report), "--no-progress"]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed == (ROOT / folder / summary).read_text().splitlines()
    assert _same_tree(tmp_path / folder / report, ROOT / folder / report) == []


@pytest.mark.heavy
@pytest.mark.parametrize(
    "name", ["cpu-balance-wheel", "cpu-discovery-passage", "dynamic", "reproduction"]
)
def test_committed_report_redraws_byte_for_byte(name, tmp_path, capsys, monkeypatch):
    _redraw(name, tmp_path, capsys, monkeypatch)
