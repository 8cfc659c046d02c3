"""The sequential executor, and what every executor shares: resume, skip, failures, Ctrl-C."""

from __future__ import annotations

import io
import json
import os
import shutil
from pathlib import Path

import pytest

from collabmarl.atomic import DiskFull
from collabmarl.errors import CollabError
from collabmarl.experiment.build import train
from collabmarl.runs import EVAL_FILE, checkpoint_frames, checkpoints, find_runs, read_scalar
from collabmarl.sweep import executors, worker
from collabmarl.sweep.executors import LocalExecutor
from collabmarl.sweep.grid import GridSpec, expand
from collabmarl.sweep.runner import run_sweep
from collabmarl.sweep.status import RunFiles, SweepStatus, read_json
from collabmarl.sweep.worker import resume_point


def grid(**changes) -> GridSpec:
    values = dict(
        tasks=["vmas/wheel"],
        algorithms=["mappo"],
        variants=["none", "c"],
        seeds=[0],
        experiment="smoke",
        checkpoint_interval=200,
    )
    values.update(changes)
    return GridSpec(**values)


def test_local_sweep_runs_in_process_and_a_rerun_skips_done_runs(tmp_path):
    g = grid()
    status = run_sweep(g, tmp_path, LocalExecutor(), progress=False)
    assert status.counts()["done"] == 2
    results = {r.run_id: read_json(RunFiles.of(tmp_path, r.run_id).result) for r in expand(g)}
    for run in expand(g):
        (attempt,) = RunFiles.of(tmp_path, run.run_id).read_attempts()
        assert attempt["pid"] == os.getpid()
    again = run_sweep(g, tmp_path, LocalExecutor(), progress=False)
    assert again.counts()["done"] == 2
    for run in expand(g):
        files = RunFiles.of(tmp_path, run.run_id)
        assert len(files.read_attempts()) == 1
        assert read_json(files.result) == results[run.run_id]
    assert len(find_runs(tmp_path)) == 2


def test_a_moved_sweep_folder_finds_its_run_folders_and_skips_its_done_runs(tmp_path):
    g = grid(variants=["none"])
    (run,) = expand(g)
    here, there = tmp_path / "here", tmp_path / "there"
    run_sweep(g, here, LocalExecutor(), progress=False)
    shutil.move(here, there)
    status = SweepStatus.load(there)
    status.sync()
    (folder,) = find_runs(there)
    assert status.run_folder(run.run_id) == folder.resolve()
    again = run_sweep(g, there, LocalExecutor(), progress=False)
    assert again.runs[run.run_id].attempts == 1  # done where it was: not run again
    assert again.run_folder(run.run_id) == folder.resolve()


def test_unfinished_run_resumes_and_keeps_its_history_once(tmp_path):
    g = grid(variants=["c"], overrides=["experiment.max_n_iters=4"], checkpoint_interval=400)
    (run,) = expand(g)
    files = RunFiles.of(tmp_path, run.run_id)
    # An earlier sitting that stopped after 3 iterations, its last checkpoint at 400 frames:
    # iteration 2 was logged but is lost, and will be trained again.
    earlier = [
        "experiment.max_n_iters=3" if o == "experiment.max_n_iters=4" else o
        for o in run.train_overrides(files.folder)
    ]
    train([*earlier, "experiment.checkpoint_at_end=false"])
    (folder,) = find_runs(files.folder)
    assert read_scalar(folder, "counters_iter")[0].tolist() == [0, 1, 2]

    status = run_sweep(g, tmp_path, LocalExecutor(), progress=False)
    row = status.runs[run.run_id]
    assert (row.state, row.resumed_from, row.frames) == ("done", 400, 800)
    result = read_json(files.result)
    assert (result["start_iter"], result["iters"]) == (2, 4)
    assert find_runs(files.folder) == [folder]
    assert read_scalar(folder, "counters_iter")[0].tolist() == [0, 1, 2, 3]
    data = json.loads((folder / f"{folder.name}.json").read_text())
    (run_data,) = data["vmas"]["wheel"]["c-mappo"].values()
    frames = sorted(v["step_count"] for k, v in run_data.items() if k.startswith("step_"))
    assert frames == [200, 400, 600, 800]  # evaluations before the checkpoint are kept


