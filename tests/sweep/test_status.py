"""The status file and the per-run records it is rebuilt from."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import pytest

from collabmarl.atomic import atomic_write_json
from collabmarl.errors import CollabError
from collabmarl.sweep.grid import GridSpec, expand
from collabmarl.sweep.status import (
    RunFiles,
    SweepStatus,
    format_table,
    read_json,
)

RUNS = expand(
    GridSpec(tasks=["vmas/balance"], algorithms=["mappo"], variants=["none", "c", "a"], seeds=[0])
)


def test_atomic_write_replaces_and_leaves_no_temp_files(tmp_path):
    path = tmp_path / "a" / "s.json"
    atomic_write_json(path, {"x": 1})
    atomic_write_json(path, {"x": 2})
    assert read_json(path) == {"x": 2}
    assert [p.name for p in path.parent.iterdir()] == ["s.json"]
    assert read_json(tmp_path / "missing.json") is None


def test_atomic_write_keeps_the_old_file_when_the_data_does_not_serialise(tmp_path):
    path = tmp_path / "s.json"
    atomic_write_json(path, {"x": 1})
    with pytest.raises(TypeError):
        atomic_write_json(path, {"x": object()})
    assert read_json(path) == {"x": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["s.json"]


def test_sync_reads_states_from_run_files(tmp_path):
    status = SweepStatus.load(tmp_path)
    assert status.runs == {}
    status.add(RUNS)
    done, running, stale = (RunFiles.of(tmp_path, r.run_id) for r in RUNS)
    now = time.time()
    done.append_attempt({"session": "old", "start": now - 10, "pid": 1})
    atomic_write_json(done.result, {"state": "done", "start": now - 10, "frames": 200})
    running.append_attempt({"session": "old", "start": now - 20, "resumed_from": None})
    running.append_attempt({"session": "new", "start": now - 5, "resumed_from": 400})
    atomic_write_json(running.progress, {"frames": 600, "max_frames": 1000})
    stale.append_attempt({"session": "old", "start": now - 5})

    status.sync(sessions={"new"})
    rows = [status.runs[r.run_id] for r in RUNS]
    assert [r.state for r in rows] == ["done", "running", "pending"]
    assert [r.attempts for r in rows] == [1, 2, 1]
    assert rows[0].frames == 200
    assert (rows[1].frames, rows[1].max_frames, rows[1].resumed_from) == (600, 1000, 400)
    assert rows[1].elapsed_s == pytest.approx(5, abs=2)

    # a result older than the latest attempt belongs to an earlier attempt: not the state now
    atomic_write_json(running.result, {"state": "failed", "start": now - 20, "error": "boom"})
    status.sync(sessions={"new"})
    assert status.runs[RUNS[1].run_id].state == "running"
    status.sync()  # no sitting in progress: an attempt without a result is not running
    assert status.runs[RUNS[1].run_id].state == "pending"

    status.save()
    again = SweepStatus.load(tmp_path)
    assert again.runs == status.runs
    saved = json.loads((tmp_path / "status.json").read_text())
    assert saved["counts"] == {"pending": 2, "running": 0, "done": 1, "failed": 0}


def test_a_run_whose_folder_is_gone_counts_no_frames(tmp_path):
    # status.json still says 90k frames, but the partial run folder was deleted (not committed):
    # the run starts from scratch, and the sweep's frame count must say so
    status = SweepStatus.load(tmp_path)
    status.add(RUNS[:1])
    status.runs[RUNS[0].run_id].frames = 90_000
    status.runs[RUNS[0].run_id].max_frames = 180_000
    status.save()
    again = SweepStatus.load(tmp_path)
    again.sync()
    assert again.runs[RUNS[0].run_id].frames == 0
    assert again.frames() == (0, 180_000)


def done_run(sweep: Path, run_id: str, name: str) -> RunFiles:
    """A done run, recorded as the worker records one, with an empty BenchMARL folder ``name``."""
    files = RunFiles.of(sweep, run_id)
    (files.folder / name).mkdir(parents=True)
    files.append_attempt({"session": "s", "start": 1.0})
    record = {"start": 1.0, "state": "done", "run_folder": files.record_path(files.folder / name)}
    files.write_result(record)
    return files


def test_records_hold_run_folders_relative_so_a_moved_sweep_folder_finds_them(tmp_path):
    here, there = tmp_path / "here", tmp_path / "elsewhere" / "sweep"
    status = SweepStatus.load(here)
    status.add(RUNS)
    for run in RUNS[:2]:
        done_run(here, run.run_id, f"{run.variant}_balance_mlp__1a2b")
    status.sync()
    status.save()
    stored = f"runs/{RUNS[0].run_id}/mappo_balance_mlp__1a2b"
    assert read_json(RunFiles.of(here, RUNS[0].run_id).result)["run_folder"] == stored
    assert read_json(here / "status.json")["runs"][0]["run_folder"] == stored

    there.parent.mkdir()
    shutil.move(here, there)
    moved = SweepStatus.load(there)
    assert moved.run_folder(RUNS[0].run_id) == there.resolve() / stored  # before any sync
    moved.sync()
    for run in RUNS[:2]:
        folder = moved.run_folder(run.run_id)
        assert folder == there.resolve() / "runs" / run.run_id / f"{run.variant}_balance_mlp__1a2b"
        assert folder.is_dir()
    assert moved.run_folder(RUNS[2].run_id) is None  # not run yet


def test_old_absolute_run_folders_are_found_by_name_in_the_sweep_or_kept(tmp_path):
    # Records of a sweep folder written at /elsewhere/sweep (committed on another machine), and
    # one written here by older code: absolute paths.
    found, gone, here = (r.run_id for r in RUNS)
    old = {i: f"/elsewhere/sweep/runs/{i}/mappo_balance_mlp__1a2b" for i in (found, gone)}
    status = SweepStatus.load(tmp_path)
    status.add(RUNS)
    for run_id, path in old.items():
        status.runs[run_id].run_folder = path
    status.runs[here].run_folder = str(tmp_path.resolve() / "runs" / here / "mappo_balance_x")
    status.save()
    (RunFiles.of(tmp_path, found).folder / "mappo_balance_mlp__1a2b").mkdir(parents=True)

    loaded = SweepStatus.load(tmp_path)
    assert [loaded.runs[i].run_folder for i in (found, gone, here)] == [
        f"runs/{found}/mappo_balance_mlp__1a2b",  # the run folder of that name, in this sweep
        old[gone],  # not here (not committed): kept as it was written, for display
        f"runs/{here}/mappo_balance_x",  # inside this sweep folder: made relative
    ]
    assert loaded.run_folder(found).is_dir()
    assert loaded.run_folder(gone) == Path(old[gone])

    # the same for an old result.json, read back by sync; the next save stores relative paths
    files = RunFiles.of(tmp_path, found)
    files.append_attempt({"session": "s", "start": 1.0})
    atomic_write_json(files.result, {"start": 1.0, "state": "done", "run_folder": old[found]})
    loaded.sync()
    loaded.save()
    assert read_json(tmp_path / "status.json")["runs"][0]["run_folder"] == (
        f"runs/{found}/mappo_balance_mlp__1a2b"
    )


def test_table_lists_every_run_and_the_last_line_of_each_error(tmp_path):
    status = SweepStatus.load(tmp_path)
    status.add(RUNS)
    first, second, _ = (status.runs[r.run_id] for r in RUNS)
    first.update({"state": "done", "frames": 200, "max_frames": 200, "elapsed_s": 3725})
    second.update({"state": "failed", "error": "Traceback ...\nValueError: bad layout\n"})
    table = format_table(status)
    lines = table.splitlines()
    assert lines[0].split() == ["run", "state", "tries", "frames", "elapsed", "resumed", "from"]
    assert RUNS[0].run_id in lines[1] and "200/200" in lines[1] and "1:02:05" in lines[1]
    assert "1 pending, 0 running, 1 done, 1 failed of 3 runs" in table
    assert f"failed {RUNS[1].run_id}: ValueError: bad layout" in table
    assert "status written" not in table  # only said while runs show as running


def test_table_says_when_running_runs_may_be_stale(tmp_path):
    status = SweepStatus.load(tmp_path)
    status.add(RUNS)
    status.runs[RUNS[0].run_id].state = "running"
    status.save()
    assert "status written 0:00 ago\n" in format_table(SweepStatus.load(tmp_path)) + "\n"
    status.updated = time.time() - 120
    assert "status written 2:00 ago; if no driver is running, rerun" in format_table(status)


def test_table_of_a_folder_that_is_no_sweep(tmp_path):
    with pytest.raises(CollabError, match=r"has no status\.json; is it a sweep folder"):
        format_table(SweepStatus.load(tmp_path))
