"""Hostile input, fuzzed: every reader refuses bad input with a CollabError that names the
problem (the report: a listed Problem), never another exception, and leaves nothing behind.

The strategies and probes live in ``hostile.py``, shared with ``benchmarks/fuzz_inputs.py``;
the number of inputs tried is printed at the end of the run ("hostile inputs tried").
"""

from __future__ import annotations

import importlib.util
import itertools
import json
import os
import re
import shutil
import subprocess
import sys
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from collabmarl.errors import CollabError
from collabmarl.report.loading import relative_name


def _load_hostile() -> Any:
    name = "collabmarl_safety_hostile"  # one module, shared with conftest's summary
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name("hostile.py"))
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


hostile = _load_hostile()
FUZZ = settings(
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                           HealthCheck.data_too_large],
)  # fmt: skip


def _keeps_contract(case: Any) -> None:
    out = hostile.probe(case)
    assert out.broken is None, f"{case.reader} / {case.what}: {out.broken}"


@settings(FUZZ, max_examples=120)
@given(hostile.STRATEGIES["npz"])
def test_npz_trajectories(case):
    _keeps_contract(case)


@settings(FUZZ, max_examples=80)
@given(hostile.STRATEGIES["csv"])
def test_csv_trajectories(case):
    _keeps_contract(case)


@settings(FUZZ, max_examples=120)
@given(hostile.STRATEGIES["grid"])
def test_grid_yaml(case):
    _keeps_contract(case)


@settings(FUZZ, max_examples=150)
@given(hostile.STRATEGIES["layout"])
def test_coalition_layouts(case):
    _keeps_contract(case)


@settings(FUZZ, max_examples=50)
@given(hostile.STRATEGIES["marl-eval"])
def test_marl_eval_json_is_a_listed_problem(case):
    _keeps_contract(case)


@settings(FUZZ, max_examples=30)
@given(hostile.STRATEGIES["run-files"])
def test_damaged_side_files_of_a_run_are_notes(case):
    _keeps_contract(case)


@settings(FUZZ, max_examples=25)
@given(hostile.STRATEGIES["entropy-cli-npz"])
def test_entropy_cli_on_hostile_npz_exits_2_and_writes_nothing(case):
    _keeps_contract(case)


@settings(FUZZ, max_examples=25)
@given(hostile.STRATEGIES["entropy-cli-csv"])
def test_entropy_cli_on_hostile_csv_exits_2_and_writes_nothing(case):
    _keeps_contract(case)


@settings(FUZZ, max_examples=150)
@given(hostile.STRATEGIES["stored-config"])
def test_stored_configs_select_only_what_the_package_ships(case):
    _keeps_contract(case)


@settings(FUZZ, max_examples=25)
@given(hostile.STRATEGIES["checkpoint"])
def test_damaged_checkpoints_are_refused_by_name_or_resumed_before(case):
    _keeps_contract(case)


def test_a_declared_ten_million_agents_is_refused_without_reading(tmp_path):
    from collabmarl.entropy.trajectory import load_trajectory

    path = tmp_path / "big.npz"
    path.write_bytes(hostile.raw_npz({"positions.npy": hostile.npy_header((2, 10**7, 2))}))
    tracemalloc.start()
    with pytest.raises(CollabError, match=r"big\.npz: positions has shape \(2, 10000000, 2\)"):
        load_trajectory(path)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 5 * 2**20  # the 320 MB the header declares were never allocated


@pytest.mark.parametrize(
    ("text", "match"),
    [
        # every row longer than the header: pandas would take the first fields as an index
        ("t,agent,x,y\n0,a0,0.5,0.5,1,1\n", r"not a readable CSV file \(Length of header"),
        ("t,agent,x,y\n0,a0,0.5,\n", r"column 'y' must hold finite numbers; line 2 has an empty"),
        ("t,agent,x,y\nTrue,a0,1,1\nFalse,a0,1,1\n", r"column 't' .*; line 2 has 'True'"),
        ("t,agent,x,y\n0,,1,1\n", r"column 'agent' is empty in line 2"),
    ],
)
def test_csv_regressions(tmp_path, text, match):
    from collabmarl.entropy.trajectory import load_trajectory

    (tmp_path / "t.csv").write_text(text)
    with pytest.raises(CollabError, match=match):
        load_trajectory(tmp_path / "t.csv")


