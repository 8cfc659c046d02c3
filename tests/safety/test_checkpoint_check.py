"""Checkpoints that prove themselves: each is written with a record of its size and sha256, and
checked against it before any command loads it. A resume goes on from the newest checkpoint
that passes, moving the others aside; evaluate, render and a restore refuse a damaged one by
name and write nothing; a run written before records is used unchecked, with a warning."""

from __future__ import annotations

import hashlib
import json
import shutil
import warnings
from pathlib import Path

import pytest

from collabmarl.cli import main
from collabmarl.errors import CollabError
from collabmarl.experiment.build import compose_config, train
from collabmarl.experiment.resume import load_checkpoint
from collabmarl.experiment.sources import run_source
from collabmarl.runs import (
    DamagedCheckpoint,
    UncheckedCheckpoint,
    checkpoint_frames,
    checkpoint_record,
    checkpoints,
    find_runs,
    read_scalar,
    set_aside_checkpoints,
    verify_checkpoint,
)
from collabmarl.sweep.executors import LocalExecutor
from collabmarl.sweep.grid import GridSpec, expand
from collabmarl.sweep.runner import run_sweep
from collabmarl.sweep.status import RunFiles, read_json
from collabmarl.sweep.worker import resume_point

pytestmark = pytest.mark.timeout(600)

ITERATIONS = ["experiment.max_n_iters=3", "experiment.checkpoint_interval=200",
              "experiment.checkpoint_at_end=false"]  # fmt: skip


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> Path:
    """A save folder holding one smoke run of MAPPO on balance with checkpoints at 200, 400 and
    600 frames; tests change copies of it."""
    save = tmp_path_factory.mktemp("saved") / "save"
    train(["algorithm=mappo", "task=vmas/balance", "experiment=smoke", *ITERATIONS,
           f"experiment.save_folder={save}"])  # fmt: skip
    return save


def copy(saved: Path, tmp_path: Path) -> tuple[Path, Path]:
    """A copy of the save folder, and its run folder."""
    save = tmp_path / "save"
    shutil.copytree(saved, save)
    (run,) = find_runs(save)
    return save, run


