"""``collab report`` on marl-eval's own test data gives marl-eval's own numbers.

The fixture (``data/marl_eval/mock_data_test.json``, see the README beside it) holds three
algorithms on three tasks with two runs each, whose ``absolute_metrics`` lists hold eight
episode returns. marl-eval scores a run by the mean of that list and normalises min-max per
task over every value of the task. The matrices below are what marl-eval's
``data_process_pipeline`` and ``create_matrices_for_rliable`` make of the file, as its tests
publish them (``tests/expected_test_data.py``, to 8 decimals): ``mean_norm_return`` per
algorithm, runs (in file order, ``43289`` then ``42``) by tasks, and per evaluation step.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from rliable import metrics as rmetrics

from collabmarl.cli import main
from collabmarl.report.loading import load_results
from collabmarl.stats.normalise import marl_eval_bounds

FIXTURE = Path(__file__).parent / "data" / "marl_eval" / "mock_data_test.json"
RUNS = (43289, 42)
"""The run keys in file order: the rows of marl-eval's matrices."""
TOLERANCE = 1e-8
"""marl-eval publishes its matrices to 8 decimals."""

matrix_1_expected_data = {
    "algo_1": [[0.40277778, 0.51388889, 0.76388889], [0.20833333, 0.33333333, 0.375]],
    "algo_2": [[0.36111111, 0.36111111, 0.43055556], [0.33333333, 0.43055556, 0.43055556]],
    "algo_3": [[0.43055556, 0.40277778, 0.76388889], [0.47222222, 0.58333333, 0.5]],
}
"""``mean_norm_return``: runs x tasks, of the absolute_metrics block."""

sample_efficiency_matrix_expected_data = {
    "algo_1": [
        [[0.27777778, 0.16666667, 0.30555556], [0.19444444, 0.38888889, 0.27777778],
         [0.36111111, 0.91666667, 0.69444444]],
        [[0.13888889, 0.27777778, 0.38888889], [0.5, 0.80555556, 0.61111111],
         [0.08333333, 0.63888889, 0.63888889]],
    ],
    "algo_2": [
        [[0.08333333, 0.38888889, 0.5], [0.38888889, 0.47222222, 0.36111111],
         [0.02777778, 0.36111111, 0.91666667]],
        [[0.55555556, 0.25, 0.52777778], [0.72222222, 0.5, 0.33333333],
         [0.19444444, 0.16666667, 0.66666667]],
    ],
    "algo_3": [
        [[0.05555556, 0.11111111, 0.19444444], [0.69444444, 0.58333333, 0.94444444],
         [0.86111111, 0.41666667, 0.69444444]],
        [[0.72222222, 0.80555556, 0.25], [0.72222222, 0.38888889, 0.41666667],
         [0.66666667, 0.55555556, 0.63888889]],
    ],
}  # fmt: skip
"""``mean_norm_return``: runs x tasks x evaluation steps."""

matrix_1_expected_data_single_task = {
    "algo_1": [[0.40277778], [0.20833333]],
    "algo_2": [[0.36111111], [0.33333333]],
    "algo_3": [[0.43055556], [0.47222222]],
}
sample_efficiency_matrix_expected_data_single_task = {
    "algo_1": [[[0.27777778, 0.16666667, 0.30555556]], [[0.13888889, 0.27777778, 0.38888889]]],
    "algo_2": [[[0.08333333, 0.38888889, 0.5]], [[0.55555556, 0.25, 0.52777778]]],
    "algo_3": [[[0.05555556, 0.11111111, 0.19444444]], [[0.72222222, 0.80555556, 0.25]]],
}
matrix_1_expected_data_single_algorithm = {
    "algo_1": [[0.453125, 0.51388889, 0.76388889], [0.234375, 0.33333333, 0.375]],
}
sample_efficiency_matrix_expected_data_single_algorithm = {
    "algo_1": [
        [[0.3125, 0.1875, 0.34375], [0.19444444, 0.38888889, 0.27777778],
         [0.36111111, 0.91666667, 0.69444444]],
        [[0.15625, 0.3125, 0.4375], [0.5, 0.80555556, 0.61111111],
         [0.08333333, 0.63888889, 0.63888889]],
    ],
}  # fmt: skip

