"""`collab render --compare`: random, baseline and C-variant on the same initial states."""

import json

import numpy as np
import pytest

from collabmarl.errors import CollabError
from collabmarl.experiment.sources import random_source, run_source
from collabmarl.render.cli import build_parser, main, render
from collabmarl.render.episodes import RenderConfig
from collabmarl.render.output import render_sources
from collabmarl.video import read_video


def test_compare_writes_one_video_and_one_titled_still(balance_runs, tmp_path):
    out = tmp_path / "cmp"
    argv = ["--compare", "random", str(balance_runs["base"]), str(balance_runs["c"]),
            "--out", str(out), "--steps", "5", "--size", "128", "--trail", "3"]  # fmt: skip
    assert main(argv) == 0
    meta = json.loads((out / "compare.json").read_text())
    assert [p["source"] for p in meta["panels"]] == ["random", "mappo", "c-mappo"]
    assert meta["frames"] == max(p["frames"] for p in meta["panels"]) == 6
    video = read_video(out / "compare.mp4")
    assert video.shape[0] == 6 and read_video(out / "compare.gif").shape[0] == 6
    from PIL import Image

    still = np.asarray(Image.open(out / "compare.png").convert("RGB"))
    assert still.shape[1] >= 3 * 128  # three panels side by side
    # Each panel has a grey title bar holding dark title text.
    panel_w = (still.shape[1] + 2 * 6) // 3
    for k in range(3):
        bar = still[:30, k * panel_w : k * panel_w + 120]
        assert (bar < 80).all(-1).sum() > 20


def test_same_seed_gives_the_same_initial_state(balance_runs):
    sources = [random_source("vmas/balance"), run_source(balance_runs["base"]),
               run_source(balance_runs["c"])]  # fmt: skip
    rendered = render_sources(sources, RenderConfig(steps=3, size=96, episodes=2, seed=7))
    first = [r.trajectories[1].positions[0] for r in rendered]
    assert all(np.array_equal(first[0], f) for f in first[1:])
    # ...and the behaviour afterwards differs between random and trained.
    assert not np.array_equal(rendered[0].trajectories[1].positions[-1],
                              rendered[1].trajectories[1].positions[-1])  # fmt: skip


def test_compare_errors(balance_runs, tmp_path):
    out = str(tmp_path / "o")
    parse = build_parser().parse_args
    with pytest.raises(CollabError, match="2 to 4 sources"):
        render(parse(["--compare", "random", "--task", "vmas/balance", "--out", out]))
    with pytest.raises(CollabError, match="needs --task"):
        render(parse(["--compare", "random", "random", "--out", out]))
    with pytest.raises(CollabError, match="does not exist"):
        render(parse(["--compare", "random", str(tmp_path / "missing"), "--out", out]))
    with pytest.raises(CollabError, match="--titles has 1 names"):
        render(parse(["--compare", "random", "random", "--titles", "a", "--task",
                      "vmas/balance", "--out", out]))  # fmt: skip
    with pytest.raises(CollabError, match="one task"):
        render(parse(["--compare", "random", str(balance_runs["c"]), "--task", "vmas/wheel",
                      "--out", out]))  # fmt: skip