def contents(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def flip(path: Path, offset: int) -> None:
    data = bytearray(path.read_bytes())
    data[offset % len(data)] ^= 0x01
    path.write_bytes(bytes(data))


DAMAGE = {
    "flipped byte": (lambda p: flip(p, 12_345), r"its sha256 differs from its record's"),
    "flipped first byte": (lambda p: flip(p, 0), r"its sha256 differs"),
    "truncated": (lambda p: p.write_bytes(p.read_bytes()[:-1000]),
                  r"it is cut short: [\d,]+ bytes, where its record says [\d,]+"),
    "zero length": (lambda p: p.write_bytes(b""), r"it is empty: 0 bytes"),
    "longer": (lambda p: p.write_bytes(p.read_bytes() + b"\0"), r"it is longer"),
    "record missing": (lambda p: checkpoint_record(p).unlink(),
                       r"its record checkpoint_600\.pt\.json is missing"),
    "record unreadable": (lambda p: checkpoint_record(p).write_text('{"bytes": 3, "sha'),
                          r"its record checkpoint_600\.pt\.json is unreadable"),
    "record of another file": (
        lambda p: shutil.copy(checkpoint_record(p.with_name("checkpoint_400.pt")),
                              checkpoint_record(p)), r"it is longer|cut short|sha256 differs"),
}  # fmt: skip


def test_each_checkpoint_is_written_with_the_record_of_its_bytes(saved):
    (run,) = find_runs(saved)
    assert [checkpoint_frames(p) for p in checkpoints(run)] == [600, 400, 200]
    names = {p.name for p in (run / "checkpoints").iterdir()}
    assert names == {f"checkpoint_{f}.pt{s}" for f in (200, 400, 600) for s in ("", ".json")}
    for checkpoint in checkpoints(run):
        record = json.loads(checkpoint_record(checkpoint).read_text())
        data = checkpoint.read_bytes()
        assert record == {"file": checkpoint.name, "bytes": len(data),
                          "sha256": hashlib.sha256(data).hexdigest()}  # fmt: skip
        assert verify_checkpoint(checkpoint) == record["sha256"]


@pytest.mark.parametrize("kind", DAMAGE)
def test_a_damaged_newest_checkpoint_is_refused_by_name_and_a_resume_goes_on_before_it(
    saved, tmp_path, kind
):
    save, run = copy(saved, tmp_path)
    newest = run / "checkpoints" / "checkpoint_600.pt"
    damage, why = DAMAGE[kind]
    damage(newest)
    damaged = newest.read_bytes()
    with pytest.raises(DamagedCheckpoint, match=why) as refused:
        load_checkpoint(newest)
    assert str(newest) in str(refused.value)
    point = resume_point(save)
    assert point.checkpoint == run / "checkpoints" / "checkpoint_400.pt"
    assert point.counters == {"total_frames": 400, "n_iters_performed": 2}
    ((bad, moved),) = point.set_aside
    assert bad.path == newest and moved == newest.with_name("checkpoint_600.pt.damaged")
    assert moved.read_bytes() == damaged  # moved, not deleted
    assert [checkpoint_frames(p) for p in checkpoints(run)] == [400, 200]
    assert set_aside_checkpoints(run) == [moved]
    if kind != "record missing":
        assert checkpoint_record(moved).is_file()  # the record goes with it


def test_a_resume_passes_every_damaged_checkpoint_and_no_checkpoint_passing_is_an_error(
    saved, tmp_path
):
    save, run = copy(saved, tmp_path)
    found = checkpoints(run)
    for checkpoint in found[:2]:
        flip(checkpoint, 777)
    point = resume_point(save)
    assert point.checkpoint.name == "checkpoint_200.pt"
    assert [bad.path.name for bad, _ in point.set_aside] == ["checkpoint_600.pt",
                                                             "checkpoint_400.pt"]  # fmt: skip
    save, run = copy(saved, tmp_path / "again")
    for checkpoint in checkpoints(run):
        checkpoint.write_bytes(b"")
    before = contents(run)
    with pytest.raises(CollabError, match=r"no checkpoint of run .* passes its check") as err:
        resume_point(save)
    message = str(err.value)
    for frames in (600, 400, 200):
        assert f"checkpoint_{frames}.pt: it is empty" in message
    assert "does not start again from frame 0" in message and f"move {run} out of" in message
    assert contents(run) == before  # nothing moved, nothing deleted


def test_a_second_damage_at_the_same_frames_gets_a_name_of_its_own(saved, tmp_path):
    save, run = copy(saved, tmp_path)
    newest = run / "checkpoints" / "checkpoint_600.pt"
    (run / "checkpoints" / "checkpoint_600.pt.damaged").write_bytes(b"an earlier one")
    flip(newest, 99)
    ((_, moved),) = resume_point(save).set_aside
    assert moved.name == "checkpoint_600.pt.damaged-2"
    assert (run / "checkpoints" / "checkpoint_600.pt.damaged").read_bytes() == b"an earlier one"


def test_a_stray_record_of_no_checkpoint_changes_nothing(saved, tmp_path):
    """What a writer killed between the record and the rename leaves."""
    save, run = copy(saved, tmp_path)
    shutil.copy(
        checkpoint_record(checkpoints(run)[0]), run / "checkpoints" / "checkpoint_800.pt.json"
    )
    assert resume_point(save).checkpoint.name == "checkpoint_600.pt"


def test_evaluate_render_and_restore_refuse_a_damaged_checkpoint_and_write_nothing(
    saved, tmp_path, capsys
):
    save, run = copy(saved, tmp_path)
    newest = run / "checkpoints" / "checkpoint_600.pt"
    flip(newest, 4096)
    before = contents(save)
    assert main(["evaluate", str(run), "--episodes", "2"]) == 2
    err = capsys.readouterr().err
    assert f"checkpoint {newest} fails its check: its sha256 differs" in err
    out = tmp_path / "render"
    assert main(["render", str(run), "--out", str(out), "--steps", "2"]) == 2
    assert f"checkpoint {newest} fails its check" in capsys.readouterr().err
    assert main(["train", f"experiment.restore_file={newest}"]) == 2
    assert f"checkpoint {newest} fails its check" in capsys.readouterr().err
    assert contents(save) == before and not out.exists()
    # An earlier checkpoint, which passes, is still rendered when named.
    earlier = run / "checkpoints" / "checkpoint_400.pt"
    assert main(["render", str(earlier), "--out", str(out), "--steps", "2"]) == 0
    assert (out / "render.json").is_file()


def test_a_dynamic_layouts_restore_checks_the_checkpoint_its_labels_come_from(
    dynamic_run, tmp_path
):
    run = tmp_path / Path(dynamic_run).name
    shutil.copytree(dynamic_run, run)
    newest = checkpoints(run)[0]
    flip(newest, 2024)
    with pytest.raises(DamagedCheckpoint, match=f"{newest.name} fails its check"):
        run_source(run, label_history=True)
    older = checkpoints(run)[1]
    source = run_source(older, label_history=True)
    try:
        assert source.labels_set.startswith("set at iteration 0")
    finally:
        source.close()


def test_a_run_written_before_records_is_used_unchecked_with_one_warning(saved, tmp_path):
    save, run = copy(saved, tmp_path)
    for record in (run / "checkpoints").glob("*.json"):
        record.unlink()
    newest = checkpoints(run)[0]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")  # Python's own: once per message and place
        sha = verify_checkpoint(newest)
        verify_checkpoint(checkpoints(run)[1])
        load_checkpoint(newest)
    (warning,) = caught
    assert warning.category is UncheckedCheckpoint
    assert f"run {run.resolve()} has checkpoints without records" in str(warning.message)
    assert "could not be checked" in str(warning.message)
    assert sha == hashlib.sha256(newest.read_bytes()).hexdigest()
    # As before records: a checkpoint that does not load is passed for the one before it.
    newest.write_bytes(newest.read_bytes()[:5000])
    point = resume_point(save)
    assert point.checkpoint.name == "checkpoint_400.pt"
    ((bad, _),) = point.set_aside
    assert bad.why.startswith("it does not load")


def test_older_checkpoints_from_before_records_pass_unchecked_and_newer_ones_need_theirs(
    saved, tmp_path
):
    """A run resumed across the change: 200 has no record (written before), 400 and 600 do."""
    save, run = copy(saved, tmp_path)
    checkpoint_record(run / "checkpoints" / "checkpoint_200.pt").unlink()
    with pytest.warns(UncheckedCheckpoint):
        verify_checkpoint(run / "checkpoints" / "checkpoint_200.pt")
    checkpoint_record(run / "checkpoints" / "checkpoint_600.pt").unlink()
    with pytest.raises(DamagedCheckpoint, match="checkpoint_600.pt.json is missing"):
        verify_checkpoint(run / "checkpoints" / "checkpoint_600.pt")


def grid(**changes) -> GridSpec:
    values = dict(tasks=["vmas/wheel"], algorithms=["mappo"], variants=["none"], seeds=[0],
                  experiment="smoke", checkpoint_interval=200,
                  overrides=["experiment.max_n_iters=3"])  # fmt: skip
    values.update(changes)
    return GridSpec(**values)


def _earlier_sitting(run, files) -> Path:
    """What an earlier sitting left: the run trained to 400 frames, checkpoints at 200 and 400."""
    earlier = ["experiment.max_n_iters=2" if o == "experiment.max_n_iters=3" else o
               for o in run.train_overrides(files.folder)]  # fmt: skip
    train([*earlier, "experiment.checkpoint_at_end=false"])
    (folder,) = find_runs(files.folder)
    return folder


def test_a_sweep_resumes_before_a_damaged_checkpoint_and_records_what_it_cost(tmp_path):
    g = grid()
    (run,) = expand(g)
    files = RunFiles.of(tmp_path, run.run_id)
    folder = _earlier_sitting(run, files)
    flip(folder / "checkpoints" / "checkpoint_400.pt", 31_337)
    status = run_sweep(g, tmp_path, LocalExecutor(), progress=False)
    assert status.runs[run.run_id].state == "done"
    result = read_json(files.result)
    prefix = f"runs/{run.run_id}/{folder.name}/checkpoints"
    damage = {
        "set_aside": [{"checkpoint": f"{prefix}/checkpoint_400.pt",
                       "moved_to": f"{prefix}/checkpoint_400.pt.damaged",
                       "why": "its sha256 differs from its record's: a byte changed after it "
                       "was written"}],
        "resumed_from": 200,
        "frames_trained_again": 200,
    }  # fmt: skip
    assert result["damaged_checkpoints"] == damage
    assert files.read_attempts()[-1]["damaged_checkpoints"] == damage
    assert result["start_iter"] == 1 and result["frames"] == 600
    assert read_scalar(folder, "counters_iter")[0].tolist() == [0, 1, 2]  # each once
    log = files.log.read_text()
    assert "checkpoint_400.pt fails its check: its sha256 differs" in log
    assert "resuming from checkpoint_200.pt, 200 frames: 200 frames are trained again" in log
    assert [checkpoint_frames(p) for p in checkpoints(folder)] == [600, 400, 200]
    for checkpoint in checkpoints(folder):  # 400 written again, with its own record
        verify_checkpoint(checkpoint)
    assert (folder / "checkpoints" / "checkpoint_400.pt.damaged").is_file()


def test_a_sweep_run_with_no_checkpoint_that_passes_fails_and_does_not_start_afresh(tmp_path):
    g = grid()
    (run,) = expand(g)
    files = RunFiles.of(tmp_path, run.run_id)
    folder = _earlier_sitting(run, files)
    for checkpoint in checkpoints(folder):
        checkpoint.write_bytes(checkpoint.read_bytes()[:100])
    before = contents(folder)
    status = run_sweep(g, tmp_path, LocalExecutor(), progress=False)
    assert status.runs[run.run_id].state == "failed"
    error = read_json(files.result)["error"].strip().splitlines()[-1]
    assert "no checkpoint of run" in error and "checkpoint_400.pt: it is cut short" in error
    assert "checkpoint_200.pt: it is cut short" in error and "move " in error
    assert contents(folder) == before and find_runs(files.folder) == [folder]  # not trained


def test_pruning_removes_each_pruned_checkpoints_record(tmp_path):
    """BenchMARL's rotation, and a sweep's ``keep_checkpoints`` list (``keep_frames`` while
    training, then the prune after it): no record is left without its checkpoint."""
    from collabmarl.experiment.build import build_experiment

    experiment = build_experiment(compose_config([
        "algorithm=mappo", "task=vmas/balance", "experiment=smoke", "experiment.max_n_iters=4",
        "experiment.checkpoint_interval=200", "experiment.keep_checkpoints_num=2",
        "experiment.checkpoint_at_end=false", f"experiment.save_folder={tmp_path / 'rotation'}",
    ]))  # fmt: skip
    experiment.run()
    names = sorted(p.name for p in (Path(experiment.folder_name) / "checkpoints").iterdir())
    assert names == ["checkpoint_600.pt", "checkpoint_600.pt.json", "checkpoint_800.pt",
                     "checkpoint_800.pt.json"]  # fmt: skip
    g = grid(keep_checkpoints=[200])
    run_sweep(g, tmp_path / "sweep", LocalExecutor(), progress=False)
    (folder,) = find_runs(tmp_path / "sweep")
    names = sorted(p.name for p in (folder / "checkpoints").iterdir())
    assert names == ["checkpoint_200.pt", "checkpoint_200.pt.json", "checkpoint_600.pt",
                     "checkpoint_600.pt.json"]  # fmt: skip