SUBSETS = {
    "full file": (None, None, matrix_1_expected_data, sample_efficiency_matrix_expected_data),
    "task_1 alone": (["task_1"], None, matrix_1_expected_data_single_task,
                     sample_efficiency_matrix_expected_data_single_task),
    "algo_1 alone": (None, ["algo_1"], matrix_1_expected_data_single_algorithm,
                     sample_efficiency_matrix_expected_data_single_algorithm),
}  # fmt: skip
"""marl-eval's three tests of the file: all of it, one task, one algorithm."""


def _subset(tmp_path: Path, tasks: list[str] | None, algorithms: list[str] | None) -> Path:
    """The fixture, or a file of the tasks and algorithms named, as marl-eval's tests cut it."""
    if tasks is None and algorithms is None:
        return FIXTURE
    data = json.loads(FIXTURE.read_text())["env_1"]
    cut = {
        task: {a: runs for a, runs in by_algorithm.items() if algorithms is None or a in algorithms}
        for task, by_algorithm in data.items()
        if tasks is None or task in tasks
    }
    path = tmp_path / "subset.json"
    path.write_text(json.dumps({"env_1": cut}))
    return path


@pytest.mark.parametrize("subset", SUBSETS)
def test_every_score_is_marl_evals_value_by_value(subset, tmp_path):
    tasks, algorithms, final, curves = SUBSETS[subset]
    results = load_results([_subset(tmp_path, tasks, algorithms)], fallback="absolute")
    norm = marl_eval_bounds(results.ranges)
    task_order = sorted(results.tasks)
    runs = results.runs.set_index(["algorithm", "seed", "task"])
    steps = results.curves.set_index(["algorithm", "seed", "task", "frames"])
    frames = sorted(results.curves["frames"].unique())
    assert sorted(final) == results.algorithms and len(frames) == 3
    for algorithm, expected in final.items():
        assert runs.loc[(algorithm, RUNS[0], task_order[0]), "n_episodes"] == 8  # the whole list
        ours = [[norm.apply(t, runs.loc[(algorithm, s, t), "return"]) for t in task_order]
                for s in RUNS]  # fmt: skip
        np.testing.assert_allclose(ours, expected, rtol=0, atol=TOLERANCE)
        ours_curves = [
            [[norm.apply(t, steps.loc[(algorithm, s, t, f), "return"]) for f in frames]
             for t in task_order]
            for s in RUNS
        ]  # fmt: skip
        np.testing.assert_allclose(ours_curves, curves[algorithm], rtol=0, atol=TOLERANCE)


def test_the_report_of_the_file_states_marl_evals_rule_and_gives_its_aggregates(tmp_path):
    out = tmp_path / "report"
    argv = ["report", str(FIXTURE), "--fallback", "absolute", "--out", str(out), "--reps", "50",
            "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    settings = metrics["settings"]
    assert settings["fallback"] == "absolute"
    assert settings["normalisation"]["mode"] == "marl-eval"
    assert "every episode" in settings["normalisation"]["source"]
    assert settings["normalisation"]["bounds"] == {t: [0.0, 9.0] for t in metrics["tasks"]}
    page = (out / "index.html").read_text()
    assert "the mean of its <code>absolute_metrics</code> returns" in page
    scores = {(r["algorithm"], r["seed"], r["task"]): r["score"] for r in metrics["runs"]}
    assert all(r["n_episodes"] == 8 for r in metrics["runs"])
    tasks = metrics["tasks"]
    fs = {"median": rmetrics.aggregate_median, "iqm": rmetrics.aggregate_iqm,
          "mean": rmetrics.aggregate_mean,
          "optimality_gap": rmetrics.aggregate_optimality_gap}  # fmt: skip
    for algorithm, expected in matrix_1_expected_data.items():
        ours = [[scores[(algorithm, s, t)] for t in tasks] for s in RUNS]
        np.testing.assert_allclose(ours, expected, rtol=0, atol=TOLERANCE)
        cell = metrics["metrics"]["COMBINED"][algorithm]
        for name, f in fs.items():  # all twelve aggregates over the tasks
            assert cell[name]["point"] == pytest.approx(f(np.array(expected)), abs=TOLERANCE)
        curve = metrics["sample_efficiency"]["COMBINED"][algorithm]
        tensor = np.array(sample_efficiency_matrix_expected_data[algorithm])
        iqm = [rmetrics.aggregate_iqm(tensor[:, :, k]) for k in range(tensor.shape[2])]
        np.testing.assert_allclose(curve["iqm"], iqm, rtol=0, atol=TOLERANCE)
    assert metrics["metrics"]["COMBINED"]["algo_1"]["iqm"]["point"] == pytest.approx(0.40625)
