"""Scores against budget: a grid keeps and evaluates checkpoints at listed frames, ``collab
report --budget`` draws the aggregates and P(C-X > X) at each, and ``--redraw`` draws the same
report again from what its metrics.json records."""

from __future__ import annotations

import filecmp
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from collabmarl.cli import main
from collabmarl.errors import CollabError
from collabmarl.report.loading import load_results, relative_name, scores_at
from collabmarl.runs import EVAL_FILE, evaluated_returns, find_runs
from collabmarl.sweep.executors import LocalExecutor
from collabmarl.sweep.grid import GridSpec
from collabmarl.sweep.runner import run_sweep

pytestmark = pytest.mark.timeout(600)


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("budget") / "sweep"
    grid = GridSpec(
        tasks=["vmas/balance"], algorithms=["mappo"], seeds=[0],
        variants=["none", "c", {"coalition": "c", "encoding": "onehot", "name": "c1h-{algorithm}"}],
        experiment="smoke", overrides=["experiment.max_n_iters=3"], checkpoint_interval=200,
        keep_checkpoints=[200, 400], evaluate_episodes=2,
    )  # fmt: skip
    assert run_sweep(grid, folder, LocalExecutor(), progress=False).counts()["done"] == 3
    return folder


def _report(args: list[str], capsys) -> str:
    assert main(["report", *args, "--reps", "30", "--no-progress"]) == 0
    return capsys.readouterr().out


def test_each_budget_is_scored_from_the_evaluation_of_the_checkpoint_there(sweep, tmp_path, capsys):
    out = tmp_path / "report"
    printed = _report([str(sweep), "--out", str(out), "--budget", "200,400", "--budget", "600"],
                      capsys)  # fmt: skip
    metrics = json.loads((out / "metrics.json").read_text())
    assert sorted(metrics["budgets"], key=int) == ["200", "400", "600"]
    for run in find_runs(sweep):
        evaluation = json.loads((run / EVAL_FILE).read_text())
        for frames in ("200", "400"):
            row = next(r for r in metrics["runs"] if r["run"] == relative_name(run, out))
            cell = metrics["budgets"][frames]["metrics"]["balance"][row["algorithm"]]
            assert cell["n_runs"] == 1
        assert evaluation["frames"] == 600 and set(evaluation["checkpoints"]) == {"200", "400"}
    # At 600 frames every run's final evaluation is its score, as in the main report.
    final = metrics["budgets"]["600"]["metrics"]["balance"]["c-mappo"]["mean_return"]["point"]
    main_report = metrics["metrics"]["balance"]["c-mappo"]["mean_return"]["point"]
    assert final == pytest.approx(main_report)
    # At 200 frames the mean return is that of the 200-frame evaluations.
    returns = [
        np.mean(json.loads((r / EVAL_FILE).read_text())["checkpoints"]["200"]["returns"])
        for r in find_runs(sweep)
        if "c-mappo" in r.name
    ]
    at_200 = metrics["budgets"]["200"]["metrics"]["balance"]["c-mappo"]["mean_return"]["point"]
    assert at_200 == pytest.approx(np.mean(returns))
    assert "c-mappo > mappo" in metrics["budgets"]["400"]["probability_of_improvement"]["balance"]
    # One seed a side: the IQM difference is the difference of the two runs' scores there.
    at_400 = metrics["budgets"]["400"]
    cells = at_400["metrics"]["balance"]
    difference = at_400["iqm_difference"]["balance"]["c-mappo > mappo"]
    expected = cells["c-mappo"]["iqm"]["point"] - cells["mappo"]["iqm"]["point"]
    assert difference["point"] == pytest.approx(expected)
    assert difference["ci_low"] == difference["ci_high"] == pytest.approx(expected)
    table = (out / "tables" / "budget_iqm_difference.md").read_text()
    assert table.startswith("*IQM(variant) - IQM(baseline) of normalised final score at each")
    assert f"{expected:.2f}" in table
    assert ", IQM difference " in printed
    assert (out / "figures" / "probability_of_improvement_by_budget.png").is_file()
    assert (out / "tables" / "budget_improvement.md").read_text().count("frames") >= 3
    assert "at each budget (3), over all tasks:" in printed
    assert (
        "Probability of improvement of each variant on its baseline, at each budget"
        in (out / "index.html").read_text()
    )


