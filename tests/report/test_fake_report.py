"""Full reports over generated BenchMARL-format run folders: numbers, files, damage, CLI."""

# rliable 1.2 draws from the legacy global generator, so these tests seed it directly.
# ruff: noqa: NPY002
from __future__ import annotations

import json
import shutil
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from rliable import library as rly
from rliable import metrics as rmetrics

from collabmarl.cli import main
from collabmarl.errors import CollabError
from collabmarl.report import figures
from collabmarl.report.loading import load_results, relative_name
from collabmarl.report.pipeline import _jsonable, compute, make_report
from collabmarl.stats.bootstrap import headline_gain
from collabmarl.stats.metrics import key_seed
from collabmarl.stats.normalise import minmax_bounds

REPS = 100
TASKS = ("balance", "discovery", "wheel")
ALGORITHMS = ("mappo", "c-mappo", "a-mappo", "ca-mappo", "qmix")
SEEDS = (0, 1, 2)
FIGURES = ("fig4_sample_efficiency", "fig6_iteration_time", "performance_profile",
           "probability_of_improvement")  # fmt: skip


@pytest.fixture(scope="module")
def report(fake_root, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    return make_report([fake_root], out, reps=REPS, seed=3, progress=False)


def _raw(fake_root: Path) -> dict[tuple[str, str, int], list[dict]]:
    """Steps of each fake run, read straight from the json files (independent of loading)."""
    found = {}
    for path in fake_root.rglob("*.json"):
        ((_, tasks),) = json.loads(path.read_text()).items()
        ((task, algs),) = tasks.items()
        ((alg, seeds),) = algs.items()
        ((seed, data),) = seeds.items()
        steps = sorted((v for k, v in data.items() if k.startswith("step_")),
                       key=lambda s: s["step_count"])  # fmt: skip
        found[(task, alg, int(seed[5:]))] = steps
    return found


def test_tidy_table_has_every_run_and_its_timers(fake_root, fakes):
    assert (TASKS, ALGORITHMS, SEEDS) == (fakes.TASKS, fakes.ALGORITHMS, fakes.SEEDS)
    results = load_results([fake_root])
    assert results.problems == []
    assert len(results.runs) == len(TASKS) * len(ALGORITHMS) * len(SEEDS)
    assert set(results.runs["algorithm"]) == set(ALGORITHMS)
    assert results.runs["return_source"].eq("last_eval").all()
    row = results.runs.query("task == 'wheel' and algorithm == 'ca-mappo' and seed == 1").iloc[0]
    assert (row["base"], row["variant"], row["label"], row["aggregate"]) == (
        "mappo", "ca", True, True
    )  # fmt: skip
    steps = _raw(fake_root)[("wheel", "ca-mappo", 1)]
    assert row["return"] == pytest.approx(np.mean(steps[-1]["return"]))
    assert row["frames"] == steps[-1]["step_count"]
    assert row["absolute_return"] == pytest.approx(max(max(s["return"]) for s in steps))
    run = Path(row["run"])
    iteration = np.loadtxt(run / run.name / "scalars" / "timers_iteration_time.csv", delimiter=",")
    assert row["iteration_time"] == pytest.approx(iteration[:, 1].mean())
    assert len(results.curves) == len(results.runs) * 5


def test_report_numbers_equal_rliable_on_the_same_scores(report, fake_root):
    raw = _raw(fake_root)
    m = report.metrics
    for task in TASKS:
        # marl-eval's min-max, the default: over every episode of the task (the absolute block
        # holds the best of them)
        values = [r for (t, _, _), steps in raw.items() if t == task for s in steps
                  for r in s["return"]]  # fmt: skip
        low, high = min(values), max(values)
        assert m["settings"]["normalisation"]["bounds"][task] == pytest.approx([low, high])
        scores = np.array([(np.mean(raw[(task, "c-mappo", s)][-1]["return"]) - low) / (high - low)
                           for s in SEEDS])[:, None]  # fmt: skip

        def func(x):
            fs = (rmetrics.aggregate_median, rmetrics.aggregate_iqm, rmetrics.aggregate_mean,
                  rmetrics.aggregate_optimality_gap)  # fmt: skip
            return np.array([f(x) for f in fs])

        np.random.seed(key_seed(3, "c-mappo"))
        point, ci = rly.get_interval_estimates({"c-mappo": scores}, func, reps=REPS)
        cell = m["metrics"][task]["c-mappo"]
        for i, name in enumerate(("median", "iqm", "mean", "optimality_gap")):
            assert cell[name]["point"] == pytest.approx(point["c-mappo"][i])
            assert cell[name]["ci_low"] == pytest.approx(ci["c-mappo"][0, i])
            assert cell[name]["ci_high"] == pytest.approx(ci["c-mappo"][1, i])
        assert cell["n_runs"] == 3 and cell["seeds"] == list(SEEDS)
        profile = m["performance_profiles"][task]["c-mappo"]
        taus = np.array(profile["tau"])
        np.random.seed(key_seed(3, "c-mappo"))
        fraction, cis = rly.create_performance_profile({"c-mappo": scores}, taus, reps=REPS)
        np.testing.assert_allclose(profile["fraction"], fraction["c-mappo"])
        np.testing.assert_allclose(profile["ci_low"], cis["c-mappo"][0])
        np.testing.assert_allclose(profile["ci_high"], cis["c-mappo"][1])
    assert set(m["performance_profiles"]) == {*TASKS, "COMBINED"}
    combined = m["metrics"]["COMBINED"]["mappo"]
    assert combined["n_runs"] == len(SEEDS) * len(TASKS)
    assert 0 <= combined["iqm"]["ci_low"] <= combined["iqm"]["point"] <= combined["iqm"]["ci_high"]


def test_report_writes_every_table_figure_and_page(report):
    out = report.out
    rows = [
        [cell.strip() for cell in line.strip("|").split("|")]
        for line in (out / "tables" / "table1.md").read_text().splitlines()
        if line.startswith("|")
    ]
    assert rows[0] == ["Metric", "Algorithm", *TASKS, "COMBINED"]
    assert len(rows) == 2 + 4 * len(ALGORITHMS)  # header, rule, S1-S4 per algorithm
    assert [r[1] for r in rows[2 : 2 + len(ALGORITHMS)]] == list(ALGORITHMS)
    table2 = (out / "tables" / "table2.md").read_text().splitlines()
    assert sum(line.startswith("| ") for line in table2) == 2 + len(ALGORITHMS)  # with header, rule
    for name in ("table1", "table2"):
        tex = (out / "tables" / f"{name}.tex").read_text()
        assert r"\textbf{" in tex and r"\underline{" in tex and r"\begin{tabular}" in tex
    for name in FIGURES:
        image = plt.imread(out / "figures" / f"{name}.png")
        assert image.shape[0] > 200 and image.shape[1] > 200 and image.std() > 0.05
        assert (out / "figures" / f"{name}.pdf").read_bytes()[:5] == b"%PDF-"
    page = (out / "index.html").read_text()
    assert page.count("data:image/png;base64,") == len(FIGURES)
    assert "Label history" not in page and "label history" not in report.summary
    assert not report.results.labels and not list((out / "figures").glob("label_history*"))
    assert "marl-eval (per task over every episode" in page and "3 runs (seeds 0,1,2)" in page
    assert "<script" not in page and "src='http" not in page
    data = json.loads((out / "metrics.json").read_text())
    assert data["metrics"]["balance"]["ca-mappo"]["iteration_time"]["point"] > 0
    assert "probability_of_improvement_vs_mappo" in data["metrics"]["COMBINED"]["c-mappo"]
    assert set(data["probability_of_improvement"]["COMBINED"]) == {
        "c-mappo > mappo", "a-mappo > mappo", "ca-mappo > mappo"
    }  # fmt: skip
    assert len(data["sample_efficiency"]["COMBINED"]["mappo"]["frames"]) == 5
    assert list(data)[-3:] == ["runs", "problems", "arguments"]  # no label_history here


def test_headline_gain_compares_the_c_variants_with_the_baselines_only(report, fake_root):
    raw = _raw(fake_root)
    found = report.metrics["headline_gain"]
    assert found["treated"] == ["c-mappo"] and found["baselines"] == ["mappo", "qmix"]
    returns = {t: {a: [np.mean(raw[(t, a, s)][-1]["return"]) for s in SEEDS]
                   for a in ("c-mappo", "mappo", "qmix")} for t in TASKS}  # fmt: skip
    gain = headline_gain(returns, ["c-mappo"], ["mappo", "qmix"], relative=True, reps=REPS, seed=3)
    assert found["relative_return"]["overall"] == pytest.approx(gain.overall.as_dict())
    for task in TASKS:
        cell = found["relative_return"]["per_task"][task]
        assert cell["strongest_baseline"] == gain.strongest_baseline[task]
        assert cell["point"] == pytest.approx(gain.per_task[task].point)
    assert "(C* - B*) / |B*|" in report.summary and "normalised score, C* - B*" in report.summary
    page = (report.out / "index.html").read_text()
    assert "Best C-variant against the strongest baseline" in page


def test_versus_compares_two_variants_as_a_count_of_seed_pairs_does(fake_root, tmp_path):
    report = make_report([fake_root], tmp_path / "versus", reps=REPS, seed=3, progress=False,
                         versus=[("c-mappo", "a-mappo"), ("qmix", "mappo")])  # fmt: skip
    m = report.metrics
    runs = m["runs"]
    for task in TASKS:
        x, y = ([r["score"] for r in runs if r["task"] == task and r["algorithm"] == a]
                for a in ("c-mappo", "a-mappo"))  # fmt: skip
        # P(X > Y) over seed pairs, ties counted half: brute force over the 3 x 3 pairs
        wins = sum((a > b) + 0.5 * (a == b) for a in x for b in y) / (len(x) * len(y))
        found = m["probability_of_improvement"][task]["c-mappo > a-mappo"]
        assert found["point"] == pytest.approx(wins)
        assert found["ci_low"] <= found["point"] <= found["ci_high"]
        assert m["metrics"][task]["c-mappo"]["probability_of_improvement_vs_a-mappo"] == found
        assert "qmix > mappo" in m["probability_of_improvement"][task]
    assert "c-mappo > mappo" in m["probability_of_improvement"]["COMBINED"]
    assert "P(c-mappo > a-mappo) = " in report.summary
    assert plt.imread(report.out / "figures" / "probability_of_improvement.png").std() > 0.05
    page = (report.out / "index.html").read_text()
    assert "<code>P(c-mappo &gt; a-mappo)</code>, <code>P(qmix &gt; mappo)</code>" in page
    with pytest.raises(CollabError, match="is given twice"):
        make_report([fake_root], tmp_path / "o", progress=False,
                    versus=[("c-mappo", "a-mappo"), ("c-mappo", "a-mappo")])  # fmt: skip


def test_figures_drawn_twice_are_the_same_bytes(report, tmp_path):
    again = figures.write_all(report.metrics, tmp_path)
    for path in again:
        assert path.read_bytes() == (report.out / "figures" / path.name).read_bytes(), path.name


def test_table1_bolds_the_best_and_underlines_the_second(report):
    m = report.metrics["metrics"]["COMBINED"]
    order = sorted(ALGORITHMS, key=lambda a: -m[a]["iqm"]["point"])
    text = (report.out / "tables" / "table1.md").read_text()
    block = text.split("S2 IQM")[1].split("S3 Mean")[0]
    best = next(line for line in block.splitlines() if f"| {order[0]} |" in line)
    second = next(line for line in block.splitlines() if f"| {order[1]} |" in line)
    assert best.rstrip(" |").split("|")[-1].strip().startswith("**")
    assert second.rstrip(" |").split("|")[-1].strip().startswith("<u>")


def test_same_seed_same_numbers_other_seed_other_cis(fake_root):
    # Only the numbers are recomputed (no figures), on one task's runs to keep this quick.
    results = load_results([fake_root / "part2"])
    norm = minmax_bounds(results.runs, results.curves)
    first, again, other = (
        compute(results, norm, reps=50, seed=s, confidence=0.95) for s in (3, 3, 4)
    )
    assert json.dumps(_jsonable(again)) == json.dumps(_jsonable(first))

    def estimates(m):
        return [
            (col, alg, name, v)
            for col, cells in m["metrics"].items()
            for alg, cell in cells.items()
            for name, v in cell.items()
            if isinstance(v, dict)
        ]

    pairs = list(zip(estimates(first), estimates(other), strict=True))
    assert all(a[3]["point"] == b[3]["point"] for a, b in pairs)
    changed = [a[:3] for a, b in pairs if a[3] != b[3]]
    assert len(changed) > len(pairs) // 4  # another seed moves the CIs, not the points


def test_damaged_runs_are_named_and_the_rest_comes_out(fake_root, fakes, tmp_path, capsys):
    root = tmp_path / "damaged"
    shutil.copytree(fake_root, root)
    runs = sorted(p.parent for p in root.rglob("config.pkl"))

    def pick(task, alg, seed):
        return next(r for r in runs if r.name.startswith(f"{alg}_{task}_") and
                    f"__{seed:08x}_" in r.name)  # fmt: skip

    truncated = pick("balance", "mappo", 0)
    json_path = truncated / f"{truncated.name}.json"
    json_path.write_text(json_path.read_text()[:150])
    no_csv = pick("discovery", "c-mappo", 1)
    (no_csv / no_csv.name / "scalars" / "timers_training_time.csv").unlink()
    gone = pick("wheel", "qmix", 2)
    shutil.rmtree(gone)
    partial = fakes.write_run(root, task="wheel", algorithm="qmix", seed=7, n_written=3)

    assert main(["report", str(root), "--out", str(tmp_path / "out"), "--reps", "20",
                 "--no-progress"]) == 0  # fmt: skip
    printed = capsys.readouterr().out
    data = json.loads((tmp_path / "out" / "metrics.json").read_text())
    where = {p["where"]: p for p in data["problems"]}
    cut, csv, short = (where[relative_name(r, tmp_path / "out")]  # as the report names them
                       for r in (truncated, no_csv, partial))  # fmt: skip
    assert cut["excluded"] and "corrupt marl-eval json" in cut["reason"]
    assert not csv["excluded"] and "timers_training_time.csv" in csv["reason"]
    assert short["excluded"] and "partial" in short["reason"]
    assert "seed 2 missing" in where["wheel/qmix"]["reason"]
    assert "seed 0 missing" in where["balance/mappo"]["reason"]
    assert truncated.name in printed and "EXCLUDED" in printed
    cells = data["metrics"]
    assert cells["wheel"]["qmix"]["n_runs"] == 2 and cells["balance"]["mappo"]["seeds"] == [1, 2]
    assert cells["discovery"]["c-mappo"]["n_runs"] == 3
    assert cells["discovery"]["c-mappo"]["n_timed_runs"] == 2
    assert cells["COMBINED"]["qmix"]["seeds"] == [0, 1]
    page = (tmp_path / "out" / "index.html").read_text()
    assert truncated.name in page and no_csv.name in page and partial.name in page
    for name in FIGURES:
        assert (tmp_path / "out" / "figures" / f"{name}.png").is_file()


def test_fixed_bounds_and_absolute_fallback(fake_root, tmp_path):
    bounds = tmp_path / "bounds.yaml"
    bounds.write_text("balance: {low: -6.5, high: 60}\ndiscovery: [0.25, 3.25]\nwheel: [-5, 0]\n")
    report = make_report([fake_root], tmp_path / "fixed", normalisation="fixed", bounds=bounds,
                         reps=20, progress=False, fallback="absolute")  # fmt: skip
    runs = report.results.runs
    row = runs.query("task == 'balance' and algorithm == 'mappo'")
    mean_score = ((row["return"] + 6.5) / 66.5).mean()
    assert report.metrics["metrics"]["balance"]["mappo"]["mean"]["point"] == pytest.approx(
        mean_score
    )
    assert (runs["return"] == runs["absolute_return"]).all()
    assert runs["return_source"].eq("absolute_metrics").all()
    assert "fixed (bounds from bounds.yaml)" in (tmp_path / "fixed" / "index.html").read_text()


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["report", "/nonexistent/runs", "--out", "X"], "does not exist"),
        (["report", "{empty}", "--out", "X"], "no run folder"),
        (["report", "{fake}", "--out", "X", "--normalise", "fixed"], "needs --bounds"),
        (["report", "{fake}", "--out", "X", "--bounds", "b.yaml"], "only used with --normalise"),
        (["report", "{fake}", "--out", "X", "--normalise", "zscore"], "invalid choice"),
        (["report", "{fake}", "--out", "X", "--reps", "0"], "reps=0 must be a positive"),
        (["report", "{fake}", "--out", "X", "--confidence", "1.5"], "strictly between 0 and 1"),
        (["report", "{fake}"], "needs FOLDERS and --out OUT"),
        (["evaluate", "/nonexistent/run"], "does not exist"),
        (["evaluate", "{empty}"], "holds no run"),
    ],
)
def test_bad_cli_input_exits_2_with_a_message(args, match, fake_root, tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    args = [a.format(fake=fake_root, empty=tmp_path / "empty") for a in args]
    args = [str(tmp_path / a) if a == "X" else a for a in args]
    assert main(args) == 2
    assert match in capsys.readouterr().err


def test_bad_inputs_raise_collab_error(fake_root, fakes, tmp_path):
    with pytest.raises(CollabError, match="fallback='best' is unknown"):
        load_results([fake_root], fallback="best")
    with pytest.raises(CollabError, match="--normalise 'zscore' is unknown"):
        make_report([fake_root], tmp_path / "o", normalisation="zscore")
    broken = tmp_path / "broken"
    run = fakes.write_run(broken, task="balance", algorithm="mappo", seed=0)
    (run / f"{run.name}.json").write_text("{")
    with pytest.raises(CollabError, match="(?s)no usable run among 1 found:.*corrupt marl-eval"):
        make_report([broken], tmp_path / "o2", progress=False)


def test_help_exits_0(capsys):
    assert main(["report", "--help"]) == 0
    assert "--normalise" in capsys.readouterr().out
    assert main(["evaluate", "--help"]) == 0
    assert "--episodes" in capsys.readouterr().out
