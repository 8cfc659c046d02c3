"""collab report on plain marl-eval json files, as Mava or marl-eval write them: no run folder,
several runs per file, ``run_N`` or ``seed_N`` keys, and variants named by prefix or by
``--pair``."""

from __future__ import annotations

import json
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
