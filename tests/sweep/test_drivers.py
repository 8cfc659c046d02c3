"""One driver per sweep folder: a second is refused, naming the first; a dead driver's lock is
free, so the next driver takes over. Unit tests of :class:`DriverLock`, then three real
``collab benchmark run`` processes on one folder."""

from __future__ import annotations

import errno
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from collabmarl.errors import CollabError
from collabmarl.runs import find_runs, read_scalar
from collabmarl.sweep import status as status_module
from collabmarl.sweep.cli import main
from collabmarl.sweep.grid import GridSpec, expand
from collabmarl.sweep.local_cluster import wait_for
from collabmarl.sweep.status import (
    DRIVER_LOCK,
    DriverLock,
    DriverRecord,
    RunFiles,
    SweepStatus,
    format_table,
    read_driver,
)

HOST = socket.gethostname()
COLLAB = str(Path(sys.executable).with_name("collab"))


def write_record(sweep: Path, **changes) -> DriverRecord:
    """A driver record in ``sweep/driver.lock``, as a driver that did not exit cleanly leaves."""
    now = time.time()
    record = DriverRecord(**{"host": HOST, "pid": 1, "started": now, "heartbeat": now, **changes})
    sweep.mkdir(parents=True, exist_ok=True)
    (sweep / DRIVER_LOCK).write_text(json.dumps(record.__dict__))
    return record


def dead_pid() -> int:
    child = subprocess.Popen(["true"])
    child.wait()
    return child.pid


def test_a_second_lock_is_refused_naming_the_holder_and_a_clean_exit_empties_it(tmp_path):
    with DriverLock(tmp_path) as first:
        assert first.stale is None
        record = read_driver(tmp_path)
        assert (record.host, record.pid) == (HOST, os.getpid()) and record.alive()
        # flock locks belong to open files: a second one conflicts even in this process
        with pytest.raises(CollabError) as err:
            DriverLock(tmp_path).acquire()
        message = str(err.value)
        assert f"pid {os.getpid()} on host {HOST}" in message
        assert f"holds the lock {tmp_path / DRIVER_LOCK}" in message and "rerun" in message
        with pytest.raises(CollabError, match=f"pid {os.getpid()} on host {HOST}"):
            DriverLock.check(tmp_path)
    assert read_driver(tmp_path) is None  # emptied: nothing stale left behind
    DriverLock.check(tmp_path)
    with DriverLock(tmp_path) as again:
        assert again.stale is None


def test_a_dead_drivers_record_is_stale_and_the_next_driver_takes_over(tmp_path):
    left = write_record(tmp_path, pid=dead_pid())
    assert read_driver(tmp_path) == left and not left.alive()
    DriverLock.check(tmp_path)
    with DriverLock(tmp_path) as lock:
        assert lock.stale == left
        assert read_driver(tmp_path).pid == os.getpid()


def test_a_record_of_another_host_counts_while_its_heartbeat_is_fresh(tmp_path):
    # flock granted, but it may not reach across hosts on a network filesystem
    write_record(tmp_path, host="elsewhere", pid=4242)
    with pytest.raises(CollabError, match="pid 4242 on host elsewhere.*flock does not show it"):
        DriverLock(tmp_path).acquire()
    with pytest.raises(CollabError, match="pid 4242 on host elsewhere"):
        DriverLock.check(tmp_path)
    old = time.time() - status_module.HEARTBEAT_STALE_S - 5
    left = write_record(tmp_path, host="elsewhere", pid=4242, heartbeat=old)
    with DriverLock(tmp_path) as lock:
        assert lock.stale == left


def test_without_flock_the_record_still_refuses_a_live_driver_of_this_host(tmp_path, monkeypatch):
    def no_flock(fd, mode):
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(status_module.fcntl, "flock", no_flock)
    parent = os.getppid()
    write_record(tmp_path, pid=parent, pid_start=status_module._start_time(parent))
    with pytest.raises(CollabError, match=f"pid {parent} on host {HOST}"):
        DriverLock(tmp_path).acquire()
    # a reused pid is not the driver: its start time differs
    write_record(tmp_path, pid=parent, pid_start=1)
    with DriverLock(tmp_path) as lock:
        assert lock.stale is not None and lock.stale.pid == parent


