"""Every run records what it ran on, and a report says which runs ran on which versions."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import time
from pathlib import Path

import pytest
import torch

from collabmarl.experiment.build import build_experiment, compose_config, train
from collabmarl.report.pipeline import make_report
from collabmarl.runs import VERSIONS_FILE, checkpoints
from collabmarl.sweep.status import RunStatus, SweepStatus, format_table
from collabmarl.versions import (
    NOT_RECORDED,
    PACKAGES,
    _git,
    commits_of,
    describe,
    read_versions,
    version_sets,
    without_commit,
)

pytestmark = pytest.mark.timeout(300)


@pytest.fixture(scope="module")
def seeds(tmp_path_factory) -> list[Path]:
    """Three smoke runs, seeds 0-2 (a report takes one run per task, algorithm and seed)."""
    folders = []
    for seed in range(3):
        save = tmp_path_factory.mktemp(f"versions{seed}")
        overrides = ["algorithm=mappo", "task=vmas/balance", "experiment=smoke", f"seed={seed}"]
        overrides += ["experiment.max_n_iters=2", "experiment.checkpoint_interval=200"]
        spec = compose_config([*overrides, f"experiment.save_folder={save}"])
        experiment = build_experiment(spec)
        experiment.run()
        experiment.close()
        folders.append(Path(experiment.folder_name))
    return folders


@pytest.fixture(scope="module")
def run(seeds) -> Path:
    return seeds[0]


def test_a_new_run_records_its_versions_commit_cpu_and_threads(run):
    (segment,) = read_versions(run)["segments"]
    assert segment["from_iteration"] == 0
    assert set(segment["packages"]) == set(PACKAGES)
    assert segment["packages"]["torch"] == torch.__version__
    assert segment["packages"]["collab-marl"] == "0.1.0"
    assert segment["torch_threads"] == 1 and segment["cpu"]
    git = segment["git"]  # the suite runs from a checkout
    assert len(git["commit"]) == 40 and isinstance(git["dirty"], bool)


def test_a_restored_run_adds_a_segment_only_when_its_versions_changed(run, tmp_path):
    copy = tmp_path / run.name
    shutil.copytree(run, copy)
    first = checkpoints(copy)[-1]  # 200 frames, iteration 1
    train([f"experiment.restore_file={first}", "threads=1"])
    assert len(read_versions(copy)["segments"]) == 1  # same versions: nothing added
    data = json.loads((copy / VERSIONS_FILE).read_text())
    data["segments"][0]["packages"]["numpy"] = "0.0.1"
    (copy / VERSIONS_FILE).write_text(json.dumps(data))
    train([f"experiment.restore_file={first}", "threads=1"])
    old, new = read_versions(copy)["segments"]
    assert old["packages"]["numpy"] == "0.0.1" and new["from_iteration"] == 1
    assert " then " in describe(read_versions(copy))


def test_a_report_lists_the_versions_and_names_runs_that_differ(seeds, tmp_path):
    same, other, old = (tmp_path / "runs" / r.name for r in seeds)
    for source, folder in zip(seeds, (same, other, old), strict=True):
        shutil.copytree(source, folder)
    data = json.loads((other / VERSIONS_FILE).read_text())
    data["segments"][0]["packages"]["benchmarl"] = "9.9.9"
    (other / VERSIONS_FILE).write_text(json.dumps(data))
    (old / VERSIONS_FILE).unlink()

    one = make_report([same], tmp_path / "one", progress=False, reps=50)
    (group,) = one.metrics["versions"]
    described = describe(read_versions(same))
    assert group["versions"] == without_commit(described) and group["runs"] == [same.name]
    assert group["commits"] == [{"commit": commits_of(described), "runs": [same.name]}]
    assert f"versions: {group['versions']}; git {commits_of(described)}" in one.summary
    assert "<b>Versions:</b>" in (tmp_path / "one" / "index.html").read_text()

    mixed = make_report([same, other, old], tmp_path / "mixed", progress=False, reps=50)
    groups = mixed.metrics["versions"]
    assert len(groups) == 3
    other_set = without_commit(describe(read_versions(other)))
    assert {g["versions"] for g in groups} >= {NOT_RECORDED, other_set}
    assert (
        "versions: the runs ran on 3 version sets (other packages, CPU or threads), so a "
        "comparison across them also compares versions:" in mixed.summary
    )
    assert "commits" not in next(g for g in groups if g["versions"] == NOT_RECORDED)
    page = (tmp_path / "mixed" / "index.html").read_text()
    assert "Versions differ" in page and "benchmarl 9.9.9" in page
    assert all(row["versions"] for row in mixed.metrics["runs"])


def test_runs_that_differ_only_in_their_commit_are_one_set_that_lists_its_commits(seeds, tmp_path):
    """Runs of the same packages, CPU and threads from other commits (issue 37: 8 sets of the
    budget report's 15 runs) are one version set, and its commits are listed with their runs."""
    first, second, third = (tmp_path / "runs" / r.name for r in seeds)
    for source, folder in zip(seeds, (first, second, third), strict=True):
        shutil.copytree(source, folder)
    for folder in (second, third):
        data = json.loads((folder / VERSIONS_FILE).read_text())
        data["segments"][0]["git"] = {"commit": "f" * 40, "dirty": True}
        (folder / VERSIONS_FILE).write_text(json.dumps(data))
    report = make_report([first, second, third], tmp_path / "report", progress=False, reps=50)
    (found,) = report.metrics["versions"]
    assert found["runs"] == sorted(f.name for f in (first, second, third))
    mine = commits_of(describe(read_versions(first)))
    assert found["commits"] == [
        {"commit": "ffffffffffff (dirty)", "runs": sorted([second.name, third.name])},
        {"commit": mine, "runs": [first.name]},
    ]
    said = (f"versions: {found['versions']}; 2 git commits, whose code a comparison within the "
            f"set also compares: ffffffffffff (dirty) (2 runs), {mine} (1 run)")  # fmt: skip
    assert said in report.summary.splitlines()
    page = (tmp_path / "report" / "index.html").read_text()
    assert "<b>Versions:</b>" in page and "ffffffffffff (dirty) (2 runs)" in page
    assert "Versions differ" not in page


def test_version_sets_group_by_packages_cpu_and_threads_and_list_the_commits():
    """The grouping itself, on descriptions of a restored run (two segments of other commits,
    same packages), a run of other threads, and one without a record."""

    def segment(commit: str, threads: int = 1, dirty: bool = False) -> dict:
        return {"python": "3.11.7", "packages": {"torch": "2.13.0", "numpy": "2.4.6"},
                "git": {"commit": commit * 40, "dirty": dirty}, "cpu": "AMD EPYC",
                "torch_threads": threads}  # fmt: skip

    runs = [
        ("a", describe({"segments": [segment("a")]})),
        ("b", describe({"segments": [segment("b", dirty=True)]})),
        ("c", describe({"segments": [segment("a"), segment("c")]})),  # restored at commit c
        ("d", describe({"segments": [segment("a", threads=4)]})),
        ("e", describe(None)),
        ("f", describe({"segments": [segment("a")]})),
    ]
    sets = version_sets(runs)
    same = "python 3.11.7, torch 2.13.0, numpy 2.4.6, cpu AMD EPYC, 1 thread(s)"
    assert sets == [
        {"versions": same, "runs": ["a", "b", "c", "f"], "commits": [
            {"commit": "a" * 12, "runs": ["a", "f"]},
            {"commit": f"{'a' * 12} then {'c' * 12}", "runs": ["c"]},
            {"commit": f"{'b' * 12} (dirty)", "runs": ["b"]},
        ]},
        {"versions": NOT_RECORDED, "runs": ["e"]},  # no commit to list; before "python" by name
        {"versions": same.replace("1 thread", "4 thread"), "runs": ["d"],
         "commits": [{"commit": "a" * 12, "runs": ["d"]}]},
    ]  # fmt: skip


def test_benchmark_status_names_runs_of_other_versions(run, tmp_path):
    sweep = tmp_path / "sweep"
    for i, version in enumerate(["2.4.6", "2.4.6", "1.0.0"]):
        folder = sweep / "runs" / f"r{i}" / run.name
        shutil.copytree(run, folder)
        data = json.loads((folder / VERSIONS_FILE).read_text())
        data["segments"][0]["packages"]["numpy"] = version
        (folder / VERSIONS_FILE).write_text(json.dumps(data))
    status = SweepStatus(sweep_dir=sweep)
    for i in range(3):
        status.runs[f"r{i}"] = RunStatus(f"r{i}", "vmas/balance", "mappo", "mappo", i)
    table = format_table(status)
    assert (
        "versions differ among the started runs: the runs ran on 2 version sets (other "
        "packages, CPU or threads), so" in table
    )
    assert "1 run(s) (r2): " in table and "numpy 1.0.0" in table


def test_benchmark_status_shows_runs_of_other_commits_as_one_set(run, tmp_path):
    sweep = tmp_path / "sweep"
    status = SweepStatus(sweep_dir=sweep)
    for i, commit in enumerate(["a" * 40, "a" * 40, "b" * 40]):
        folder = sweep / "runs" / f"r{i}" / run.name
        shutil.copytree(run, folder)
        data = json.loads((folder / VERSIONS_FILE).read_text())
        data["segments"][0]["git"] = {"commit": commit, "dirty": False}
        (folder / VERSIONS_FILE).write_text(json.dumps(data))
        status.runs[f"r{i}"] = RunStatus(f"r{i}", "vmas/balance", "mappo", "mappo", i)
    (line,) = [x for x in format_table(status).splitlines() if x.startswith("versions")]
    assert "differ" not in line
    assert line.endswith(f"; 2 git commits, whose code a comparison within the set also "
                         f"compares: {'a' * 12} (2 runs), {'b' * 12} (1 run)")  # fmt: skip


def test_a_run_restored_from_before_versions_were_recorded_says_so(run, tmp_path):
    copy = tmp_path / run.name
    shutil.copytree(run, copy)
    (copy / VERSIONS_FILE).unlink()
    train([f"experiment.restore_file={checkpoints(copy)[-1]}", "threads=1"])
    before, after = read_versions(copy)["segments"]
    assert before == {"from_iteration": 0, "not_recorded": True} and after["from_iteration"] == 1
    assert describe(read_versions(copy)).startswith(f"{NOT_RECORDED} then python ")


def test_reading_the_commit_writes_nothing_in_the_checkout(tmp_path):
    """A run reads its checkout's commit and state without taking .git/index.lock: a run
    killed mid-read must not leave a lock that blocks the user's git."""

    def git(*args):
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True)

    git("init", "-q")
    (tmp_path / "a.txt").write_text("a")
    git("add", "a.txt")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "a")
    index = tmp_path / ".git" / "index"
    before = index.stat()
    time.sleep(0.01)
    os.utime(tmp_path / "a.txt")  # same bytes, a new mtime: a plain git status rewrites the index
    found = _git(tmp_path)
    assert found is not None and found["dirty"] is False
    after = index.stat()
    assert (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns)
