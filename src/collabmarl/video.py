"""Write and read videos with PyAV (MP4, H.264) and Pillow (GIF); torchvision cannot be imported.

Frames are uint8 arrays ``[T, H, W, 3]`` (or a list of ``[H, W, 3]``). H.264 in yuv420p needs
even sizes, so :func:`write_mp4` pads an odd height or width by one edge row or column.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from collabmarl.atomic import atomic_write_bytes
from collabmarl.errors import CollabError

__all__ = ["as_frames", "gif_bytes", "write_mp4", "write_gif", "read_video"]


def as_frames(frames: Any) -> np.ndarray:
    """Check and stack frames into a uint8 array ``[T, H, W, 3]``.

    >>> as_frames([np.zeros((4, 6, 3), np.uint8)] * 2).shape
    (2, 4, 6, 3)
    """
    if isinstance(frames, Sequence) and not isinstance(frames, np.ndarray):
        if len(frames) == 0:
            raise CollabError("frames is empty; a video needs at least one frame")
        shapes = {np.shape(f) for f in frames}
        if len(shapes) > 1:
            raise CollabError(f"frames have different shapes {sorted(shapes)}; resize them first")
    arr = np.asarray(frames)
    if arr.ndim != 4 or arr.shape[-1] != 3 or arr.shape[0] < 1:
        raise CollabError(f"frames must be [T, H, W, 3] with T >= 1, got shape {arr.shape}")
    if arr.dtype != np.uint8:
        if not np.issubdtype(arr.dtype, np.number) or arr.min() < 0 or arr.max() > 255:
            raise CollabError(f"frames of dtype {arr.dtype} must hold values in [0, 255]")
        arr = arr.astype(np.uint8)
    return arr


def _check_fps(fps: float) -> Fraction:
    if isinstance(fps, bool) or not isinstance(fps, int | float) or not 0 < fps <= 240:
        raise CollabError(f"fps={fps!r} must be a number in (0, 240], e.g. fps=20")
    return Fraction(fps).limit_denominator(1000)


def write_mp4(frames: Any, path: str | Path, *, fps: float = 20, crf: int = 23) -> Path:
    """Encode frames as H.264 MP4 (yuv420p, plays everywhere) with PyAV; returns the path.

    The video is encoded in memory and written whole or not at all
    (:func:`~collabmarl.atomic.atomic_write_bytes`): a full disk leaves no torn video."""
    import av

    arr = as_frames(frames)
    rate = _check_fps(fps)
    pad_h, pad_w = arr.shape[1] % 2, arr.shape[2] % 2
    if pad_h or pad_w:
        arr = np.pad(arr, ((0, 0), (0, pad_h), (0, pad_w), (0, 0)), mode="edge")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    with av.open(buffer, mode="w", format="mp4") as container:
        stream: Any = container.add_stream("libx264", rate=rate)
        stream.width, stream.height = int(arr.shape[2]), int(arr.shape[1])
        stream.pix_fmt = "yuv420p"
        stream.options = {"crf": str(crf)}
        for frame in arr:
            for packet in stream.encode(av.VideoFrame.from_ndarray(frame, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    atomic_write_bytes(path, buffer.getvalue(), "a video")
    return path


def write_gif(frames: Any, path: str | Path, *, fps: float = 20) -> Path:
    """Write an animated GIF (looping) with Pillow, whole or not at all; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, gif_bytes(frames, fps=fps), "a GIF")
    return path


def gif_bytes(frames: Any, *, fps: float = 20) -> bytes:
    """Frames as an animated GIF (looping), encoded with Pillow: the file :func:`write_gif`
    writes, and the image TensorBoard shows as a video."""
    from PIL import Image

    arr = as_frames(frames)
    duration = int(round(1000 / float(_check_fps(fps))))
    images = [Image.fromarray(f) for f in arr]
    buffer = io.BytesIO()
    # disposal=1 and optimize=False keep every frame whole, so frame counts survive a read back.
    images[0].save(buffer, format="GIF", save_all=True, append_images=images[1:],
                   duration=duration, loop=0, optimize=False, disposal=1)  # fmt: skip
    return buffer.getvalue()


def read_video(path: str | Path) -> np.ndarray:
    """Decode a GIF or MP4 back into ``[T, H, W, 3]`` uint8 frames (PyAV for both)."""
    import av

    path = Path(path)
    if not path.is_file():
        raise CollabError(f"video {path} does not exist")
    try:
        with av.open(str(path)) as container:
            frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    except av.error.FFmpegError as exc:
        raise CollabError(f"{path} is not a readable video ({exc})") from exc
    if not frames:
        raise CollabError(f"{path} holds no video frames")
    return np.stack(frames)
