"""GIF/MP4 writing with PyAV and Pillow: read back, frame counts, odd sizes, errors."""

import numpy as np
import pytest

from collabmarl.errors import CollabError
from collabmarl.video import as_frames, read_video, write_gif, write_mp4


def _frames(t=5, h=31, w=47):
    rng = np.random.default_rng(0)
    frames = np.full((t, h, w, 3), 255, np.uint8)
    for k in range(t):  # a moving dark square, so frames differ
        frames[k, 5:15, 2 + 5 * k : 12 + 5 * k] = rng.integers(0, 80, 3)
    return frames


def test_mp4_round_trip_keeps_frame_count_and_pads_odd_sizes(tmp_path):
    frames = _frames()
    back = read_video(write_mp4(frames, tmp_path / "v.mp4", fps=10))
    assert back.shape == (5, 32, 48, 3)  # padded to even sizes for yuv420p
    assert np.abs(back[:, :31, :47].astype(int) - frames).mean() < 8


def test_gif_round_trip_is_close(tmp_path):
    frames = _frames(t=4)
    back = read_video(write_gif(frames, tmp_path / "v.gif", fps=10))
    assert back.shape == frames.shape
    assert np.abs(back.astype(int) - frames).mean() < 3


def test_frame_checks_name_the_problem(tmp_path):
    with pytest.raises(CollabError, match="frames is empty"):
        as_frames([])
    with pytest.raises(CollabError, match=r"\[T, H, W, 3\]"):
        as_frames(np.zeros((2, 4, 4)))
    with pytest.raises(CollabError, match="different shapes"):
        as_frames([np.zeros((4, 4, 3)), np.zeros((4, 6, 3))])
    with pytest.raises(CollabError, match=r"fps=0 must be"):
        write_gif(_frames(), tmp_path / "x.gif", fps=0)


def test_reading_a_missing_or_broken_video(tmp_path):
    with pytest.raises(CollabError, match="does not exist"):
        read_video(tmp_path / "none.mp4")
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"not a video at all")
    with pytest.raises(CollabError, match="not a readable video"):
        read_video(bad)