def test_resume_point_drops_starts_without_checkpoints_and_sets_bad_checkpoints_aside(tmp_path):
    (run,) = expand(grid(variants=["none"], overrides=["experiment.max_n_iters=2"]))
    folder = RunFiles.of(tmp_path, run.run_id).folder
    assert resume_point(folder) is None
    train(run.train_overrides(folder))
    (done,) = find_runs(folder)
    stale = folder / "mappo_wheel_mlp__dead_00"
    stale.mkdir()
    (stale / "config.pkl").write_bytes(b"")
    checkpoint, state, aside = resume_point(folder)
    assert not stale.exists() and aside == ()
    assert checkpoint == done / "checkpoints" / "checkpoint_400.pt"
    assert state == {"total_frames": 400, "n_iters_performed": 2}
    checkpoint.write_bytes(b"cut off mid-write")
    checkpoint, state, ((bad, moved),) = resume_point(folder)
    assert checkpoint.name == "checkpoint_200.pt" and state["n_iters_performed"] == 1
    assert bad.path.name == "checkpoint_400.pt" and moved.name == "checkpoint_400.pt.damaged"
    assert not list(done.glob("checkpoints/.*"))  # checkpoints are renamed into place
    # A folder whose only checkpoint does not load is not a start that got nowhere: it is
    # refused, kept as it is, and not started again from frame 0.
    killed = folder / "mappo_wheel_mlp__dead_01"
    (killed / "checkpoints").mkdir(parents=True)
    (killed / "config.pkl").write_bytes(b"")
    (killed / "checkpoints" / "checkpoint_200.pt").write_bytes(b"cut off")
    with pytest.raises(CollabError, match=r"no checkpoint of run .*dead_01 passes its check"):
        resume_point(folder)
    assert (killed / "checkpoints" / "checkpoint_200.pt").read_bytes() == b"cut off"


def test_failed_run_is_recorded_and_the_others_finish(tmp_path):
    g = grid(
        tasks=["vmas/wheel", "vmas/balance"],
        variants=["c"],
        task_overrides={"vmas/wheel": ["coalition.layout=[0,1]"]},
    )
    status = run_sweep(g, tmp_path, LocalExecutor(), progress=False)
    states = {r.task: r.state for r in status.runs.values()}
    assert states == {"vmas/wheel": "failed", "vmas/balance": "done"}
    wheel = next(r for r in status.runs.values() if r.task == "vmas/wheel")
    assert "Traceback" in wheel.error and "has 2 labels but group 'agents' has 4" in wheel.error
    log = (RunFiles.of(tmp_path, wheel.run_id).log).read_text()
    assert "has 2 labels" in log
    # --skip-failed leaves it failed; the default runs it again
    kept = run_sweep(g, tmp_path, LocalExecutor(), retry_failed=False, progress=False)
    assert kept.runs[wheel.run_id].attempts == 1
    retried = run_sweep(g, tmp_path, LocalExecutor(), progress=False)
    assert retried.runs[wheel.run_id].attempts == 2


def test_a_run_whose_loss_turns_nan_fails_as_diverged_before_a_nan_checkpoint(tmp_path):
    # An absurd learning rate without gradient clipping makes the losses NaN in the first
    # iteration: the run stops there, rather than at VMAS's assert on the NaN actions next.
    g = grid(variants=["none"], overrides=["experiment.lr=1e30", "experiment.clip_grad_norm=false",
                                           "experiment.max_n_iters=3"])  # fmt: skip
    status = run_sweep(g, tmp_path, LocalExecutor(), progress=False)
    (run,) = expand(g)
    found = status.runs[run.run_id]
    assert found.state == "failed"
    last = found.error.strip().splitlines()[-1]
    assert last.startswith(
        "collabmarl.experiment.collab.Diverged: training diverged in the "
        "iteration that reached 200 frames (step 0 of the run's scalars): "
    )
    assert "loss_objective" in last and "it has no checkpoint" in last
    (folder,) = find_runs(RunFiles.of(tmp_path, run.run_id).folder)
    assert checkpoints(folder) == []


