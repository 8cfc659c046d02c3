"""No command runs code planted in a run folder: a payload in ``config.pkl`` or in a checkpoint
is never executed, a run with only BenchMARL's pickles is refused unless the user passes
``--trust-run`` (or its old name ``--trust-pickles``), and ``collab report`` reads no pickle
at all."""

from __future__ import annotations

import pickle
import shutil
from pathlib import Path

import pytest
import torch

from collabmarl.errors import CollabError
from collabmarl.experiment.build import train
from collabmarl.experiment.evaluate import evaluate_run
from collabmarl.experiment.sources import latest_checkpoint, policy_rollout, run_source
from collabmarl.report.loading import load_results
from collabmarl.runs import RUN_CONFIG, DamagedCheckpoint, record_checkpoint

pytestmark = pytest.mark.timeout(300)


class Payload:
    """Unpickling this creates ``marker``: the proof that a pickle ran code."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


@pytest.fixture
def planted(trained, tmp_path) -> tuple[Path, Path]:
    """A copy of the run whose config.pkl runs a payload when unpickled, and the marker."""
    run = tmp_path / "shared" / trained.name
    shutil.copytree(trained, run)
    marker = tmp_path / "payload-ran"
    (run / "config.pkl").write_bytes(pickle.dumps(Payload(marker)))
    pickle.loads((run / "config.pkl").read_bytes())  # the payload is real: unpickling runs it
    assert marker.exists()
    marker.unlink()
    return run, marker


def test_commands_never_unpickle_config_pkl(planted, tmp_path):
    run, marker = planted
    results = load_results([run.parent])
    assert len(results.runs) == 1 and results.runs["algorithm"].iloc[0] == "c-mappo"
    result, computed = evaluate_run(run, episodes=2)
    assert computed and len(result["returns"]) == 2
    (trajectory,) = policy_rollout(run, n_steps=4)
    assert trajectory.positions.shape[:2] == (5, 4)  # the reset frame and 4 steps
    source = run_source(run)
    assert source.policy is not None and source.task_name == "vmas/balance"
    source.close()
    assert not marker.exists(), "a payload in config.pkl ran"


def _snapshot(folder: Path) -> dict[str, tuple[bytes, int]]:
    return {
        str(f.relative_to(folder)): (f.read_bytes(), f.stat().st_mtime_ns)
        for f in sorted(folder.rglob("*"))
        if f.is_file()
    }


def test_running_a_policy_writes_nothing_into_the_run_folder(trained, tmp_path):
    # BenchMARL rewrites config.pkl whenever it builds an experiment; a run handed to us for
    # a rollout or a video must come back as it was, byte for byte and untouched.
    run = tmp_path / "theirs" / trained.name
    shutil.copytree(trained, run)
    before = _snapshot(run)
    (trajectory,) = policy_rollout(run, n_steps=2)
    run_source(run).close()
    assert trajectory.positions.shape[0] == 3  # the reset frame and 2 steps
    assert _snapshot(run) == before


def test_report_reads_no_pickle(planted, monkeypatch):
    run, _ = planted
    calls = []

    def refuse(*args, **kwargs):
        calls.append(args)
        raise AssertionError("collab report unpickled something")

    monkeypatch.setattr(pickle, "load", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)
    monkeypatch.setattr(pickle, "Unpickler", refuse)
    monkeypatch.setattr(torch, "load", refuse)
    results = load_results([run.parent])
    assert calls == []  # checked apart: a caller might swallow the AssertionError
    assert [p.reason for p in results.problems if p.excluded] == []
    assert len(results.runs) == 1


def test_restore_of_our_own_run_reads_no_pickle(planted):
    run, marker = planted
    checkpoint = latest_checkpoint(run)
    experiment = train(
        [
            "algorithm=mappo",
            "task=vmas/balance",
            "experiment=smoke",
            f"experiment.restore_file={checkpoint}",
            "experiment.max_n_iters=2",
        ]
    )
    assert experiment.n_iters_performed == 2 and Path(experiment.folder_name) == run
    assert not marker.exists()


def test_payload_in_a_checkpoint_is_refused(planted):
    run, marker = planted
    checkpoint = latest_checkpoint(run)
    state = torch.load(checkpoint, weights_only=True)
    state["extra"] = Payload(marker)
    newest = checkpoint.with_name("checkpoint_400.pt")
    torch.save(state, newest)
    with pytest.raises(DamagedCheckpoint, match="checkpoint_400.pt.json is missing"):
        evaluate_run(run, episodes=2)
    record_checkpoint(newest, newest)  # a record is no proof of who made the file
    with pytest.raises(CollabError, match="more than tensors and plain data.*--trust-run"):
        evaluate_run(run, episodes=2)
    with pytest.raises(CollabError, match="--trust-run"):
        policy_rollout(run, n_steps=2)
    assert not marker.exists(), "a payload in a checkpoint ran"


def test_benchmarl_only_run_is_refused_unless_trusted(trained, tmp_path):
    run = tmp_path / trained.name
    shutil.copytree(trained, run)
    (run / RUN_CONFIG).unlink()  # as plain BenchMARL leaves it: config.pkl only
    with pytest.raises(CollabError, match=r"only BenchMARL's config.pkl.*--trust-run"):
        evaluate_run(run, episodes=2)
    assert not (run / "collab_eval.json").exists()
    result, _ = evaluate_run(run, episodes=2, trust_run=True)
    assert len(result["returns"]) == 2
