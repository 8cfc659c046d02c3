"""The cluster recipe of docs/sweeps.md, tested: a head and a second node on 127.0.0.1, a
``collab benchmark run --address`` driver, and the second node's raylet SIGKILLed while it runs
a job. The scenario is ``benchmarks/cluster_node_loss.py``'s; this test checks its outcome."""

from __future__ import annotations

import json
import os

import pytest

from collabmarl.runs import find_runs, read_scalar
from collabmarl.sweep.status import RunFiles, SweepStatus, read_json

pytestmark = [pytest.mark.timeout(300), pytest.mark.heavy]


def test_lost_node_run_is_retried_on_the_survivor_from_its_checkpoint(
    tmp_path, monkeypatch, procs, benchmark_script
):
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    for key in ("RAY_ADDRESS", "RAY_AUTH_TOKEN", "RAY_AUTH_TOKEN_PATH", "RAY_AUTH_MODE"):
        monkeypatch.delenv(key, raising=False)
    before = procs.descendants(os.getpid())
    ours: dict[int, int] = {}
    sockets: dict[str, dict[int, list[str]]] = {}
    temp_dirs = set()

    def watch(stage, cluster, driver_pid):
        """Every process of the cluster and of both drivers, and what they listen on."""
        temp_dirs.add(cluster.temp_dir)
        found = {**procs.descendants(os.getpid()), **procs.mentioning(str(cluster.temp_dir))}
        found.update(procs.descendants(driver_pid))
        ours.update({p: s for p, s in found.items() if p not in before})
        sockets[stage] = procs.listening([os.getpid(), driver_pid, *found])

    scenario = benchmark_script("cluster_node_loss")
    out = scenario.node_loss(tmp_path / "scenario", iters=3, watch=watch)
    print(
        f"recovery: retry started {out['recovery_s']:.1f} s after the kill (its worker process "
        f"{out['retry_process_s']:.1f} s), training again after {out['training_again_s']:.1f} s; "
        f"{out['frames_lost']} frames lost"
    )

    # Nothing left behind, nothing written under $HOME, nothing listening beyond loopback.
    assert len(ours) > 5, "found too few Ray processes to check: the check itself is broken"
    procs.wait_gone(ours)
    assert temp_dirs and not any(d.exists() for d in temp_dirs)
    assert not (home / ".ray").exists(), "Ray wrote under $HOME"
    assert "RAY_AUTH_TOKEN" not in os.environ
    for stage, found in sockets.items():
        addresses = [a for listed in found.values() for a in listed]
        assert len(found) >= 4, f"{stage}: too few listening processes found: {found}"
        assert all(procs.is_loopback(a) for a in addresses), f"{stage}: {found}"

    assert out["exit_code"] == 0, out["driver_log"].read_text()[-3000:]
    assert out["first_on_second_node"] and out["retry_on_head"]
    assert not out["ended_before_kill"]
    files = RunFiles.of(out["sweep"], out["run_id"])
    first, retry = files.read_attempts()  # one retry: the node's death, nothing else
    assert (first, retry) == (out["first"], out["retry"])
    assert first["resumed_from"] is None
    assert retry["resumed_from"] >= out["checkpoint_at_kill"] >= 200
    assert 0 <= out["frames_lost"] <= 200  # at most the one batch after the checkpoint
    (row,) = SweepStatus.load(out["sweep"]).runs.values()
    assert (row.state, row.attempts, row.resumed_from) == ("done", 2, retry["resumed_from"])
    result = read_json(files.result)
    assert result["start_iter"] == retry["resumed_from"] // 200
    assert (result["iters"], result["frames"]) == (3, 600)

    (folder,) = find_runs(files.folder)
    steps, frames = read_scalar(folder, "counters_total_frames")
    assert steps.tolist() == [0, 1, 2]  # each iteration once: none twice, none lost
    assert frames.tolist() == [200, 400, 600]
    data = json.loads((folder / f"{folder.name}.json").read_text())
    (run_data,) = data["vmas"]["balance"]["mappo"].values()
    evaluated = [v["step_count"] for k, v in run_data.items() if k.startswith("step_")]
    assert sorted(evaluated) == [200, 400, 600]  # each evaluation once
