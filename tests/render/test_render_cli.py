"""`collab render` on random policies and trained runs: files that play, coloured agents."""

import json
import pickle

import numpy as np
import pytest
from PIL import Image

from collabmarl.cli import main as collab_main
from collabmarl.errors import CollabError
from collabmarl.render.cli import build_parser, main, render
from collabmarl.render.draw import HALO_PALETTE
from collabmarl.video import read_video


def near(image: np.ndarray, rgb01, tol: float = 30.0) -> int:
    """Pixels of ``image [.., H, W, 3]`` within ``tol`` (per channel) of a colour in [0, 1]."""
    target = np.asarray(rgb01) * 255
    return int((np.abs(image.astype(float) - target) <= tol).all(-1).sum())


def blend(rgb01, alpha: float):
    """A translucent colour drawn over white."""
    return tuple(alpha * c + (1 - alpha) for c in rgb01)


SMALL = ["--size", "240", "--trail", "4"]


def _check_outputs(out, n_frames):
    meta = json.loads((out / "render.json").read_text())
    assert meta["frames"] == sum(meta["episode_lengths"]) == n_frames
    for name in ("render.mp4", "render.gif"):
        frames = read_video(out / name)
        assert frames.shape[0] == n_frames
        # Not blank: every frame varies and has plenty of non-background pixels.
        assert frames.reshape(n_frames, -1).std(axis=1).min() > 10
        non_white = (frames < 200).any(-1).mean(axis=(1, 2))
        assert non_white.min() > 0.01
    return meta


@pytest.mark.parametrize("task", ["vmas/balance", "vmas/discovery"])
def test_random_render_writes_gif_and_mp4_with_the_right_frames(task, tmp_path):
    out = tmp_path / "out"
    assert main(["--random", "--task", task, "--out", str(out), "--steps", "6",
                 "--episodes", "2", *SMALL]) == 0  # fmt: skip
    meta = _check_outputs(out, 14)
    assert meta["episode_lengths"] == [7, 7]
    still = np.asarray(Image.open(out / "still.png").convert("RGB"))
    # Agents carry their coalition colours: one colour per label, each visible in the frame.
    colors = {label: tuple(c) for label, c in zip(meta["labels"], meta["colors"], strict=True)}
    assert len(set(colors.values())) == len(colors) >= 2
    for label, c in colors.items():
        assert near(still, blend(c, 0.9), tol=25) > 3, (label, c)


def test_communities_draw_halos(tmp_path):
    out = tmp_path / "out"
    args = ["--random", "--task", "vmas/balance", "--out", str(out), "--steps", "3", *SMALL]
    assert main([*args, "--communities"]) == 0

    still = np.asarray(Image.open(out / "still.png").convert("RGB"))
    halo = blend(HALO_PALETTE[0], 0.55)
    assert near(still, halo, tol=12) > 20, near(still, halo, tol=12)
    assert main(args + ["--out", str(tmp_path / "plain")]) == 0
    plain = np.asarray(Image.open(tmp_path / "plain" / "still.png").convert("RGB"))
    assert near(plain, halo, tol=12) == 0


def test_render_a_trained_run_uses_its_labels(balance_runs, tmp_path):
    out = tmp_path / "out"
    assert collab_main(["render", str(balance_runs["c"]), "--out", str(out), "--steps", "5",
                        *SMALL]) == 0  # fmt: skip
    meta = _check_outputs(out, 6)
    assert meta["labels"] == [0, 1, 0, 1]
    assert meta["source"] == "c-mappo"


def test_run_without_labels_is_coloured_by_the_task_default(balance_runs, tmp_path):
    out = tmp_path / "out"
    assert main([str(balance_runs["base"]), "--out", str(out), "--steps", "2", *SMALL]) == 0
    meta = json.loads((out / "render.json").read_text())
    assert meta["source"] == "mappo" and meta["labels"] == [0, 0, 1, 1]


def _args(*argv):
    return build_parser().parse_args([*argv])


def test_missing_and_malformed_run_folders(tmp_path):
    out = str(tmp_path / "out")
    with pytest.raises(CollabError, match="does not exist"):
        render(_args(str(tmp_path / "nope"), "--out", out))
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(CollabError, match="holds no run"):
        render(_args(str(empty), "--out", out))
    run = tmp_path / "broken" / "run"
    run.mkdir(parents=True)
    (run / "config.pkl").write_bytes(pickle.dumps("x"))
    with pytest.raises(CollabError, match="has no checkpoint"):
        render(_args(str(run), "--out", out))
    (run / "checkpoints").mkdir()
    (run / "checkpoints" / "checkpoint_200.pt").write_bytes(b"")
    with pytest.raises(CollabError, match="only BenchMARL's config.pkl.*--trust-run"):
        render(_args(str(run), "--out", out))
    (run / "config.pkl").write_bytes(b"garbage")
    with pytest.raises(CollabError, match="config.pkl is unreadable"):
        render(_args(str(run), "--out", out, "--trust-pickles"))
    (run / "collab_config.yaml").write_text("experiment: [unclosed\n")
    with pytest.raises(CollabError, match="collab_config.yaml is not readable YAML"):
        render(_args(str(run), "--out", out))


def test_argument_errors(tmp_path, capsys):
    out = str(tmp_path / "out")
    with pytest.raises(CollabError, match="--random needs --task"):
        render(_args("--random", "--out", out))
    with pytest.raises(CollabError, match="nothing to render"):
        render(_args("--out", out))
    with pytest.raises(CollabError, match="not a BenchMARL task"):
        render(_args("--random", "--task", "vmas/nope", "--out", out))
    with pytest.raises(CollabError, match="has 3 labels but group 'agents'"):
        render(_args("--random", "--task", "vmas/balance", "--labels", "0,1,1", "--out", out))
    with pytest.raises(CollabError, match="episodes=0"):
        render(_args("--random", "--task", "vmas/balance", "--episodes", "0", "--out", out))
    assert main(["--random", "--task", "vmas/balance", "--labels", "a,b", "--out", out]) == 2
    assert "--labels='a,b' must be" in capsys.readouterr().err
