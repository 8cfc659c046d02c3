"""Timeline table, trajectory files, VMAS recording and the collab entropy command."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from collabmarl.analysis.cli import main
from collabmarl.entropy import (
    GraphConfig,
    Trajectory,
    entropy_timeline,
    interaction_graph,
    load_trajectory,
    optimal_tree,
    save_trajectory,
)
from collabmarl.errors import CollabError
from collabmarl.rollout import random_rollout


def _traj(seed: int = 0, t_len: int = 30, n: int = 5) -> Trajectory:
    rng = np.random.default_rng(seed)
    pos = np.cumsum(rng.normal(size=(t_len, n, 2)) * 0.1, axis=0)
    return Trajectory(pos, dt=0.1, labels=np.arange(n) % 2)


def test_timeline_matches_direct_calls() -> None:
    tr = _traj()
    cfg = GraphConfig(tau=0.05)
    table = entropy_timeline(tr, graph=cfg, progress=False)
    w = interaction_graph(tr.positions, dt=tr.dt, tau=0.05)
    assert len(table) == tr.n_frames
    for f in (0, 13, 29):
        row = table.iloc[f]
        assert row["H1"] == pytest.approx(optimal_tree(w[f], 1).entropy)
        assert row["H2"] == pytest.approx(optimal_tree(w[f], 2).entropy)
        assert row["Hinf"] == pytest.approx(optimal_tree(w[f]).entropy)
        comm = optimal_tree(w[f], 2).communities()
        assert row["communities"] == " ".join(map(str, comm))
    assert (table["Hinf"] <= table["H2"] + 1e-9).all() and (table["H2"] <= table["H1"] + 1e-9).all()
    assert table["nmi"].between(0, 1).all()


def test_episodes_stack_and_labels_are_checked() -> None:
    table = entropy_timeline([_traj(0), Trajectory(_traj(1).positions, dt=0.1, episode=1)])
    assert sorted(table["episode"].unique()) == [0, 1]
    assert table[table["episode"] == 1]["nmi"].isna().all()
    with pytest.raises(CollabError, match="labels has 3 entries but the trajectory has 5 agents"):
        entropy_timeline(_traj(), labels=[0, 1, 0])


def test_npz_and_csv_round_trip(tmp_path: Path) -> None:
    tr = _traj(t_len=6, n=3)
    back = load_trajectory(save_trajectory(tmp_path / "t.npz", tr))
    np.testing.assert_array_equal(back.positions, tr.positions)
    assert back.dt == tr.dt
    rows = [
        {"t": 0.1 * t, "agent": f"a{i}", "x": tr.positions[t, i, 0], "y": tr.positions[t, i, 1]}
        for t in range(6)
        for i in range(3)
    ]
    pd.DataFrame(rows).sample(frac=1, random_state=0).to_csv(tmp_path / "t.csv", index=False)
    csv = load_trajectory(tmp_path / "t.csv")
    np.testing.assert_allclose(csv.positions, tr.positions)
    assert csv.dt == pytest.approx(0.1)


@pytest.mark.parametrize(
    "content,match",
    [
        ("t,agent,x\n0,0,1.0\n", r"bad.csv: missing column\(s\) \['y'\]"),
        ("t,agent,x,y\n0,0,1,1\n0,1,1,1\n1,0,1,1\n", r"bad.csv: 3 rows for 2 times x 2 agents"),
        ("t,agent,x,y\n0,0,1,1\n0,0,2,1\n", r"bad.csv: agent 0 appears twice at t=0"),
        ("t,agent,x,y\n0,0,abc,1\n", r"bad.csv: column 'x' must hold finite numbers"),
    ],
)
def test_malformed_csv(tmp_path: Path, content: str, match: str) -> None:
    (tmp_path / "bad.csv").write_text(content)
    with pytest.raises(CollabError, match=match):
        load_trajectory(tmp_path / "bad.csv")


def test_malformed_npz(tmp_path: Path) -> None:
    np.savez(tmp_path / "bad.npz", pos=np.zeros((3, 2, 2)))
    with pytest.raises(CollabError, match=r"bad.npz: no 'positions' array; .*\['pos'\]"):
        load_trajectory(tmp_path / "bad.npz")
    np.savez(tmp_path / "shape.npz", positions=np.zeros((3, 2, 4)))
    with pytest.raises(CollabError, match=r"shape.npz: positions must be \[T, n, d\].*\(3, 2, 4\)"):
        load_trajectory(tmp_path / "shape.npz")
    with pytest.raises(CollabError, match=r"unknown trajectory format '.txt'"):
        (tmp_path / "x.txt").write_text("1")
        load_trajectory(tmp_path / "x.txt")


def test_cli_on_a_file_writes_everything(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    save_trajectory(tmp_path / "t.npz", _traj(t_len=12))
    out = tmp_path / "out"
    assert main([str(tmp_path / "t.npz"), "--out", str(out), "--parquet", "--no-progress"]) == 0
    assert {p.name for p in out.iterdir()} == {
        "timeline.csv", "timeline.json", "timeline.parquet", "entropy.png"
    }  # fmt: skip
    table = pd.read_csv(out / "timeline.csv")
    assert len(table) == 12 and {"H1", "H2", "Hinf", "nmi", "ari"} <= set(table.columns)
    meta = json.loads((out / "timeline.json").read_text())
    assert len(meta["frames"]) == 12 and meta["meta"]["graph"]["tau"] == 0.05
    assert (out / "entropy.png").read_bytes()[:4] == b"\x89PNG"
    assert "H2" in capsys.readouterr().out
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".collab-entropy-")]


def test_cli_bad_input_leaves_no_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "bad.csv").write_text("t,agent,x\n0,0,1\n")
    out = tmp_path / "out"
    assert main([str(tmp_path / "bad.csv"), "--out", str(out)]) == 2
    assert "missing column(s) ['y']" in capsys.readouterr().err
    assert not out.exists()
    assert main([str(tmp_path), "--out", str(out)]) == 2
    assert "holds no run: expected a config.pkl" in capsys.readouterr().err
    assert main(["--out", str(out), "--alpha", "-1"]) == 2
    assert list(tmp_path.iterdir()) == [tmp_path / "bad.csv"]


def test_random_rollout_on_vmas_balance(tmp_path: Path) -> None:
    trajs = random_rollout("vmas/balance", n_episodes=2, n_steps=5, seed=3, n_agents=4)
    assert len(trajs) == 2 and trajs[0].positions.shape == (6, 4, 2)
    assert trajs[0].dt == pytest.approx(0.1)
    again = random_rollout("vmas/balance", n_episodes=2, n_steps=5, seed=3, n_agents=4)
    np.testing.assert_array_equal(trajs[1].positions, again[1].positions)
    assert not np.array_equal(trajs[0].positions[-1], trajs[0].positions[0])
    out = tmp_path / "r"
    argv = ["--random", "--task", "vmas/balance", "--steps", "8", "--out", str(out)]
    # --random takes BenchMARL's task config, so balance has its 4 agents, not VMAS's default 3.
    assert main([*argv, "--labels", "0,0,1,1", "--no-progress"]) == 0
    assert {"timeline.csv", "entropy.png", "trajectory.npz"} <= {p.name for p in out.iterdir()}
    assert pd.read_csv(out / "timeline.csv")["n_agents"].eq(4).all()
    with pytest.raises(CollabError, match="no VMAS scenario named 'nope'"):
        random_rollout("vmas/nope", n_steps=2)
