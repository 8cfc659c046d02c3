"""The report's problem list: one line per distinct note, naming how many runs and which."""

from __future__ import annotations

import json

import pytest

from collabmarl.errors import CollabError
from collabmarl.report import html_page
from collabmarl.report.loading import Problem
from collabmarl.report.model import group_problems
from collabmarl.runs import read_marl_eval

ABSENT = "collab_eval.json taken as recorded: no checkpoints"


def _runs(n: int) -> list[str]:
    return [f"sweep/runs/id{i}/run{i}" for i in range(n)]


def test_identical_notes_become_one_line_naming_the_runs():
    runs = _runs(12)
    problems = [
        *(Problem(r, ABSENT, excluded=False) for r in runs),
        Problem("wheel/qmix", "seed 2 missing", excluded=False),
        Problem("sweep/runs/bad", "corrupt marl-eval json", excluded=True),
        Problem("COMBINED/qmix", "left out", excluded=False),
        Problem("COMBINED/vdn", "left out", excluded=False),
    ]
    groups = group_problems(problems, runs=runs)
    assert [(g.reason, len(g.wheres)) for g in groups] == [
        (ABSENT, 12), ("seed 2 missing", 1), ("corrupt marl-eval json", 1), ("left out", 2)
    ]  # fmt: skip
    assert groups[0].label() == "12 runs (run0, run1, run2, ... 9 more)"
    assert groups[0].wheres == tuple(runs)
    assert groups[1].label() == "wheel/qmix"  # one problem: its where in full, as before
    assert groups[2].label() == "sweep/runs/bad" and groups[2].excluded
    assert groups[3].label() == "2 cells (COMBINED/qmix, COMBINED/vdn)"


def test_four_names_are_listed_rather_than_three_and_one_more():
    groups = group_problems([Problem(r, ABSENT, False) for r in _runs(4)], runs=_runs(4))
    assert groups[0].label() == "4 runs (run0, run1, run2, run3)"


def test_the_same_reason_kept_and_excluded_are_two_lines():
    runs = _runs(2)
    groups = group_problems([Problem(runs[0], "x", False), Problem(runs[1], "x", True)], runs=[])
    assert [(g.excluded, g.label()) for g in groups] == [(False, runs[0]), (True, runs[1])]


def test_every_name_in_a_grouped_line_is_escaped_in_html():
    runs = ["a/<script>alert(1)", "a/<img src=x onerror=y>", "a/plain"]
    (group,) = group_problems([Problem(r, "<b>why</b>", excluded=True) for r in runs], runs=[])
    item = html_page._problem_item(group)
    assert "<script" not in item and "<img" not in item and "<b>why" not in item
    assert item == (
        "<li class='excluded'><b>excluded</b> 3 runs (<code>&lt;script&gt;alert(1)</code>, "
        "<code>&lt;img src=x onerror=y&gt;</code>, <code>plain</code>): "
        "&lt;b&gt;why&lt;/b&gt;</li>"
    )


def test_read_marl_eval_finds_the_file_of_a_renamed_run(tmp_path):
    data = {"vmas": {"balance": {"mappo": {"seed_3": {"step_1": {"step_count": 6}}}}}}
    run = tmp_path / "renamed"
    run.mkdir()
    assert read_marl_eval(run) is None
    (run / "old_name.json").write_text(json.dumps(data))
    (run / "collab_eval.json").write_text("{}")
    found = read_marl_eval(run)
    assert found is not None and found.path.name == "old_name.json"
    assert (found.environment, found.task, found.algorithm, found.seed_key) == (
        "vmas", "balance", "mappo", "seed_3"
    )  # fmt: skip
    assert found.entry == {"step_1": {"step_count": 6}}
    (run / "old_name.json").write_text(json.dumps({"vmas": {"balance": {"mappo": {"seed_3": []}}}}))
    with pytest.raises(CollabError, match=r"old_name.json is not one env/task/algorithm/seed_N"):
        read_marl_eval(run)
