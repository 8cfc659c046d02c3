"""A full disk loses nothing (issue 27): a write stops with a clear error, every file is its old
whole version or its new whole one, a sweep's run stays resumable, and a sweep warns first when
its folder cannot hold the grid.

The disk is a real one: a small tmpfs mounted as the folder (root can; the ``small_disk``
fixture), filled to just below what the write needs. The heavy test runs the fill-point fuzz
(``benchmarks/fuzz_disk_full.py``) at a few points.
"""

from __future__ import annotations

import json
import re
import sys
import time

import numpy as np
import pytest

from collabmarl.atomic import DiskFull, append_line, atomic_write_json, find_disk_full
from collabmarl.cli import main
from collabmarl.experiment.resume import truncate_scalars
from collabmarl.runs import read_jsonl, read_scalar
from collabmarl.sweep import worker
from collabmarl.sweep.executors import Executor
from collabmarl.sweep.grid import GridSpec, expand
from collabmarl.sweep.runner import run_sweep
from collabmarl.sweep.space import space_warning
from collabmarl.sweep.status import RunFiles, SweepStatus, format_table
from collabmarl.video import write_mp4

pytestmark = pytest.mark.timeout(300)


def test_a_checkpoint_that_does_not_fit_stops_training_with_a_clear_error(small_disk, fill, capsys):
    fill(small_disk, leave=600_000)  # the run's csv and json fit; its 1.1 MB checkpoint not
    overrides = ["algorithm=mappo", "task=vmas/balance", "experiment=smoke"]
    code = main(["train", *overrides, f"experiment.save_folder={small_disk / 'runs'}"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "the disk is full: writing a checkpoint to" in err and "bytes free" in err
    assert "The write was atomic" in err and "rerun the same command" in err
    assert "The run resumes from its last whole checkpoint." in err
    assert "Traceback" not in err
    (run,) = (small_disk / "runs").iterdir()
    left = sorted(p.name for p in (run / "checkpoints").iterdir())
    assert left == [], f"a torn checkpoint was left: {left}"


def test_a_json_file_that_does_not_fit_keeps_its_old_version(small_disk, fill):
    path = small_disk / "status.json"
    atomic_write_json(path, {"old": True})
    fill(small_disk, leave=0)
    with pytest.raises(DiskFull, match=r"the disk is full: writing a JSON file to .*status"):
        atomic_write_json(path, {"new": "x" * 100_000})
    assert json.loads(path.read_text()) == {"old": True}
    assert sorted(p.name for p in small_disk.iterdir()) == ["filler", "status.json"]


def test_an_atomic_write_is_on_disk_and_readable_by_others_as_open_would_make_it(tmp_path):
    path = tmp_path / "grid.yaml"
    atomic_write_json(path, {"a": 1})
    plain = tmp_path / "plain"
    plain.write_text("x")
    assert path.stat().st_mode & 0o777 == plain.stat().st_mode & 0o777
    assert path.stat().st_mode & 0o044  # not the owner-only mode of a temporary file


def test_a_video_that_does_not_fit_leaves_no_torn_file(small_disk, fill):
    frames = np.random.default_rng(0).integers(0, 255, (40, 64, 64, 3), dtype=np.uint8)
    fill(small_disk, leave=0)
    with pytest.raises(DiskFull, match=r"writing a video to .*clip.mp4"):
        write_mp4(frames, small_disk / "clip.mp4")
    assert sorted(p.name for p in small_disk.iterdir()) == ["filler"]


def test_a_line_that_does_not_fit_is_cut_back_off(small_disk, fill):
    path = small_disk / "scalars.csv"
    append_line(path, "0,1.5\n", "a csv row")
    fill(small_disk, leave=0)  # the file's page has room for 4 KiB less 6 bytes, not for this
    with pytest.raises(DiskFull, match=r"writing a csv row to .*scalars.csv .* bytes free"):
        append_line(path, "1," + "2" * 10_000 + "\n", "a csv row")
    assert path.read_bytes() == b"0,1.5\n"


def test_a_torn_last_csv_row_is_not_read_as_whole(tmp_path):
    run = tmp_path / "r"
    scalars = run / "r" / "scalars"
    scalars.mkdir(parents=True)
    (scalars / "x.csv").write_text("0,1.5\n1,2.5\n2,0.93")  # 2,0.9371 cut short
    steps, values = read_scalar(run, "x")
    assert steps.tolist() == [0, 1] and values.tolist() == [1.5, 2.5]
    truncate_scalars(run, n_iters=5)  # a resume drops it from the file too
    assert (scalars / "x.csv").read_text() == "0,1.5\n1,2.5\n"


def test_a_torn_attempt_is_ignored_and_the_next_one_is_whole(tmp_path):
    files = RunFiles.of(tmp_path, "r")
    files.append_attempt({"start": 1.0, "session": "a"})
    with open(files.attempts, "a") as f:
        f.write('{"start": 2.0, "sess')  # a writer stopped part way
    assert files.read_attempts() == [{"start": 1.0, "session": "a"}]
    files.append_attempt({"start": 3.0, "session": "b"})
    assert [a["start"] for a in read_jsonl(files.attempts)] == [1.0, 3.0]


def test_an_enospc_of_a_writer_that_is_not_ours_is_found_behind_other_errors(tmp_path):
    import errno

    try:
        try:
            raise OSError(errno.ENOSPC, "No space left on device")
        except OSError:
            raise RuntimeError("Experiment failed and is closing gracefully") from None
    except RuntimeError as err:
        found = find_disk_full(err, tmp_path, "the run's log")
    assert found is not None
    assert str(found).startswith(f"the disk is full: writing the run's log under {tmp_path}")
    # not one of our atomic writes: the message does not claim the file was kept whole
    assert "was not one of collab-marl's own, so its file may be partial" in str(found)
    assert "The write was atomic" not in str(found)
    assert find_disk_full(ValueError("x"), tmp_path) is None


def _grid(**kwargs) -> GridSpec:
    return GridSpec(tasks=["vmas/balance"], algorithms=["mappo"], variants=["c"], seeds=[0],
                    experiment="smoke", **kwargs)  # fmt: skip


def test_a_run_stopped_by_a_full_disk_is_pending_with_the_reason(tmp_path, monkeypatch):
    (run,) = expand(_grid())

    def full(*args, **kwargs):
        raise DiskFull("the disk is full: writing a checkpoint to x failed; 0 bytes free.")

    monkeypatch.setattr(worker, "_train", full)
    record = worker.execute_run(run, worker.Job(sweep_dir=str(tmp_path), session="s"))
    assert record["state"] == "pending" and record["disk_full"].startswith("the disk is full")
    status = SweepStatus.load(tmp_path)
    status.add([run])
    status.sync()
    assert status.runs[run.run_id].state == "pending"
    assert f"stopped {run.run_id} (pending, resumes when rerun): the disk is full" in (
        format_table(status)
    )


class _FullDisk(Executor):
    """Each run comes back stopped by a full disk."""

    def run(self, runs, job):
        for run in runs:
            yield run, {"state": "pending", "start": time.time(), "disk_full": "full",
                        "error": "the disk is full: writing a csv row to x failed"}  # fmt: skip


def test_a_sweep_stops_at_the_first_run_that_fills_the_disk(tmp_path):
    grid = GridSpec(tasks=["vmas/balance"], algorithms=["mappo"], variants=["none", "c"],
                    seeds=[0], experiment="smoke")  # fmt: skip
    with pytest.raises(DiskFull, match=r"run mappo_balance_s0_\w+ stopped, resumable: the disk"):
        run_sweep(grid, tmp_path, _FullDisk(), progress=False)
    status = SweepStatus.load(tmp_path)
    assert {r.state for r in status.runs.values()} == {"pending"}


def test_a_sweep_warns_when_its_folder_cannot_hold_the_checkpoints(small_disk, tmp_path):
    qmix = GridSpec(tasks=["vmas/balance"], algorithms=["qmix"], variants=["none"], seeds=[0],
                    experiment="smoke", checkpoint_interval=200)  # fmt: skip
    runs = expand(qmix)
    warning = space_warning(small_disk, qmix, runs)
    assert warning is not None
    assert f"sweep folder {small_disk} has 8.4 MB free" in warning
    assert "an off-policy checkpoint holds its replay buffer" in warning
    assert "keep_checkpoints: all" in warning
    assert space_warning(tmp_path, qmix, runs) is None  # the test machine's disk holds 10 MB


@pytest.mark.heavy
@pytest.mark.timeout(3000)
def test_no_fill_point_leaves_a_torn_file(capsys, benchmark_script, monkeypatch):
    fuzz = benchmark_script("fuzz_disk_full")
    monkeypatch.setattr(sys, "argv", ["fuzz_disk_full.py", "--points", "6", "--report-points", "4"])
    code = fuzz.main()  # plus a point aimed at the first write of each kind of file
    out = capsys.readouterr().out
    assert code == 0, out
    for phase, at_least in (("sweep", 6 + 6), ("report", 4)):  # aimed points may coincide
        points = int(re.search(rf"^{phase}: (\d+) fill points", out, re.M).group(1))
        assert points >= at_least, out
    assert out.count(" 0 torn,") == 2 and re.search(r"\b0 bad exits", out), out
