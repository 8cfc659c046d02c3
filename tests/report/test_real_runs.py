"""``collab evaluate`` and ``collab report`` over real ``collab train`` smoke runs, and the
HTML page in headless Chromium."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

from collabmarl.cli import main
from collabmarl.errors import CollabError
from collabmarl.experiment.evaluate import evaluate_run
from collabmarl.rollout import rollout_returns
from collabmarl.runs import EVAL_FILE

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
FIGURES = ("fig4_sample_efficiency", "fig6_iteration_time", "performance_profile",
           "probability_of_improvement")  # fmt: skip


@pytest.fixture(scope="module")
def smoke_runs(tmp_path_factory) -> dict[tuple[str, int], Path]:
    """MAPPO and C-MAPPO on balance, seeds 0 and 1, the smoke preset (1 iteration each)."""
    from collabmarl.experiment.build import train

    root = tmp_path_factory.mktemp("smoke")
    runs = {}
    for coalition in ("none", "c"):
        for seed in (0, 1):
            experiment = train(["algorithm=mappo", "task=vmas/balance", "experiment=smoke",
                                f"coalition={coalition}", f"seed={seed}",
                                f"experiment.save_folder={root}"])  # fmt: skip
            runs[(experiment.algorithm_name, seed)] = Path(experiment.folder_name)
    return runs


@pytest.fixture(scope="module")
def real_report(smoke_runs, tmp_path_factory):
    run = smoke_runs[("c-mappo", 0)]
    assert main(["evaluate", str(run), "--episodes", "4", "--seed", "3"]) == 0
    out = tmp_path_factory.mktemp("real_report")
    root = run.parent
    assert main(["report", str(root), "--out", str(out), "--reps", "200", "--no-progress"]) == 0
    return out


def test_evaluate_writes_episodes_and_is_idempotent(smoke_runs, real_report, capsys):
    run = smoke_runs[("c-mappo", 0)]
    stored = json.loads((run / EVAL_FILE).read_text())
    assert len(stored["returns"]) == 4 and stored["episodes"] == 4 and stored["seed"] == 3
    assert stored["checkpoint"] == "checkpoints/checkpoint_200.pt"
    assert (stored["task"], stored["algorithm"], stored["run_seed"]) == ("balance", "c-mappo", 0)
    assert stored["episode_lengths"] == [100] * 4  # balance episodes run to max_steps or fall
    mtime = (run / EVAL_FILE).stat().st_mtime_ns
    result, computed = evaluate_run(run, episodes=4, seed=3)
    assert not computed and result == stored and (run / EVAL_FILE).stat().st_mtime_ns == mtime
    again, computed = evaluate_run(run, episodes=4, seed=3, force=True)
    assert computed and again["returns"] == stored["returns"]  # deterministic policy and seed
    other, computed = evaluate_run(run, episodes=4, seed=4)
    assert computed and other["returns"] != stored["returns"]
    evaluate_run(run, episodes=4, seed=3)  # leave the file as the report used it


def test_report_prefers_collab_eval_over_absolute_metrics(smoke_runs, real_report):
    data = json.loads((real_report / "metrics.json").read_text())
    runs = {(r["algorithm"], r["seed"]): r for r in data["runs"]}
    evaluated = runs[("c-mappo", 0)]
    stored = json.loads((smoke_runs[("c-mappo", 0)] / EVAL_FILE).read_text())
    assert evaluated["return_source"] == EVAL_FILE and evaluated["n_episodes"] == 4
    assert evaluated["return"] == pytest.approx(sum(stored["returns"]) / 4)
    assert evaluated["return"] != pytest.approx(evaluated["absolute_return"])
    assert runs[("mappo", 1)]["return_source"] == "last_eval"


def test_collab_eval_without_checkpoints_is_taken_as_recorded(smoke_runs, real_report, tmp_path):
    """Results committed as data keep collab_eval.json but drop the checkpoints."""
    from collabmarl.report.loading import load_results

    copy = tmp_path / "copy"
    shutil.copytree(smoke_runs[("c-mappo", 0)], copy, ignore=shutil.ignore_patterns("*.pt"))
    results = load_results([copy])
    (row,) = results.runs.to_dict("records")
    stored = json.loads((copy / EVAL_FILE).read_text())
    assert row["return_source"] == EVAL_FILE and row["n_episodes"] == len(stored["returns"])
    assert any("taken as recorded" in str(p) for p in results.problems)
    (copy / EVAL_FILE).write_text(json.dumps({**stored, "checkpoint": "checkpoints/other.pt"}))
    (copy / "checkpoints" / "checkpoint_200.pt").write_bytes(b"newer")
    (row,) = load_results([copy]).runs.to_dict("records")
    assert row["return_source"] == "last_eval"


def test_real_report_has_every_table_and_figure(real_report):
    for name in ("table1", "table2"):
        for suffix in (".md", ".tex"):
            text = (real_report / "tables" / f"{name}{suffix}").read_text()
            assert "c-mappo" in text and "mappo" in text
    for name in FIGURES:
        for suffix in (".png", ".pdf"):
            assert (real_report / "figures" / f"{name}{suffix}").stat().st_size > 5000
    data = json.loads((real_report / "metrics.json").read_text())
    cell = data["metrics"]["balance"]["c-mappo"]
    assert cell["n_runs"] == 2 and cell["seeds"] == [0, 1]
    assert cell["iteration_time"]["point"] > 0 and cell["collection_time"]["point"] > 0
    assert "c-mappo > mappo" in data["probability_of_improvement"]["COMBINED"]
    assert data["problems"] == []


@pytest.mark.skipif(not Path(CHROMIUM).is_file(), reason="Debian's chromium is not installed")
def test_html_renders_in_headless_chromium(real_report, tmp_path):
    page = real_report / "index.html"
    flags = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
             "--no-first-run", "--disable-background-networking", "--disable-component-update",
             "--disable-sync", "--enable-logging=stderr", "--v=0"]  # fmt: skip
    env = {**os.environ, "HOME": str(tmp_path)}
    dom = subprocess.run(
        [*flags, f"--user-data-dir={tmp_path / 'a'}", "--dump-dom", page.as_uri()],
        capture_output=True, text=True, timeout=120, env=env,
    )  # fmt: skip
    assert dom.returncode == 0, dom.stderr[-2000:]
    assert dom.stdout.count("<table>") == 4  # runs per cell, Table 1, Table 2, headline gain
    assert dom.stdout.count("data:image/png;base64,") == len(FIGURES)
    assert "S2 IQM" in dom.stdout and "Problems (0)" in dom.stdout
    errors = [line for line in dom.stderr.splitlines() if "CONSOLE" in line or "Uncaught" in line]
    assert errors == []
    shot = tmp_path / "page.png"
    subprocess.run(
        [*flags, f"--user-data-dir={tmp_path / 'b'}", f"--screenshot={shot}",
         "--window-size=1200,2400", page.as_uri()],
        capture_output=True, timeout=120, env=env, check=True,
    )  # fmt: skip
    assert shot.stat().st_size > 20_000  # a blank page is a few kB


def test_rollout_returns_equal_a_plain_loop():
    gen = torch.Generator().manual_seed(0)
    n, t, agents = 3, 6, 2
    done = torch.zeros(n, t, 1, dtype=torch.bool)
    done[0, 2] = done[0, 4] = True  # the second done must not count
    done[1, 5] = True
    reward = torch.randn(n, t, agents, 1, generator=gen)
    td = TensorDict({"next": {"done": done, "agents": {"reward": reward}}}, batch_size=[n, t])
    returns, groups, lengths = rollout_returns(td, ["agents"])
    for e in range(n):
        total, steps = 0.0, 0
        for s in range(t):
            total += reward[e, s].mean().item()
            steps += 1
            if done[e, s]:
                break
        assert returns[e].item() == pytest.approx(total)
        assert lengths[e].item() == steps
    assert torch.equal(groups["agents"], returns)


@pytest.mark.parametrize(
    ("episodes", "match"),
    [(0, r"--episodes 0 must be a positive integer"), (2.0, r"--episodes 2.0 must be")],
)
def test_evaluate_rejects_bad_episode_counts(smoke_runs, episodes, match):
    with pytest.raises(CollabError, match=match):
        evaluate_run(smoke_runs[("mappo", 0)], episodes=episodes)


def test_evaluate_needs_a_single_run(smoke_runs):
    root = smoke_runs[("mappo", 0)].parent
    with pytest.raises(CollabError, match=r"holds 4 runs .*; pass one run folder"):
        evaluate_run(root, episodes=2)