def test_a_diverged_run_is_evaluated_at_the_checkpoints_it_reached(tmp_path, monkeypatch):
    """A run that diverges after some of the grid's frames still has a score at each of them."""
    from collabmarl.experiment.collab import CollabExperiment, Diverged

    def diverge_in_the_third_iteration(experiment, training_td, group):
        if experiment.n_iters_performed == 2:
            raise Diverged("training diverged in the iteration that reached 600 frames")

    monkeypatch.setattr(CollabExperiment, "_on_train_end", diverge_in_the_third_iteration)
    g = grid(variants=["none"], overrides=["experiment.max_n_iters=5"], evaluate_episodes=2,
             keep_checkpoints=[200, 800])  # fmt: skip
    status = run_sweep(g, tmp_path, LocalExecutor(), progress=False)
    (run,) = expand(g)
    record = read_json(RunFiles.of(tmp_path, run.run_id).result)
    assert status.runs[run.run_id].state == "failed" and record["state"] == "failed"
    assert record["diverged"] == "training diverged in the iteration that reached 600 frames"
    assert "evaluation_error" not in record and record["eval_return"] is not None
    (folder,) = find_runs(RunFiles.of(tmp_path, run.run_id).folder)
    evaluation = json.loads((folder / EVAL_FILE).read_text())
    assert evaluation["frames"] == 400 and set(evaluation["checkpoints"]) == {"200"}
    # the frames it reached are kept, with its last checkpoint; 800 was never reached
    assert [p.name for p in checkpoints(folder)] == ["checkpoint_400.pt", "checkpoint_200.pt"]


def test_a_scored_run_without_checkpoints_is_not_started_afresh_over_its_scores(
    tmp_path, monkeypatch
):
    """A diverged run copied without its checkpoints (a committed study) keeps its folder."""
    from collabmarl.experiment.collab import CollabExperiment, Diverged

    def diverge_in_the_second_iteration(experiment, training_td, group):
        if experiment.n_iters_performed == 1:
            raise Diverged("training diverged in the iteration that reached 400 frames")

    monkeypatch.setattr(CollabExperiment, "_on_train_end", diverge_in_the_second_iteration)
    g = grid(variants=["none"], overrides=["experiment.max_n_iters=3"], evaluate_episodes=2)
    (run,) = expand(g)
    files = RunFiles.of(tmp_path, run.run_id)
    run_sweep(g, tmp_path, LocalExecutor(), progress=False)
    (folder,) = find_runs(files.folder)
    for checkpoint in checkpoints(folder):
        checkpoint.unlink()
    record = read_json(files.result)

    out = io.StringIO()
    again = run_sweep(g, tmp_path, LocalExecutor(), progress=False, stream=out)
    assert f"1 run(s) to run again are left as they are ({run.run_id})" in out.getvalue()
    assert again.runs[run.run_id].state == "failed" and again.runs[run.run_id].attempts == 1
    assert read_json(files.result) == record and (folder / EVAL_FILE).exists()
    with pytest.raises(CollabError, match="holds scores .* but no checkpoint to resume from"):
        resume_point(files.folder)
    assert find_runs(files.folder) == [folder]