def test_evaluated_returns_are_the_evaluations_the_report_scores_each_budget_by(sweep, tmp_path):
    results = load_results([sweep])
    for frames in (200, 400, 600):
        scored, _ = scores_at(results.runs, frames)
        for row in scored.to_dict(orient="records"):
            returns = evaluated_returns(row["run"])[frames]
            assert row["return"] == pytest.approx(np.mean(returns))
            assert row["n_episodes"] == len(returns) == 2
    damaged = tmp_path / "run"
    damaged.mkdir()
    (damaged / EVAL_FILE).write_text('{"frames": 600, "returns": [1.0], "checkpoints": [3]}')
    with pytest.raises(CollabError, match="not an evaluation that collab evaluate wrote"):
        evaluated_returns(damaged)


def test_a_run_without_a_score_at_a_budget_is_named_not_dropped(sweep, tmp_path, capsys):
    copy = tmp_path / "sweep"
    shutil.copytree(sweep, copy)
    run = find_runs(copy)[0]
    data = json.loads((run / EVAL_FILE).read_text())
    del data["checkpoints"]["400"]
    (run / EVAL_FILE).write_text(json.dumps(data))
    out = tmp_path / "report"
    _report([str(copy), "--out", str(out), "--budget", "400"], capsys)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["budgets"]["400"]["n_runs"] == 2
    (problem,) = [p for p in metrics["problems"] if "no score at 400 frames" in p["reason"]]
    assert problem["where"] == relative_name(run, out) and problem["excluded"]
    assert f"collab evaluate {run.name} --frames 400" in problem["reason"]
    # A budget past what a run was trained to is named as such, with nothing to evaluate.
    _report([str(copy), "--out", str(out), "--budget", "1200"], capsys)
    metrics = json.loads((out / "metrics.json").read_text())
    reasons = {p["reason"] for p in metrics["problems"] if "1200 frames" in p["reason"]}
    assert reasons == {"no score at 1200 frames: the run was trained to 600 frames, short of "
                       "this budget"}  # fmt: skip


def test_a_run_stopped_short_of_its_frames_is_scored_at_the_budgets_it_reached(
    sweep, tmp_path, capsys
):
    """A run that diverged, or is still training, has no final score, so the report leaves it
    out of its final tables; at the budgets it reached it has one, and is counted."""
    copy = tmp_path / "sweep"
    shutil.copytree(sweep, copy)
    (run,) = [r for r in find_runs(copy) if r.name.startswith("c1h-mappo")]
    config = run / "collab_config.yaml"
    asked = config.read_text().replace("max_n_iters: 3", "max_n_iters: 6")
    assert asked != config.read_text()
    config.write_text(asked)  # now it asks for 1200 frames and stopped at 600
    out = tmp_path / "report"
    # --versus may name an algorithm whose runs only the budgets hold
    _report([str(copy), "--out", str(out), "--budget", "200,400,1200",
             "--versus", "c1h-mappo:c-mappo"], capsys)  # fmt: skip
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["algorithms"] == ["mappo", "c-mappo"]  # its final score is left out
    assert "c1h-mappo > c-mappo" in metrics["budgets"]["400"]["iqm_difference"]["balance"]
    name = relative_name(run, out)  # as the report names it
    (problem,) = [p for p in metrics["problems"] if p["where"] == name and "partial" in
                  p["reason"]]  # fmt: skip
    assert problem["excluded"] and problem["reason"].endswith(
        "; it is scored at each --budget it reached"
    )
    returns = json.loads((run / EVAL_FILE).read_text())["checkpoints"]["200"]["returns"]
    cell = metrics["budgets"]["200"]["metrics"]["balance"]["c1h-mappo"]
    assert cell["n_runs"] == 1 and cell["mean_return"]["point"] == pytest.approx(np.mean(returns))
    assert "c1h-mappo > mappo" in metrics["budgets"]["400"]["probability_of_improvement"]["balance"]
    assert "c1h-mappo" not in metrics["budgets"]["1200"]["metrics"].get("balance", {})
    (short,) = [p["reason"] for p in metrics["problems"]
                if p["where"] == name and p["reason"].startswith("no score at")]  # fmt: skip
    assert (
        short == "no score at 1200 frames: the run was trained to 600 frames, short of this budget"
    )
    # its IQM at each budget, with the one run it rests on; none at 1200
    (row,) = [line for line in (out / "tables" / "budget_iqm.md").read_text().splitlines()
              if line.startswith("| balance | c1h-mappo |")]  # fmt: skip
    at_200, at_400, at_1200 = row.strip(" |").split(" | ")[2:]
    iqm = cell["iqm"]
    assert at_200 == f"{iqm['point']:.2f} [{iqm['ci_low']:.2f}, {iqm['ci_high']:.2f}] (1)"
    assert at_400.endswith(" (1)") and at_1200 == "–"


