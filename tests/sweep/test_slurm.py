"""``collab benchmark run --executor slurm`` against a real Slurm: Debian's slurm-wlm and munge,
one node on this machine, in a network namespace of its own
(:class:`~collabmarl.sweep.local_slurm.NamespacedSlurm`). The driver and every Slurm client run
in that namespace; the tests check that no daemon listens outside it.

The fast tests need no cluster: the time limits, the records, the refusals that come before
any Slurm command, and a controller that does not answer.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path

import pytest
import yaml

from collabmarl.cli import main
from collabmarl.errors import CollabError
from collabmarl.runs import find_runs, read_scalar
from collabmarl.sweep.grid import RunSpec, expand, load_grid
from collabmarl.sweep.local_cluster import wait_for
from collabmarl.sweep.local_slurm import PROGRAMS, NamespacedSlurm
from collabmarl.sweep.slurm import (
    QueuedJob,
    SlurmOptions,
    SlurmRecord,
    job_name,
    job_result,
    job_states,
    measured_iteration_s,
    parse_time,
    script_text,
)
from collabmarl.sweep.status import RunFiles, SweepStatus, read_json
from collabmarl.sweep.worker import Job

COLLAB = str(Path(sys.executable).with_name("collab"))
HELD = "launch failed requeued held"
"""``squeue %r`` of a job its node could not start, as slurm-wlm 22.05 prints it."""
needs_slurm = pytest.mark.skipif(
    any(shutil.which(p) is None for p in PROGRAMS) or os.geteuid() != 0,
    reason="needs root and Debian's slurm-wlm and munge (.ci/run installs them)",
)


# -- no cluster ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "seconds"),
    [("5", 300), ("5:30", 330), ("1:02:03", 3723), ("2-3", 2 * 86400 + 3 * 3600),
     ("1-0:10", 86400 + 600), ("1-0:0:7", 86407), ("unlimited", float("inf"))],
)  # fmt: skip
def test_slurm_time_limits_parse_as_sbatch_reads_them(text, seconds):
    assert parse_time(text) == seconds


@pytest.mark.parametrize("text", ["", "1h", "1:2:3:4", "-5", "1-", "1.5"])
def test_a_time_limit_slurm_does_not_read_is_refused_with_its_forms(text):
    with pytest.raises(CollabError, match="not a Slurm time limit; use MM, MM:SS, HH:MM:SS"):
        parse_time(text)


def test_a_time_warning_not_shorter_than_the_time_limit_is_refused():
    assert SlurmOptions(time="3", warn_s=120).warn_s == 120  # 180 s: warned 60 s in
    with pytest.raises(CollabError, match=r"--time-warning=120 s is not shorter than --time=2"):
        SlurmOptions(time="2", warn_s=120)
    with pytest.raises(CollabError, match=r"--time-warning=0 must be at least 1 second"):
        SlurmOptions(warn_s=0)


def test_a_record_gives_back_the_run_and_the_sitting_it_was_submitted_with(tmp_path):
    (run,) = expand(load_grid("smoke"))[:1]
    job = Job(sweep_dir=str(tmp_path), session="s1", evaluate_episodes=3,
              keep_checkpoints=(200, 400), trust_run=True)  # fmt: skip
    from dataclasses import asdict

    record = SlurmRecord("17", 1.0, "s1", asdict(run), asdict(job))
    record.write(tmp_path)
    back = SlurmRecord.read(tmp_path)
    assert back is not None
    assert back.run_spec() == run and back.run_spec().run_id == run.run_id
    # The file says trust_run (anyone who can write the sweep folder can): it is not obeyed.
    assert back.job["trust_run"] is True
    assert back.job_settings(trust_run=False) == replace(job, trust_run=False)
    assert back.job_settings(trust_run=True) == job
    (tmp_path / "slurm.json").write_text('{"job_id": "1"}')  # torn or foreign: no record
    assert SlurmRecord.read(tmp_path) is None


def test_the_trust_opt_in_travels_in_the_jobs_script_not_in_its_record(tmp_path, monkeypatch):
    import collabmarl.slurm_job as slurm_job
    import collabmarl.sweep.slurm_executor as slurm_executor

    folder = tmp_path / "run a"
    job = "exec /venv/bin/python -m collabmarl.slurm_job"
    last = [script_text("/venv/bin/python", folder, trust_run=t).splitlines()[-1] for t in (0, 1)]
    assert last == [f"{job} '{folder}'", f"{job} --trust-run '{folder}'"]
    seen = []

    def run_job(folder, warned, *, trust_run):
        seen.append((folder, trust_run))
        return 0

    monkeypatch.setattr(slurm_executor, "run_job", run_job)
    assert slurm_job.main([str(tmp_path)]) == 0
    assert slurm_job.main(["--trust-run", str(tmp_path)]) == 0
    assert seen == [(str(tmp_path), False), (str(tmp_path), True)]


def test_a_jobs_result_is_the_one_its_own_attempt_wrote_whatever_the_clocks_say(tmp_path):
    files = RunFiles.of(tmp_path, "r")
    record = SlurmRecord("42", submitted=1000.0, session="s", run={}, job={})
    # the node's clock is behind the driver's: its attempt starts "before" the submission
    files.append_attempt({"session": "s", "start": 990.0, "slurm_job": "42"})
    files.write_result({"start": 990.0, "state": "done"})
    assert job_result(record, files)["state"] == "done"
    files.append_attempt({"session": "s", "start": 2000.0, "slurm_job": "43"})  # another job's
    assert job_result(record, files) is None


def _attempt(files: RunFiles, start: float, start_iter: int, iters: int, at: float) -> None:
    files.append_attempt({"session": "s", "start": start, "start_iter": start_iter})
    files.progress.write_text(json.dumps({"frames": iters * 200, "iters": iters, "time": at}))


def test_iteration_time_is_measured_from_the_runs_own_files_or_its_task_and_algorithm(tmp_path):
    runs = expand(load_grid("smoke"))  # balance and wheel, none and c
    balance, c_balance, wheel, _ = runs
    _attempt(RunFiles.of(tmp_path, balance.run_id), 100.0, 2, 6, 140.0)  # 4 iters in 40 s
    _attempt(RunFiles.of(tmp_path, wheel.run_id), 100.0, 0, 0, 100.0)  # nothing done yet
    measured = measured_iteration_s(tmp_path, runs)
    assert measured == {balance.run_id: 10.0, c_balance.run_id: 10.0}


def test_slurm_options_without_the_slurm_executor_are_refused(tmp_path, capsys):
    code = main(["benchmark", "run", "smoke", "--out", str(tmp_path / "s"), "--partition", "gpu",
                 "--executor", "local"])  # fmt: skip
    assert code == 2
    assert "--partition set Slurm's sbatch; they need --executor slurm" in capsys.readouterr().err
    assert not (tmp_path / "s" / "runs").exists()


def test_without_sbatch_on_path_nothing_is_submitted(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    code = main(["benchmark", "run", "smoke", "--out", str(tmp_path / "s"), "--executor", "slurm"])
    assert code == 2
    err = capsys.readouterr().err
    assert "needs Slurm's sbatch, which is not on PATH" in err and "module load slurm" in err
    assert not (tmp_path / "s" / "runs").exists()


@needs_slurm
def test_a_controller_that_does_not_answer_submits_nothing(tmp_path, monkeypatch, capsys):
    # The test cluster's config, with no daemon started: nothing listens at its address.
    cluster = NamespacedSlurm(tmp_path / "cluster")
    cluster.folder.mkdir()
    cluster.conf.write_text(cluster._config())
    monkeypatch.setenv("SLURM_CONF", str(cluster.conf))
    code = main(["benchmark", "run", "smoke", "--out", str(tmp_path / "s"), "--executor", "slurm"])
    assert code == 2
    err = capsys.readouterr().err
    assert "the Slurm controller does not answer (scontrol ping: " in err and "DOWN" in err
    assert not (tmp_path / "s" / "runs").exists()


def test_status_shows_the_last_seen_job_state_when_squeue_is_not_there(tmp_path, monkeypatch):
    (run,) = expand(load_grid("smoke"))[:1]
    folder = RunFiles.of(tmp_path, run.run_id).folder
    folder.mkdir(parents=True)
    SlurmRecord("42", 1.0, "s", {}, {}, state="CANCELLED").write(folder)
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    assert job_states(tmp_path, [run.run_id, "other"]) == {run.run_id: "42 CANCELLED (last seen)"}


def test_status_marks_a_job_that_squeue_no_longer_lists_as_last_seen(tmp_path, monkeypatch):
    import collabmarl.sweep.slurm as slurm_module

    (run,) = expand(load_grid("smoke"))[:1]
    folder = RunFiles.of(tmp_path, run.run_id).folder
    folder.mkdir(parents=True)
    SlurmRecord("42", 1.0, "s", {}, {}, state="RUNNING").write(folder)
    monkeypatch.setattr(slurm_module.shutil, "which", lambda name: f"/usr/bin/{name}")
    monkeypatch.setattr(slurm_module, "queue", lambda: {"42": QueuedJob("COMPLETING", "x")})
    assert job_states(tmp_path, [run.run_id]) == {run.run_id: "42 COMPLETING"}
    monkeypatch.setattr(slurm_module, "queue", lambda: {"42": QueuedJob("PENDING", "x", HELD)})
    assert job_states(tmp_path, [run.run_id]) == {run.run_id: f"42 PENDING ({HELD})"}
    monkeypatch.setattr(slurm_module, "queue", lambda: {"7": QueuedJob("RUNNING", "x")})
    assert job_states(tmp_path, [run.run_id]) == {run.run_id: "42 RUNNING (last seen)"}


def test_a_job_that_failed_to_launch_is_cancelled_and_resubmitted_then_fails(tmp_path, monkeypatch):
    """Slurm holds a job its node could not start, PENDING for ever: the driver cancels it and
    tries again, and after its retries the run fails, naming the reason."""
    import collabmarl.sweep.slurm_executor as slurm_executor

    (run,) = expand(load_grid("smoke"))[:1]
    jobs: dict[str, QueuedJob] = {}
    cancelled = []

    def submit(self, run, job, *, tries):
        job_id = str(len(jobs) + 1)
        jobs[job_id] = QueuedJob("PENDING", job_name(job.sweep_dir, run.run_id), HELD)
        return SlurmRecord(job_id, time.time(), job.session, asdict(run), {}, tries=tries)

    def scancel(command, check=True):
        assert command[0] == "scancel" and not check
        cancelled.append(command[1])
        jobs[command[1]] = jobs[command[1]]._replace(state="CANCELLED", reason="None")

    monkeypatch.setattr(slurm_executor, "queue", lambda: dict(jobs))
    monkeypatch.setattr(slurm_executor, "slurm", scancel)
    monkeypatch.setattr(slurm_executor.SlurmExecutor, "_submit", submit)
    notes = io.StringIO()
    executor = slurm_executor.SlurmExecutor(max_retries=2, poll_s=0.0, stream=notes)
    ((ran, result),) = executor.run([run], Job(sweep_dir=str(tmp_path), session="s"))
    assert ran == run and cancelled == ["1", "2", "3"]  # none left held
    assert result["state"] == "failed"
    assert f"Slurm job 3 failed to launch ({HELD}) without a record, 3 times" in result["error"]
    assert "the slurmd log of its node says why" in result["error"]
    assert notes.getvalue().count(f"failed to launch ({HELD}) before the run ended; "
                                  "resubmitting it") == 2  # fmt: skip


# -- a real cluster -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def slurm(tmp_path_factory, procs):
    """One single-node Slurm for this module's heavy tests. Afterwards its daemons must be
    gone and its namespace deleted; while it runs, none listens in this (the host's) network
    namespace, and they do listen in their own (so the check is not empty)."""
    cluster = NamespacedSlurm(tmp_path_factory.mktemp("slurm"), cpus=2).start()
    try:
        pids = cluster.daemon_pids()
        assert set(pids) == {"munged", "slurmctld", "slurmd"}
        host_ns = os.readlink("/proc/self/ns/net")
        assert all(os.readlink(f"/proc/{pid}/ns/net") != host_ns for pid in pids.values())
        assert procs.listening(pids.values()) == {}, "a Slurm daemon listens outside its netns"
        inside = cluster.run(["cat", "/proc/net/tcp"]).stdout
        assert all(f":{port:04X} " in inside for port in (6817, 6818))  # they listen in there
        yield cluster
    finally:
        cluster.stop()
    assert not cluster.daemon_pids()
    listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    assert cluster.namespace not in listed


def _driver(slurm, *args, **popen):
    """``collab benchmark run ARGS --executor slurm`` in the cluster's namespace."""
    return subprocess.Popen(
        slurm.command([COLLAB, "benchmark", "run", *args, "--executor", "slurm",
                       "--no-progress"]),
        env=slurm.env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **popen,
    )  # fmt: skip


def _collab(slurm, *args, timeout=600):
    return subprocess.run(slurm.command([COLLAB, *args]), env=slurm.env(), capture_output=True,
                          text=True, timeout=timeout)  # fmt: skip


def _grid(path: Path, iters: int, seeds=(0,), variants=("none", "c")) -> Path:
    path.write_text(yaml.safe_dump({
        "tasks": ["vmas/balance"], "algorithms": ["mappo"], "variants": list(variants),
        "seeds": list(seeds), "experiment": "smoke", "checkpoint_interval": 200,
        "overrides": [f"experiment.max_n_iters={iters}", "experiment.evaluation=false"],
    }))  # fmt: skip
    return path


def _results(metrics):
    """A report's ``metrics.json`` without what differs between two trainings of the same runs
    in two folders: timings, run folder paths (``run``) and names (a version set's ``runs``),
    the report's arguments."""
    if isinstance(metrics, dict):
        names = isinstance(metrics.get("runs"), list) and all(
            isinstance(r, str) for r in metrics["runs"]
        )
        drop = {"run", "arguments", *(["runs"] if names else [])}
        return {k: _results(v) for k, v in metrics.items()
                if not k.endswith("_time") and k not in drop}  # fmt: skip
    if isinstance(metrics, list):
        return [_results(v) for v in metrics]
    return metrics


def _our_jobs(slurm, sweep: Path) -> list[tuple[str, str, str]]:
    """(job id, state, name) of every job of ``sweep`` that the controller knows."""
    out = slurm.run(["squeue", "-h", "-t", "all", "-o", "%i|%T|%j"]).stdout
    prefix = job_name(sweep, "")
    return [tuple(line.split("|")) for line in out.splitlines() if f"|{prefix}" in line]


@pytest.mark.heavy
@needs_slurm
@pytest.mark.timeout(900)
def test_the_smoke_grid_through_slurm_reports_as_the_local_executor(slurm, tmp_path):
    local = subprocess.run([COLLAB, "benchmark", "run", "smoke", "--out", str(tmp_path / "local"),
                            "--executor", "local", "--no-progress"],
                           capture_output=True, text=True, timeout=600)  # fmt: skip
    assert local.returncode == 0, local.stdout[-2000:] + local.stderr[-2000:]
    driver = _driver(slurm, "smoke", "--out", str(tmp_path / "slurm"))
    out, _ = driver.communicate(timeout=600)
    assert driver.returncode == 0, out[-3000:]
    status = SweepStatus.load(tmp_path / "slurm")
    assert [r.state for r in status.runs.values()] == ["done"] * 4
    jobs = _our_jobs(slurm, tmp_path / "slurm")
    assert len(jobs) == 4 and {state for _, state, _ in jobs} == {"COMPLETED"}
    shown = _collab(slurm, "benchmark", "status", str(tmp_path / "slurm")).stdout
    assert "slurm job" in shown and shown.count(" COMPLETED") == 4
    for run_id in status.runs:
        record = SlurmRecord.read(RunFiles.of(tmp_path / "slurm", run_id).folder)
        assert record is not None and record.state == "COMPLETED"
    reports = {}
    for name in ("local", "slurm"):
        made = subprocess.run([COLLAB, "report", str(tmp_path / name), "--out",
                               str(tmp_path / f"report-{name}")],
                              capture_output=True, text=True, timeout=600)  # fmt: skip
        assert made.returncode == 0, made.stderr[-2000:]
        metrics = json.loads((tmp_path / f"report-{name}" / "metrics.json").read_text())
        reports[name] = _results(metrics)
    assert reports["slurm"] == reports["local"]
    assert reports["local"]["metrics"]["balance"]["mappo"]["iqm"]  # not compared empty


@pytest.mark.heavy
@needs_slurm
@pytest.mark.timeout(900)
def test_a_requeued_job_resumes_from_its_checkpoint_and_logs_each_iteration_once(
    slurm, tmp_path, benchmark_script
):
    out = benchmark_script("slurm_requeue").requeue(tmp_path, iters=30, release=True, cluster=slurm)
    print(f"requeue: run again {out['recovery_s']:.1f} s after it, training after "
          f"{out['training_again_s']:.1f} s, {out['frames_lost']} frames lost")  # fmt: skip
    assert out["exit_code"] == 0, out["driver_log"].read_text()[-3000:]
    assert out["restarts"] == "Restarts=1"
    first, retry = RunFiles.of(out["sweep"], out["run_id"]).read_attempts()
    assert first["resumed_from"] is None and retry["resumed_from"] >= 400
    assert out["frames_lost"] == 0  # SIGTERM waited for the iteration in progress
    assert out["steps"] == list(range(30))  # each iteration logged once, none lost
    result = read_json(RunFiles.of(out["sweep"], out["run_id"]).result)
    assert (result["state"], result["iters"], result["start_iter"]) == (
        "done", 30, retry["resumed_from"] // 200)  # fmt: skip


@pytest.mark.heavy
@needs_slurm
@pytest.mark.timeout(900)
def test_a_job_warned_of_its_time_limit_checkpoints_and_requeues_itself(slurm, tmp_path):
    # A time limit of one minute, warned 50 s before: Slurm sends USR1 within the first
    # seconds (it may send it up to a minute early), so every allocation trains a little,
    # checkpoints and requeues itself. Slurm holds a requeued job back for minutes; the test
    # lets each go at once.
    grid = _grid(tmp_path / "grid.yaml", iters=1000, variants=("none",))
    sweep = tmp_path / "sweep"
    (run,) = expand(load_grid(str(grid)))
    files = RunFiles.of(sweep, run.run_id)
    driver = _driver(slurm, str(grid), "--out", str(sweep), "--time", "1", "--time-warning", "50")
    seen_states = set()

    def requeued_twice():
        record = SlurmRecord.read(files.folder)
        if record is None:
            return False
        job = slurm.run(["scontrol", "show", "job", record.job_id]).stdout
        seen_states.update(w for w in job.split() if w.startswith("JobState="))
        if "JobState=PENDING" in job and "Restarts=0" not in job:
            slurm.run(["scontrol", "update", f"JobId={record.job_id}", "StartTime=now"])
        return len(files.read_attempts()) >= 3 and record

    record = wait_for(requeued_twice, 600, "two requeues of the job")
    slurm.run(["scancel", record.job_id], check=True)
    out, _ = driver.communicate(timeout=300)
    assert driver.returncode == 0, out[-3000:]
    first, second, third, *_ = files.read_attempts()
    assert first["resumed_from"] is None
    assert 200 <= second["resumed_from"] < third["resumed_from"]  # each went on from the last
    assert "JobState=TIMEOUT" not in seen_states, seen_states
    assert len({a["pid"] for a in files.read_attempts()}) == len(files.read_attempts())
    (folder,) = find_runs(files.folder)
    steps = read_scalar(folder, "counters_total_frames")[0].tolist()
    assert steps == list(range(len(steps))) and len(steps) >= third["resumed_from"] // 200


@pytest.mark.heavy
@needs_slurm
@pytest.mark.timeout(900)
def test_a_cancelled_job_is_shown_cancelled_and_the_next_driver_resubmits_it(slurm, tmp_path):
    grid, sweep = _grid(tmp_path / "grid.yaml", iters=30), tmp_path / "sweep"
    runs = expand(load_grid(str(grid)))
    files = RunFiles.of(sweep, runs[0].run_id)
    driver = _driver(slurm, str(grid), "--out", str(sweep))
    wait_for(lambda: files.checkpoint_frames() >= 400, 300, "a checkpoint")
    record = SlurmRecord.read(files.folder)
    slurm.run(["scancel", record.job_id], check=True)
    out, _ = driver.communicate(timeout=600)
    assert driver.returncode == 0, out[-3000:]  # nothing failed: the cancelled run is pending
    status = SweepStatus.load(sweep)
    assert [status.runs[r.run_id].state for r in runs] == ["pending", "done"]
    shown = _collab(slurm, "benchmark", "status", str(sweep)).stdout
    assert f"{record.job_id} CANCELLED" in shown, shown
    cancelled_at = files.checkpoint_frames()

    again = _driver(slurm, str(grid), "--out", str(sweep))
    out, _ = again.communicate(timeout=600)
    assert again.returncode == 0, out[-3000:]
    status = SweepStatus.load(sweep)
    assert [status.runs[r.run_id].state for r in runs] == ["done", "done"]
    *_, resubmitted = files.read_attempts()
    assert resubmitted["resumed_from"] == cancelled_at >= 400
    jobs = _our_jobs(slurm, sweep)
    assert len(jobs) == 3  # two, then only the cancelled run's again
    new = SlurmRecord.read(files.folder)
    assert new.job_id != record.job_id and new.state == "COMPLETED"
    (folder,) = find_runs(files.folder)
    assert read_scalar(folder, "counters_total_frames")[0].tolist() == list(range(30))


@pytest.mark.heavy
@needs_slurm
@pytest.mark.timeout(900)
def test_a_new_driver_adopts_the_jobs_of_a_killed_one_and_submits_nothing_twice(slurm, tmp_path):
    grid, sweep = _grid(tmp_path / "grid.yaml", iters=20, seeds=(0, 1)), tmp_path / "sweep"
    runs = expand(load_grid(str(grid)))
    driver = _driver(slurm, str(grid), "--out", str(sweep), start_new_session=True)
    records = [RunFiles.of(sweep, r.run_id).folder for r in runs]
    wait_for(lambda: all(SlurmRecord.read(f) for f in records), 300, "every job submitted")
    os.killpg(driver.pid, signal.SIGKILL)
    driver.wait()
    submitted = {SlurmRecord.read(f).job_id for f in records}
    again = _driver(slurm, str(grid), "--out", str(sweep))
    out, _ = again.communicate(timeout=600)
    assert again.returncode == 0, out[-3000:]
    assert [r.state for r in SweepStatus.load(sweep).runs.values()] == ["done"] * 4
    assert {job_id for job_id, _, _ in _our_jobs(slurm, sweep)} == submitted  # none twice
    assert {SlurmRecord.read(f).job_id for f in records} == submitted
    for folder in records:
        assert len(RunFiles(folder).read_attempts()) == 1  # each ran once, in its own job


@pytest.mark.heavy
@needs_slurm
@pytest.mark.timeout(600)
def test_an_unknown_partition_or_a_time_limit_below_one_iteration_submits_nothing(slurm, tmp_path):
    sweep = tmp_path / "sweep"
    bad = _collab(slurm, "benchmark", "run", "smoke", "--out", str(sweep), "--executor", "slurm",
                  "--partition", "gpu-a100")  # fmt: skip
    assert bad.returncode == 2
    assert "--partition='gpu-a100' is not a partition of this cluster; it has debug" in bad.stderr
    # One iteration of a run measured in this sweep: 30 s, start-up included.
    run: RunSpec = expand(load_grid("smoke"))[0]
    _attempt(RunFiles.of(sweep, run.run_id), time.time() - 40, 0, 1, time.time() - 10)
    short = _collab(slurm, "benchmark", "run", "smoke", "--out", str(sweep), "--executor",
                    "slurm", "--time", "0:20", "--time-warning", "5")  # fmt: skip
    assert short.returncode == 2
    assert "--time=0:20 (20 s) is shorter than one iteration of run" in short.stderr
    assert "measured at 30 s" in short.stderr
    assert _our_jobs(slurm, sweep) == []
    assert not any(f.name == "slurm.json" for f in sweep.rglob("*"))


@pytest.mark.heavy
@needs_slurm
@pytest.mark.timeout(600)
def test_a_cluster_in_a_deep_folder_still_launches_jobs(tmp_path):
    # slurmd's spool once lay in the cluster's folder: in a test's deep tmp folder the socket
    # of a job step (<spool>/<node>_<job>.<step>) was longer than a Unix socket may be, and
    # every job failed to launch.
    folder = tmp_path / ("d" * 80)
    with NamespacedSlurm(folder) as cluster:
        assert len(str(cluster.runtime)) < 40 and folder not in cluster.runtime.parents
        job_id = cluster.run(["sbatch", "--parsable", "--wrap", "true"]).stdout.strip()
        wait_for(lambda: cluster.run(["squeue", "-h", "-t", "all", "-j", job_id, "-o", "%T"])
                 .stdout.strip() == "COMPLETED", 120, "the job to complete")  # fmt: skip
    assert not cluster.runtime.exists()
    assert (folder / "log" / "slurmd.log").is_file()  # the logs stay


@pytest.mark.heavy
@needs_slurm
@pytest.mark.timeout(600)
def test_a_run_whose_jobs_never_launch_fails_naming_slurms_reason(tmp_path):
    # A node whose spool is broken (a file where its folder should be) cannot start a job, and
    # Slurm holds each, as it did the jobs of a spool too deep for its sockets. The driver must
    # not wait for ever.
    grid, sweep = _grid(tmp_path / "grid.yaml", iters=1, variants=("none",)), tmp_path / "sweep"
    with NamespacedSlurm(tmp_path / "cluster") as cluster:
        spool = cluster.runtime / "spool"
        shutil.rmtree(spool)
        spool.write_text("not a folder")
        driver = _driver(cluster, str(grid), "--out", str(sweep), "--max-retries", "1")
        out, _ = driver.communicate(timeout=300)
        jobs = _our_jobs(cluster, sweep)
    assert driver.returncode == 1, out[-3000:]
    assert out.count(f"failed to launch ({HELD}) before the run ended; resubmitting it") == 1
    (run,) = expand(load_grid(str(grid)))
    result = read_json(RunFiles.of(sweep, run.run_id).result)
    assert result["state"] == "failed" and f"failed to launch ({HELD})" in result["error"]
    assert sorted(state for _, state, _ in jobs) == ["CANCELLED", "CANCELLED"]  # none held