def test_a_grid_evaluates_each_run_and_keeps_its_final_checkpoint_after_the_evaluation(
    tmp_path, monkeypatch
):
    g = grid(
        variants=["c"], overrides=["experiment.max_n_iters=3"],
        evaluate_episodes=2, keep_checkpoints="final",
    )  # fmt: skip
    (run,) = expand(g)
    files = RunFiles.of(tmp_path, run.run_id)

    def broken(folder, episodes, **_):
        raise CollabError("the evaluation env would not build")

    # An evaluation that fails deletes nothing: the run is failed, with every checkpoint.
    monkeypatch.setattr(worker, "evaluate_run", broken)
    status = run_sweep(g, tmp_path, LocalExecutor(), progress=False)
    assert status.runs[run.run_id].state == "failed"
    assert "the evaluation env would not build" in status.runs[run.run_id].error
    (folder,) = find_runs(tmp_path)
    kept = [p.name for p in checkpoints(folder)]
    assert kept[0] == "checkpoint_600.pt" and len(kept) > 1  # BenchMARL keeps the newest 3 saves
    assert not (folder / EVAL_FILE).exists()

    # The next sitting resumes at the end, trains nothing, evaluates, then prunes.
    monkeypatch.undo()
    status = run_sweep(g, tmp_path, LocalExecutor(), progress=False)
    assert status.runs[run.run_id].state == "done"
    assert [p.name for p in checkpoints(folder)] == ["checkpoint_600.pt"]
    evaluation = read_json(folder / EVAL_FILE)
    assert evaluation["checkpoint"] == "checkpoints/checkpoint_600.pt"
    assert len(evaluation["returns"]) == 2
    result = read_json(files.result)
    assert result["eval_return"] == evaluation["mean_return"] and result["eval_s"] > 0
    assert [a["resumed_from"] for a in files.read_attempts()] == [None, 600]
    assert read_scalar(folder, "counters_iter")[0].tolist() == [0, 1, 2]


def test_a_list_of_frames_keeps_and_evaluates_those_checkpoints_and_the_final_one(
    tmp_path, monkeypatch
):
    # BenchMARL alone keeps the newest 3 (600, 800, 1000); the list keeps 200 and 600 too.
    from collabmarl.experiment.collab import CollabExperiment

    held = []
    save = CollabExperiment._save_experiment

    def save_and_look(experiment):
        save(experiment)
        held.append([checkpoint_frames(p) for p in checkpoints(experiment.folder_name)])

    monkeypatch.setattr(CollabExperiment, "_save_experiment", save_and_look)
    g = grid(
        variants=["none"], overrides=["experiment.max_n_iters=5"],
        evaluate_episodes=2, keep_checkpoints=[600, 200],
    )  # fmt: skip
    assert g.keep_checkpoints == [200, 600]
    status = run_sweep(g, tmp_path, LocalExecutor(), progress=False)
    assert status.counts()["done"] == 1
    # each of the others goes once a newer one is written, so that after each save the run
    # holds the listed ones it has passed and its newest (BenchMARL writes the last twice: at
    # its interval and at the end)
    assert held == [[200], [400, 200], [600, 200], [800, 600, 200]] + [[1000, 600, 200]] * 2
    (folder,) = find_runs(tmp_path)
    names = [p.name for p in checkpoints(folder)]
    assert names == ["checkpoint_1000.pt", "checkpoint_600.pt", "checkpoint_200.pt"]
    evaluation = read_json(folder / EVAL_FILE)
    assert evaluation["checkpoint"] == "checkpoints/checkpoint_1000.pt"
    assert evaluation["frames"] == 1000
    earlier = evaluation["checkpoints"]
    assert sorted(earlier) == ["200", "600"]
    for frames, entry in earlier.items():
        assert entry["checkpoint"] == f"checkpoints/checkpoint_{frames}.pt"
        assert entry["frames"] == int(frames) and len(entry["returns"]) == 2


