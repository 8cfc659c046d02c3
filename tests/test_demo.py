"""`collab demo`'s summary: the table and figure it prints for its two runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from collabmarl.demo import RETURN, VERDICT, build_parser, main, summarise
from collabmarl.errors import CollabError
from collabmarl.experiment.sources import random_return
from collabmarl.runs import find_runs, read_scalar


def test_summary_table_and_figure_come_from_the_runs(balance_runs, tmp_path):
    runs = {"mappo": balance_runs["base"], "c-mappo": balance_runs["c"]}
    summary = summarise(runs, tmp_path, seed=3, episodes=4)
    first, second = summary.title.splitlines()
    assert first == "vmas/balance, cpu preset, seed 3"
    assert "one seed is no evidence" in second and "docs/results.md" in second
    rows = {line.split("|")[1].strip(): line for line in summary.table.splitlines()[2:]}
    assert list(rows) == ["random", "mappo", "c-mappo"]
    assert f"| {random_return('vmas/balance', episodes=4, seed=3):.2f} |" in rows["random"]
    for name, folder in runs.items():
        returns = read_scalar(find_runs(folder)[0], RETURN)[1]
        cells = [c.strip() for c in rows[name].split("|")[2:5]]
        assert cells[:2] == [f"{returns[0]:.2f}", f"{returns[-3:].mean():.2f}"]
    image = np.asarray(Image.open(summary.png).convert("L"))
    assert image.shape[0] > 400 and image.std() > 10  # drawn, not blank


def test_the_demo_says_one_seed_is_no_evidence_and_where_the_verdicts_are():
    root = Path(__file__).resolve().parents[1]
    assert "no evidence" in VERDICT
    for path in ("docs/results.md", "results/budget/README.md", "results/reproduction/README.md"):
        assert (root / path).is_file()
    assert "docs/results.md" in VERDICT and "results/*/README.md" in VERDICT
    assert VERDICT in build_parser().description  # so `collab demo --help` says it too


def test_random_return_changes_with_the_seed():
    # (the same seed giving the same floor is checked above, against summarise's own call)
    first = random_return("vmas/balance", episodes=3, seed=1)
    assert first != random_return("vmas/balance", episodes=3, seed=2)


def test_frames_must_be_whole_iterations(tmp_path):
    with pytest.raises(CollabError, match="--frames=5000 must be a positive multiple of 6000"):
        main(["--frames", "5000", "--out", str(tmp_path / "d")])
    assert not (tmp_path / "d").exists()