def test_python_tags_in_a_grid_run_no_code(tmp_path):
    from collabmarl.sweep.grid import load_grid

    marker = tmp_path / "pwned"
    for text in hostile.PYTHON_TAGS:
        path = tmp_path / "grid.yaml"
        path.write_bytes(text.replace(b"{WORK}", str(tmp_path).encode()))
        with pytest.raises(CollabError, match=r"grid\.yaml' is not valid YAML: .*python"):
            load_grid(path)
        assert not marker.exists()


# ----------------------------------------------------------------------------- the report

TITLE = "<script>document.title='PWNED'</script>"
ONERROR = "<img src=x onerror=\"document.body.setAttribute('data-pwned','1')\">"
MATHTEXT = "$\\frac{1}{$x"  # not valid mathtext: matplotlib would raise on it


def _run_json(task: str, algorithm: str, seed: int, shift: float) -> bytes:
    steps = {f"step_{i}": {"step_count": 600 * i, "return": [shift + i, shift + i + 0.5]}
             for i in (1, 2)}  # fmt: skip
    steps["absolute_metrics"] = {"return": [shift + 2.5]}
    return json.dumps({"vmas": {task: {algorithm: {f"seed_{seed}": steps}}}}).encode()


TIMER_NAMES = ("collection_time", "training_time", "evaluation_time", "iteration_time")
TIMERS = {f"{{run}}/scalars/timers_{n}.csv": b"0,1.0\n1,1.2\n" for n in TIMER_NAMES}


@pytest.fixture(scope="module")
def hostile_report(tmp_path_factory):
    """A report over runs whose folders, tasks and algorithms are HTML and mathtext payloads,
    beside three damaged runs."""
    from collabmarl.report.pipeline import make_report

    root = tmp_path_factory.mktemp("hostile") / "sweep"
    # TITLE[:-8] + "/" + "script>": the payload as a path, the run folder being "script>"
    folders = [f"{TITLE[:-8]}/script>", ONERROR, "plain", ONERROR]
    for k, (algorithm, seed) in enumerate(itertools.product((ONERROR, f"c-{MATHTEXT}"), (0, 1))):
        files = {"{run}.json": _run_json(TITLE, algorithm, seed, k / 3), **TIMERS}
        hostile.write_run(root, f"set{k}/{folders[k]}", files)
    good = json.loads(_run_json("balance", "mappo", 9, 0.0))
    damaged = {
        f"{TITLE[:-8]}/script>x/script>": _run_json("balance", "mappo", 5, 0)[:-20],
        ONERROR + "nan": json.dumps(good).replace("[1.0, 1.5]", "[NaN, 1.5]").encode(),
        "list": json.dumps([good]).encode(),
    }
    runs = {name: hostile.write_run(root, name, {"{run}.json": data})
            for name, data in damaged.items()}  # fmt: skip
    out = root.parent / "report"
    report = make_report([root], out, reps=50, seed=0, progress=False)
    return report, runs


def test_damaged_runs_are_listed_and_the_report_still_comes_out(hostile_report):
    report, damaged = hostile_report
    assert len(report.results.runs) == 4
    assert report.results.tasks == [TITLE]
    reasons = {p.where: p.reason for p in report.problems if p.excluded}
    expected = ["corrupt marl-eval json", "must be a list of finite numbers",
                "is not one env/task/algorithm/seed_N run"]  # fmt: skip
    for run, words in zip(damaged.values(), expected, strict=True):
        assert words in reasons[relative_name(run, report.out)]
    assert (report.out / "index.html").is_file() and (report.out / "metrics.json").is_file()
    assert len(list((report.out / "figures").glob("*.png"))) == 4


def test_names_reach_the_page_escaped(hostile_report):
    report, _ = hostile_report
    page = (report.out / "index.html").read_text()
    for payload in (TITLE, ONERROR, "<script>", "<img src=x", 'onerror="', "'PWNED'"):
        assert payload not in page
    assert "&lt;script&gt;document.title=&#x27;PWNED&#x27;&lt;/script&gt;" in page
    assert "&lt;img src=x onerror=&quot;document.body.setAttribute(" in page
    assert "&lt;/script&gt;x/script&gt;</code>" in page  # a run folder, in the problem list
    assert page.count("<script") == 0 and page.count("<img ") == 4  # the four figures


CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"


def _dump_dom(page: Path, profile: Path) -> str:
    flags = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
             "--no-first-run", "--disable-background-networking", "--disable-component-update",
             "--disable-sync", "--host-resolver-rules=MAP * ~NOTFOUND",
             f"--user-data-dir={profile}"]  # fmt: skip
    dom = subprocess.run([*flags, "--dump-dom", page.as_uri()], capture_output=True, text=True,
                         timeout=120, env={**os.environ, "HOME": str(profile)})  # fmt: skip
    assert dom.returncode == 0, dom.stderr[-2000:]
    return dom.stdout


@pytest.mark.skipif(not Path(CHROMIUM).is_file(), reason="Debian's chromium is not installed")
def test_no_script_runs_in_headless_chromium(hostile_report, tmp_path):
    report, _ = hostile_report
    control = tmp_path / "control.html"  # the same payloads, unescaped: they do run
    control.write_text(f"<html><head><title>x</title></head><body>{TITLE}{ONERROR}</body></html>")
    ran = _dump_dom(control, tmp_path / "a")
    assert "<title>PWNED</title>" in ran and re.search(r"<body[^>]*data-pwned=\"1\"", ran)
    dom = _dump_dom(report.out / "index.html", tmp_path / "b")
    assert "<title>collab report</title>" in dom
    assert not re.search(r"<body[^>]*data-pwned", dom)
    assert not re.search(r"<img[^>]*src=\"x\"", dom)
    assert "&lt;script&gt;document.title='PWNED'&lt;/script&gt;" in dom  # shown as text


# ----------------------------------------------------------------------------- output folders


@pytest.fixture
def unwritable(tmp_path) -> list[Path]:
    """Folders that cannot be created: below a regular file, and in /proc (root too)."""
    (tmp_path / "afile").write_text("x")
    return [tmp_path / "afile" / "out", tmp_path / "afile", Path("/proc/collab-test/out")]


def test_check_writable_names_the_folder_and_creates_nothing(tmp_path, unwritable):
    from collabmarl.runs import check_writable

    for path in unwritable:
        with pytest.raises(CollabError, match=rf"--out {re.escape(str(path))} cannot be written"):
            check_writable(path, "--out")
    new = tmp_path / "a" / "b"
    assert check_writable(new, "--out") == new
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def _fail(*args: Any, **kwargs: Any) -> Any:
    raise AssertionError("work started before the output folder was checked")


def test_cli_commands_refuse_an_unwritable_out_before_any_work(tmp_path, unwritable, monkeypatch,
                                                               capsys):  # fmt: skip
    import collabmarl.analysis.cli as entropy_cli
    import collabmarl.analysis.entropy as entropy_lib
    import collabmarl.report.pipeline as pipeline
    from collabmarl.entropy.trajectory import Trajectory, save_trajectory
    from collabmarl.report.cli import report_main

    monkeypatch.setattr(entropy_lib, "load_trajectory", _fail)
    monkeypatch.setattr(entropy_lib, "record_rollout", _fail)
    monkeypatch.setattr(pipeline, "load_results", _fail)
    trajectory = save_trajectory(tmp_path / "t.npz", Trajectory(np.zeros((2, 2, 2)), dt=0.1))
    for out in unwritable:
        assert entropy_cli.main([str(trajectory), "--out", str(out), "--no-progress"]) == 2
        assert f"--out {out} cannot be written" in capsys.readouterr().err
        assert report_main([str(tmp_path), "--out", str(out), "--no-progress"]) == 2
        assert f"--out {out} cannot be written" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "t.npz"]


def test_render_refuses_an_unwritable_out_before_building_an_env(unwritable, monkeypatch, capsys):
    from collabmarl.render import cli as render_cli

    monkeypatch.setitem(sys.modules, "collabmarl.render.episodes", None)  # importing it fails
    for out in unwritable:
        code = render_cli.main(["--random", "--task", "vmas/balance", "--out", str(out)])
        assert code == 2
        assert f"--out {out} cannot be written" in capsys.readouterr().err