def test_a_checkpoint_that_fails_to_write_deletes_none_of_the_older_ones(tmp_path, monkeypatch):
    """The newest checkpoint, unlisted, goes only once a newer one is in place: a full disk on
    the next write leaves it, and the next sitting resumes from it."""
    import errno

    import torch

    written = []
    save = torch.save

    def third_checkpoint_fills_the_disk(obj, f, *args, **kwargs):
        if Path(f).name.startswith(".checkpoint_"):
            written.append(Path(f).name)
            if len(written) == 3:
                raise OSError(errno.ENOSPC, "No space left on device")
        return save(obj, f, *args, **kwargs)

    monkeypatch.setattr(torch, "save", third_checkpoint_fills_the_disk)
    g = grid(variants=["none"], overrides=["experiment.max_n_iters=5"], evaluate_episodes=2,
             keep_checkpoints=[600])  # fmt: skip
    (run,) = expand(g)
    with pytest.raises(DiskFull, match="writing a checkpoint to .*checkpoint_600.pt failed"):
        run_sweep(g, tmp_path, LocalExecutor(), progress=False)
    assert read_json(RunFiles.of(tmp_path, run.run_id).result)["state"] == "pending"
    (folder,) = find_runs(tmp_path)
    assert [p.name for p in checkpoints(folder)] == ["checkpoint_400.pt"]

    monkeypatch.undo()
    assert run_sweep(g, tmp_path, LocalExecutor(), progress=False).counts()["done"] == 1
    assert [p.name for p in checkpoints(folder)] == ["checkpoint_1000.pt", "checkpoint_600.pt"]
    assert [a["resumed_from"] for a in RunFiles.of(tmp_path, run.run_id).read_attempts()] == [
        None, 400
    ]  # fmt: skip


def test_a_list_of_frames_past_a_runs_budget_is_refused_before_anything_runs(tmp_path):
    g = grid(variants=["none"], keep_checkpoints=[400])  # the smoke preset trains 200 frames
    with pytest.raises(CollabError, match="lists 400 frames, past run .* budget of 200"):
        run_sweep(g, tmp_path, LocalExecutor(), progress=False)
    assert not (tmp_path / "runs").exists()


def test_keep_checkpoints_none_leaves_the_evaluation_and_no_checkpoint(tmp_path):
    g = grid(variants=["none"], evaluate_episodes=2, keep_checkpoints="none")
    status = run_sweep(g, tmp_path, LocalExecutor(), progress=False)
    assert status.counts()["done"] == 1
    (folder,) = find_runs(tmp_path)
    assert checkpoints(folder) == []
    assert len(read_json(folder / EVAL_FILE)["returns"]) == 2


def test_ctrl_c_leaves_unfinished_runs_pending_and_the_next_sitting_finishes(tmp_path, monkeypatch):
    g = grid()
    first, second = expand(g)
    real = executors.execute_run

    def interrupted(run, job):
        if run.run_id == second.run_id:
            raise KeyboardInterrupt
        return real(run, job)

    monkeypatch.setattr(executors, "execute_run", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(g, tmp_path, LocalExecutor(), progress=False)
    saved = read_json(Path(tmp_path) / "status.json")
    assert [r["state"] for r in saved["runs"]] == ["done", "pending"]
    monkeypatch.setattr(executors, "execute_run", real)
    status = run_sweep(g, tmp_path, LocalExecutor(), progress=False)
    assert status.counts()["done"] == 2
    assert len(RunFiles.of(tmp_path, first.run_id).read_attempts()) == 1


def test_progress_display_shows_runs_and_frames(tmp_path):
    import io

    stream = io.StringIO()
    run_sweep(grid(variants=["none"]), tmp_path, LocalExecutor(), stream=stream)
    text = stream.getvalue()
    assert "200/200" in text and "runs 1/1 done, 0 running, 0 pending, 0 failed" in text


def test_named_variant_names_the_run_id_and_benchmarl_outputs(tmp_path):
    g = grid(variants=[{"coalition": "c", "layout": "single", "name": "c1-{algorithm}"}])
    (run,) = expand(g)
    assert run.run_id.startswith("c1-mappo_wheel_s0_")
    run_sweep(g, tmp_path, LocalExecutor(), progress=False)
    (folder,) = find_runs(tmp_path)
    assert folder.parent.name == run.run_id and folder.name.startswith("c1-mappo_wheel_mlp")
    data = json.loads((folder / f"{folder.name}.json").read_text())
    assert list(data["vmas"]["wheel"]) == ["c1-mappo"]