def test_versus_compares_two_variants_at_each_budget(sweep, tmp_path, capsys):
    out = tmp_path / "report"
    printed = _report([str(sweep), "--out", str(out), "--budget", "200,400",
                       "--versus", "c1h-mappo:c-mappo"], capsys)  # fmt: skip
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["settings"]["versus"] == [["c1h-mappo", "c-mappo"]]
    key = "c1h-mappo > c-mappo"
    for frames in ("200", "400"):
        found = metrics["budgets"][frames]
        cells = found["metrics"]["balance"]
        one, raw = (cells[a]["iqm"]["point"] for a in ("c1h-mappo", "c-mappo"))
        # One seed a side: P is 1, 0 or 1/2 as one score beats, loses to or ties the other,
        # and the IQM difference is the difference of the two scores.
        expected = 1.0 if one > raw else 0.0 if one < raw else 0.5
        assert found["probability_of_improvement"]["balance"][key]["point"] == expected
        assert found["iqm_difference"]["balance"][key]["point"] == pytest.approx(one - raw)
        assert key in found["probability_of_improvement"]["COMBINED"]
        # beside each variant against its baseline, not in place of them
        assert {"c-mappo > mappo", "c1h-mappo > mappo"} <= set(
            found["probability_of_improvement"]["balance"]
        )
    assert f"P({key}) = " in printed
    assert f"| {key} |" in (out / "tables" / "budget_improvement.md").read_text()
    assert "Also compared</b> (<code>--versus</code>)" in (out / "index.html").read_text()


@pytest.mark.parametrize(
    ("versus", "match"),
    [
        ("c1h-mappo", "must be A:B"),
        ("c1h-mappo:ippo", "no run of algorithm 'ippo'; the runs have: mappo, c-mappo"),
        ("c-mappo:c-mappo", "compares an algorithm with itself"),
        ("mappo:c-mappo", "compares each labeled variant with its baseline anyway"),
    ],
)
def test_a_bad_versus_pair_is_refused_by_name(versus, match, sweep, tmp_path, capsys):
    out = tmp_path / "report"
    args = ["report", str(sweep), "--out", str(out), "--versus", versus, "--no-progress"]
    assert main(args) == 2
    assert match in capsys.readouterr().err
    assert not out.exists()


def test_redraw_draws_the_same_report_from_its_metrics_alone(sweep, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    shutil.copytree(sweep, "sweep")
    first = _report(["sweep", "--out", "study/report", "--budget", "200,400",
                     "--versus", "c1h-mappo:c-mappo"], capsys)  # fmt: skip
    shutil.copytree("study/report", "kept")
    shutil.rmtree("study/report/figures")
    assert main(["report", "--redraw", "study/report", "--no-progress"]) == 0
    again = capsys.readouterr().out
    assert again.splitlines() == first.splitlines()
    compared = filecmp.dircmp("kept", "study/report")
    assert not compared.diff_files and not compared.left_only and not compared.right_only
    for sub in ("figures", "tables"):
        folder = filecmp.dircmp(f"kept/{sub}", f"study/report/{sub}")
        assert not folder.diff_files and not folder.left_only and not folder.right_only, sub
    recorded = json.loads(Path("study/report/metrics.json").read_text())["arguments"]
    assert recorded["folders"] == ["../../sweep"] and recorded["budgets"] == [200, 400]
    assert recorded["versus"] == [["c1h-mappo", "c-mappo"]]


def test_redraw_refuses_a_folder_without_recorded_arguments(tmp_path, capsys):
    (tmp_path / "metrics.json").write_text("{}")
    assert main(["report", "--redraw", str(tmp_path)]) == 2
    assert "does not record the arguments that drew it" in capsys.readouterr().err
    assert main(["report", "--redraw", str(tmp_path), "--reps", "5"]) == 2
    assert "takes no folders and no option" in capsys.readouterr().err