def test_status_table_names_the_live_driver_and_a_gone_one(tmp_path):
    (run,) = expand(GridSpec(tasks=["vmas/balance"], algorithms=["mappo"], variants=["c"]))
    status = SweepStatus.load(tmp_path)
    status.add([run])
    status.save()
    with DriverLock(tmp_path):
        assert f"driver: pid {os.getpid()} on host {HOST} (started " in format_table(status)
        assert format_table(status).endswith(", running")
    assert "driver:" not in format_table(status)
    pid = dead_pid()
    write_record(tmp_path, pid=pid)
    assert f"driver: pid {pid} on host {HOST}" in format_table(status)
    assert "gone; its lock is free, the next run takes over" in format_table(status)


def run_driver(command: list[str], timeout: float) -> tuple[int, int, str]:
    """Run a driver to its end: its pid, exit status and stderr."""
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        _, err = proc.communicate(timeout=timeout)
    finally:
        proc.kill()
        proc.wait()
    return proc.pid, proc.returncode, err


@pytest.mark.heavy
@pytest.mark.timeout(300)
def test_two_real_drivers_the_second_is_refused_and_a_killed_ones_lock_is_taken_over(
    tmp_path, capsys
):
    grid = {
        "tasks": ["vmas/balance"],
        "algorithms": ["mappo"],
        "variants": ["none", "c"],
        "experiment": "smoke",
        # 30 iterations a run: the refused second driver's start (20 s and more on a loaded
        # machine) must end before the first driver's second run does, and once that run has
        # its first checkpoint, 29 iterations are left to kill its driver in. With 10, a
        # loaded machine saw both runs end before the second driver was refused.
        "overrides": ["experiment.max_n_iters=30", "experiment.evaluation=false"],
        "checkpoint_interval": 200,
    }
    grid_file = tmp_path / "grid.yaml"
    grid_file.write_text(yaml.safe_dump(grid))
    sweep = tmp_path / "sweep"
    command = [COLLAB, "benchmark", "run", str(grid_file), "--out", str(sweep)]
    command += ["--executor", "local", "--no-progress"]
    first_run, second_run = expand(GridSpec.from_dict(grid))
    files = [RunFiles.of(sweep, r.run_id) for r in (first_run, second_run)]

    first_err = tmp_path / "first-driver.err"

    def what_happened() -> str:
        """The first driver's exit status and stderr and the runs' logs, for a failure."""
        logs = [f"{f.log}:\n{f.log.read_text()[-2000:]}" for f in files if f.log.is_file()]
        return "\n".join(
            [f"first driver: exit {first.poll()}, stderr:", first_err.read_text()[-2000:], *logs]
        )

    with open(first_err, "w") as err_file:
        first = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=err_file)
    try:
        wait_for(lambda: files[0].read_attempts(), 120, "the first driver's first run")
        assert read_driver(sweep).pid == first.pid

        second, code, err = run_driver(command, 120)
        assert code == 2, err[-2000:]
        assert f"in use by another driver: pid {first.pid} on host {HOST}" in err
        assert str(sweep / DRIVER_LOCK) in err

        # Kill the first driver part way through its second run: the first run is done.
        def second_run_part_way() -> str | None:
            if files[1].result.is_file():
                return "ended"
            return "part way" if files[1].checkpoint_frames() >= 200 else None

        try:
            reached = wait_for(second_run_part_way, 120, "the second run's first checkpoint")
        except TimeoutError as timeout:
            raise AssertionError(f"{timeout}\n{what_happened()}") from None
        assert reached == "part way", f"the second run ended unkilled:\n{what_happened()}"
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait()
    assert files[0].result.is_file() and not files[1].result.is_file()
    before = [f.read_attempts() for f in files]
    assert {a["pid"] for attempts in before for a in attempts} == {first.pid}  # none of #2's

    # The dead driver's record is left, but its flock went with it.
    left = read_driver(sweep)
    assert left.pid == first.pid and not left.alive()
    assert main(["status", str(sweep)]) == 0
    table = capsys.readouterr().out
    assert f"driver: pid {first.pid} on host {HOST}" in table
    assert "gone; its lock is free, the next run takes over" in table

    third, code, err = run_driver(command, 200)
    assert code == 0, err[-3000:]
    assert f"names driver pid {first.pid} on host {HOST}" in err
    assert "which is gone; its lock was free, taking over" in err
    assert read_driver(sweep) is None

    assert all(r.state == "done" for r in SweepStatus.load(sweep).runs.values())
    done_first, resumed = (f.read_attempts() for f in files)
    assert done_first == before[0]  # done: not run again
    assert [a["pid"] for a in resumed] == [first.pid, third]  # never the refused second
    assert resumed[1]["resumed_from"] >= 200
    for f in files:
        (folder,) = find_runs(f.folder)
        steps, _ = read_scalar(folder, "counters_total_frames")
        assert steps.tolist() == list(range(30))  # each iteration once
