"""The status file and the per-run records it is rebuilt from."""

from __future__ import annotations

import json
import time

import pytest

from collabmarl.errors import CollabError
from collabmarl.runs import atomic_write_json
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

    status.sync(session="new")
    rows = [status.runs[r.run_id] for r in RUNS]
    assert [r.state for r in rows] == ["done", "running", "pending"]
    assert [r.attempts for r in rows] == [1, 2, 1]
    assert rows[0].frames == 200
    assert (rows[1].frames, rows[1].max_frames, rows[1].resumed_from) == (600, 1000, 400)
    assert rows[1].elapsed_s == pytest.approx(5, abs=2)

    # a result older than the latest attempt belongs to an earlier attempt: not the state now
    atomic_write_json(running.result, {"state": "failed", "start": now - 20, "error": "boom"})
    status.sync(session="new")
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
