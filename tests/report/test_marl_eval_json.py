"""collab report on plain marl-eval json files, as Mava or marl-eval write them: no run folder,
several runs per file, ``run_N`` or ``seed_N`` keys, and variants named by prefix or by
``--pair``."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from collabmarl.cli import main
from collabmarl.errors import CollabError
from collabmarl.report.cli import parse_pairs
from collabmarl.report.loading import load_results


def _seed(steps: list[list[float]], best: float) -> dict:
    entry: dict = {
        f"step_{k}": {"step_count": 1000 * (k + 1), "return": r, "win_rate": [0.5]}
        for k, r in enumerate(steps)
    }
    entry["absolute_metrics"] = {"return": [best], "win_rate": [0.5]}
    return entry


def _returns(algorithm: str, task: str, seed: int) -> list[list[float]]:
    """Three evaluation steps of four episodes, different for every run."""
    rng = np.random.default_rng([len(algorithm), len(task), seed])
    return [(rng.random(4) + k).round(3).tolist() for k in range(3)]


@pytest.fixture
def mava(tmp_path) -> Path:
    """Two files in nested folders: Mava-style names (no prefix) and run_N keys; ``ours`` is
    the labeled variant of ``ff_ippo``; ``ours`` lacks run_2 on ``tiny``."""
    folder = tmp_path / "mava_results"
    data: dict = {"lbf": {}}
    for task in ("tiny", "small"):
        data["lbf"][task] = {
            algorithm: {
                f"run_{s}": _seed(_returns(algorithm, task, s), best=10.0 + s)
                for s in range(3)
                if not (algorithm == "ours" and task == "tiny" and s == 2)
            }
            for algorithm in ("ff_ippo", "ours")
        }
    first = {"lbf": {"tiny": data["lbf"]["tiny"]}}
    second = {"lbf": {"small": data["lbf"]["small"]}}
    (folder / "a").mkdir(parents=True)
    (folder / "b" / "deeper").mkdir(parents=True)
    (folder / "a" / "tiny.json").write_text(json.dumps(first))
    (folder / "b" / "deeper" / "small.json").write_text(json.dumps(second))
    return folder


def test_every_run_of_every_file_is_read_with_its_steps_and_scores(mava):
    results = load_results([mava], pairs={"ours": "ff_ippo"})
    runs = results.runs
    assert len(runs) == 11  # 2 tasks x 2 algorithms x 3 seeds, less one
    assert sorted(runs["algorithm"].unique()) == ["ff_ippo", "ours-ff_ippo"]
    assert set(runs["variant"]) == {"", "ours"} and set(runs["base"]) == {"ff_ippo"}
    row = runs[(runs["task"] == "small") & (runs["algorithm"] == "ours-ff_ippo")]
    row = row[row["seed"] == 1].iloc[0]
    last = _returns("ours", "small", 1)[-1]
    assert row["return"] == pytest.approx(np.mean(last))  # fallback last: the last step
    assert row["return_source"] == "last_eval" and row["n_episodes"] == 4
    assert row["absolute_return"] == 11.0 and row["frames"] == 3000
    assert np.isnan(row["collection_time"])
    curve = results.curves[results.curves["run"] == row["run"]]
    assert curve["frames"].tolist() == [1000, 2000, 3000]
    expected = [np.mean(r) for r in _returns("ours", "small", 1)]
    assert curve["return"].tolist() == pytest.approx(expected)
    missing = [p for p in results.problems if p.where == "tiny/ours-ff_ippo"]
    assert len(missing) == 1 and "seed 2 missing" in missing[0].reason
    notes = [p for p in results.problems if "without a run folder" in p.reason]
    assert sorted(Path(p.where).name for p in notes) == ["small.json", "tiny.json"]


def test_absolute_fallback_takes_absolute_metrics(mava):
    runs = load_results([mava / "a" / "tiny.json"], fallback="absolute").runs
    assert set(runs["task"]) == {"tiny"} and len(runs) == 5
    assert sorted(runs["return"].tolist()) == [10.0, 10.0, 11.0, 11.0, 12.0]
    assert set(runs["return_source"]) == {"absolute_metrics"}


def test_prefixed_names_need_no_pair(tmp_path):
    data = {"vmas": {"balance": {a: {"seed_0": _seed(_returns(a, "b", 0), 1.0)}
                                 for a in ("mappo", "c-mappo")}}}  # fmt: skip
    (tmp_path / "benchmarl.json").write_text(json.dumps(data))
    runs = load_results([tmp_path]).runs
    c = runs[runs["algorithm"] == "c-mappo"].iloc[0]
    assert (c["base"], c["variant"], bool(c["label"])) == ("mappo", "c", True)


def test_report_compares_a_paired_variant_with_its_base(mava, tmp_path, capsys):
    out = tmp_path / "report"
    argv = ["report", str(mava), "--out", str(out), "--reps", "20", "--no-progress",
            "--pair", "ours=ff_ippo"]  # fmt: skip
    assert main(argv) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["probability_of_improvement"]["COMBINED"]) == {"ours-ff_ippo > ff_ippo"}
    assert metrics["settings"]["pairs"] == {"ours": "ff_ippo"}
    assert (out / "index.html").is_file()


def test_a_damaged_file_is_listed_and_the_others_are_used(mava):
    (mava / "broken.json").write_text('{"lbf": {"tiny": [1, 2]}}')
    (mava / "cut.json").write_text('{"lbf": {"ti')
    results = load_results([mava], pairs={"ours": "ff_ippo"})
    assert len(results.runs) == 11
    reasons = {Path(p.where).name: p.reason for p in results.problems if p.excluded}
    assert "a task (lbf/tiny) is a list, not a mapping" in reasons["broken.json"]
    assert "corrupt marl-eval json cut.json" in reasons["cut.json"]


@pytest.mark.parametrize(
    ("pairs", "match"),
    [
        ({"ours": "nobody"}, r"no run of algorithm 'nobody'; the runs have: ff_ippo, ours"),
        ({"absent": "ff_ippo"}, r"no run of algorithm 'absent'"),
        ({"ours": "ours"}, r"BASE must be a plain algorithm"),
        ({"ours": "c-ff_ippo"}, r"BASE must be a plain algorithm \(no '-'"),
        ({"ours": ""}, r"BASE must be an algorithm name"),
    ],
)
def test_bad_pairs_name_the_value(mava, pairs, match):
    with pytest.raises(CollabError, match=match):
        load_results([mava], pairs=pairs)


@pytest.mark.parametrize(
    ("values", "match"),
    [(["ours"], r"must be C=BASE"), (["=mappo"], r"must be C=BASE"),
     (["a=mappo", "a=qmix"], r"a is paired twice")],
)  # fmt: skip
def test_bad_pair_options_name_the_value(values, match):
    with pytest.raises(CollabError, match=match):
        parse_pairs(values)


def test_a_folder_with_neither_runs_nor_json_is_refused(tmp_path):
    with pytest.raises(CollabError, match="no marl-eval json under"):
        load_results([tmp_path])


def _marl_eval_shape(seeds: list[str]) -> dict:
    """A file shaped as marl-eval's own test data (``tests/mock_data_test.json``): run keys
    that are bare integers, upper-case step keys and ``ABSOLUTE_METRICS`` without a
    ``step_count``."""
    data: dict = {"env_1": {"task_1": {}}}
    for algorithm in ("algo_1", "c-algo_1"):
        runs = {}
        for key in seeds:
            returns = _returns(algorithm, "task_1", len(key) * 7 + int(key[-1], 36))
            entry = {
                f"STEP_{k + 1}": {"step_count": 10006 * (k + 1), "return": r, "win_rate": [0.8]}
                for k, r in enumerate(returns)
            }
            entry["ABSOLUTE_METRICS"] = {"return": [max(returns[-1])], "win_rate": [0.2]}
            runs[key] = entry
        data["env_1"]["task_1"][algorithm] = runs
    return data


def test_marl_evals_own_file_shape_is_read_and_its_iqm_equals_rliables(tmp_path):
    from rliable import library as rly
    from rliable import metrics as rmetrics

    from collabmarl.stats.metrics import key_seed

    data = _marl_eval_shape(["43289", "42", "7"])
    (tmp_path / "mock.json").write_text(json.dumps(data))
    out = tmp_path / "report"
    argv = ["report", str(tmp_path / "mock.json"), "--out", str(out), "--reps", "50",
            "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    runs = {(r["algorithm"], r["seed"]): r for r in metrics["runs"]}
    assert sorted({seed for _, seed in runs}) == [7, 42, 43289]
    raw = data["env_1"]["task_1"]
    last = {(a, int(k)): np.mean(raw[a][k]["STEP_3"]["return"]) for a in raw for k in raw[a]}
    for key, value in last.items():
        assert runs[key]["return"] == pytest.approx(value) and runs[key]["frames"] == 30018
    # the default normalisation, marl-eval's: over every episode of every block of the task
    every = [r for a in raw for k in raw[a] for s in raw[a][k].values() for r in s["return"]]
    low, high = min(every), max(every)
    assert metrics["settings"]["normalisation"]["bounds"] == {"task_1": [low, high]}
    order = (43289, 42, 7)  # the file's order, which the report keeps
    scores = np.array([(last[("c-algo_1", s)] - low) / (high - low) for s in order])
    fs = (rmetrics.aggregate_median, rmetrics.aggregate_iqm, rmetrics.aggregate_mean,
          rmetrics.aggregate_optimality_gap)  # fmt: skip
    np.random.seed(key_seed(0, "c-algo_1"))  # noqa: NPY002  rliable 1.2 draws from it
    point, ci = rly.get_interval_estimates(
        {"c": scores[:, None]}, lambda x: np.array([f(x) for f in fs]), reps=50
    )
    iqm = metrics["metrics"]["task_1"]["c-algo_1"]["iqm"]
    assert iqm["point"] == pytest.approx(point["c"][1])
    assert [iqm["ci_low"], iqm["ci_high"]] == pytest.approx(ci["c"][:, 1].tolist())


def test_named_run_keys_are_one_seed_each_across_algorithms(tmp_path):
    (tmp_path / "named.json").write_text(json.dumps(_marl_eval_shape(["beta", "alpha", "3"])))
    results = load_results([tmp_path / "named.json"])
    runs = results.runs
    assert sorted(runs["seed"].unique().tolist()) == [3, 4, 5]  # alpha 4, beta 5: after 3
    for algorithm in ("algo_1", "c-algo_1"):
        keyed = runs[runs["algorithm"] == algorithm].set_index("seed")["run"]
        assert keyed[4].endswith("/alpha") and keyed[5].endswith("/beta")
    (note,) = [p for p in results.problems if p.where == "marl-eval run keys"]
    assert "2 run key(s) are names" in note.reason and "'alpha'=4" in note.reason
    assert set(results.curves["seed"]) == {3, 4, 5}


def test_a_file_whose_runs_are_all_refused_says_why_once_per_reason(tmp_path, capsys):
    data = _marl_eval_shape([str(s) for s in range(19)])
    for runs in data["env_1"]["task_1"].values():
        for entry in runs.values():
            for step in entry.values():
                step["return"] = ["x"]
    (tmp_path / "bad.json").write_text(json.dumps(data))
    assert main(["report", str(tmp_path / "bad.json"), "--out", str(tmp_path / "r")]) == 2
    message = capsys.readouterr().err
    assert message.count("must be a list of finite numbers") == 1
    assert "38 runs (" in message and "... 35 more" in message
    assert len(message) < 1000 and len(message.splitlines()) <= 12


def _one_run(absolute: object, last: object = None) -> dict:
    """A marl-eval file of one run whose absolute block and last step (``[1.0, 2.0]`` when
    None) hold these returns."""
    entry = {"step_1": {"step_count": 100, "return": [0.0, 4.0]},
             "step_2": {"step_count": 200, "return": [1.0, 2.0] if last is None else last},
             "absolute_metrics": {"return": absolute}}  # fmt: skip
    return {"env": {"task": {"algo": {"seed_0": entry}}}}


def test_absolute_scores_a_run_by_the_mean_of_the_whole_list(tmp_path):
    (tmp_path / "one.json").write_text(json.dumps(_one_run([5.0, 8.0, 4.0, 1.0])))
    results = load_results([tmp_path / "one.json"], fallback="absolute")
    row = results.runs.iloc[0]
    assert row["return"] == row["absolute_return"] == 4.5 and row["n_episodes"] == 4
    assert results.ranges[["low", "high"]].values.tolist() == [[0.0, 8.0]]


@pytest.mark.parametrize(
    ("absolute", "score"),
    [([True, False, True, True], 0.75),  # a win flag per episode
     ([[1.0, 3.0], [5.0, 7.0]], 4.0),  # a list per episode of one per agent, as np.mean reads it
     ([1, 2], 1.5)],
)  # fmt: skip
def test_lists_that_marl_eval_averages_are_averaged(tmp_path, absolute, score):
    (tmp_path / "one.json").write_text(json.dumps(_one_run(absolute)))
    row = load_results([tmp_path / "one.json"], fallback="absolute").runs.iloc[0]
    assert row["return"] == pytest.approx(score) and row["n_episodes"] == len(absolute)


@pytest.mark.parametrize(
    ("returns", "why"),
    [([[1.0, 2.0], [3.0]], r"is ragged \(its lists are not all of one length\)"),
     ([[1.0], 2.0], r"is ragged \(it holds both lists and single values\)"),
     (["1.0", 2.0], r"holds str, not numbers"),
     ([None], r"holds NoneType, not numbers"),
     ([{"a": 1}], r"holds dict, not numbers"),
     ([[]], r"holds no value"),
     ([[[[[1.0]]]]], r"is nested deeper than 4 lists"),
     ([10**400], r"holds a number too large for a float"),
     ([1e308, 1e308], r"holds a value that is not finite, or a sum that is not"),
     ("abc", r"is a str, not a list")],
)  # fmt: skip
def test_a_list_that_cannot_be_averaged_refuses_the_run_naming_it_and_the_metric(
    tmp_path, returns, why
):
    (tmp_path / "one.json").write_text(json.dumps(_one_run(returns)))
    results = load_results([tmp_path / "one.json"], fallback="absolute")
    assert results.runs.empty
    (problem,) = [p for p in results.problems if p.excluded]
    assert problem.where.endswith("one.json:env/task/algo/seed_0")
    assert "'absolute_metrics' has return=" in problem.reason
    assert re.search(why, problem.reason) and "must be a list of finite numbers" in problem.reason
    # scored by its last step, the run is kept, and the damaged block is a note
    kept = load_results([tmp_path / "one.json"], fallback="last")
    assert len(kept.runs) == 1 and kept.runs.iloc[0]["absolute_return"] is None
    assert any(re.search(why, p.reason) and "left out (absolute_return)" in p.reason
               for p in kept.problems)  # fmt: skip
    # the same list in an evaluation step refuses the run whatever the fallback
    (tmp_path / "one.json").write_text(json.dumps(_one_run([1.0], last=returns)))
    results = load_results([tmp_path / "one.json"], fallback="last")
    (problem,) = [p for p in results.problems if p.excluded]
    assert "'step_2' has return=" in problem.reason and re.search(why, problem.reason)
