"""`collab entropy RUN_DIR`: the trained policy of a run, rolled out and analysed."""

import json

import pytest

from collabmarl.cli import main
from collabmarl.errors import CollabError
from collabmarl.experiment.build import train
from collabmarl.experiment.sources import latest_checkpoint, policy_rollout
from collabmarl.runs import read_scalar


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("runs")
    train(
        [
            "algorithm=mappo",
            "task=vmas/balance",
            "experiment=smoke",
            "coalition.layout=[0,1,0,1]",
            f"experiment.save_folder={folder}",
        ]
    )
    return folder


def test_policy_rollout_records_vmas_state_and_labels(run_dir):
    trajectories = policy_rollout(run_dir, n_episodes=3, n_steps=20, seed=1)
    assert len(trajectories) == 3
    for t in trajectories:
        assert t.positions.shape == (21, 4, 2)
        assert t.velocities.shape == (21, 4, 2)
        assert t.labels.tolist() == [0, 1, 0, 1]
    assert not (trajectories[0].positions == trajectories[1].positions).all()


def test_rollout_leaves_the_run_scalars_alone(run_dir):
    (run,) = [p.parent for p in run_dir.rglob("config.pkl")]
    before = read_scalar(run, "collection_reward_reward_mean")[1].tolist()
    json_before = (run / f"{run.name}.json").read_text()
    policy_rollout(run_dir, n_steps=5)
    assert read_scalar(run, "collection_reward_reward_mean")[1].tolist() == before
    assert (run / f"{run.name}.json").read_text() == json_before


def test_collab_entropy_on_a_run_folder(run_dir, tmp_path, capsys):
    out = tmp_path / "entropy"
    args = [str(run_dir), "--out", str(out), "--episodes", "2", "--steps", "10", "--no-progress"]
    assert main(["entropy", *args]) == 0
    assert {"timeline.csv", "timeline.json", "entropy.png"} <= {p.name for p in out.iterdir()}
    frames = json.loads((out / "timeline.json").read_text())["frames"]
    assert len(frames) == 22 and "nmi" in frames[0]
    assert "trained policy" in capsys.readouterr().out


def test_missing_and_malformed_run_folders(tmp_path, capsys):
    with pytest.raises(CollabError, match="does not exist"):
        latest_checkpoint(tmp_path / "nope")
    with pytest.raises(CollabError, match="holds no run: expected a config.pkl"):
        latest_checkpoint(tmp_path)
    (tmp_path / "r").mkdir()
    (tmp_path / "r" / "config.pkl").write_bytes(b"")
    with pytest.raises(CollabError, match="has no checkpoint; train it with"):
        latest_checkpoint(tmp_path)
    out = tmp_path / "out"
    assert main(["entropy", str(tmp_path), "--out", str(out)]) == 2
    assert "has no checkpoint" in capsys.readouterr().err
    assert not out.exists()
