"""`experiment.render=true`: BenchMARL's evaluation videos reach the csv logger as PyAV mp4s."""

import pytest
import torch

from collabmarl.errors import CollabError
from collabmarl.experiment.build import train
from collabmarl.experiment.collab import _PyAVVideo
from collabmarl.video import read_video


def test_smoke_run_with_render_writes_a_playable_mp4(tmp_path):
    experiment = train(["algorithm=mappo", "task=vmas/balance", "experiment=smoke",
                        "experiment.render=true", "task.max_steps=12",
                        f"experiment.save_folder={tmp_path}"])  # fmt: skip
    (video,) = list(tmp_path.rglob("*.mp4"))
    assert video.name == "eval_video_0.mp4"
    assert video.parent.parent.parent == experiment.folder_name  # beside scalars/
    frames = read_video(video)
    # BenchMARL keeps the frames of evaluation episode 0 less one: 12 steps -> 11 frames.
    assert frames.shape[0] == 11
    assert frames.shape[1:] == (700, 700, 3)
    assert frames.reshape(11, -1).std(axis=1).min() > 5


class _Logger:
    log_dir = "unused"
    video_fps = 10


def test_video_writer_checks_the_shape_and_counts_steps(tmp_path):
    logger = _Logger()
    logger.log_dir = str(tmp_path)
    write = _PyAVVideo(logger)
    with pytest.raises(CollabError, match=r"not \[N, T, C, H, W\]"):
        write("v", torch.zeros(3, 8, 8, dtype=torch.uint8))
    gray = torch.full((1, 4, 1, 8, 10), 120, dtype=torch.uint8)
    write("v", gray)
    write("v", gray)
    assert sorted(p.name for p in (tmp_path / "videos").iterdir()) == ["v_0.mp4", "v_1.mp4"]
    assert read_video(tmp_path / "videos" / "v_1.mp4").shape == (4, 8, 10, 3)
