"""Turn rendered episodes into files: one video of a source, or ``--compare`` panels side by side.

Outputs of :func:`write_single`: ``render.gif``, ``render.mp4``, ``still.png`` (the last frame
of episode 0), ``trajectory.npz`` (episode 0, readable by ``collab entropy``) and
``render.json``. Outputs of :func:`write_compare`: ``compare.gif``, ``compare.mp4``,
``compare.png`` and ``compare.json``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from collabmarl.entropy.trajectory import save_trajectory
from collabmarl.errors import CollabError
from collabmarl.experiment.sources import PolicySource
from collabmarl.render import draw
from collabmarl.render.episodes import RenderConfig, Rendered, render_episodes
from collabmarl.video import write_gif, write_mp4

__all__ = ["render_sources", "write_single", "write_compare"]


def render_sources(sources: Sequence[PolicySource], config: RenderConfig) -> list[Rendered]:
    """Render each source with the same config (same seed: same initial states), closing each."""
    tasks = {s.task_name for s in sources}
    if len(tasks) > 1:
        raise CollabError(
            f"--compare needs one task, but the sources are on {sorted(tasks)}; give runs of "
            "the same task (and --task the same for --random)."
        )
    out = []
    for source in sources:
        try:
            out.append(render_episodes(source, config))
        finally:
            source.close()
    return out


def _meta(r: Rendered) -> dict[str, Any]:
    return {"source": r.source, "episode_lengths": r.lengths, "returns": r.returns,
            "labels": r.labels, "colors": r.colors, "label_update": r.label_update,
            "frames": int(sum(r.lengths))}  # fmt: skip


def write_single(rendered: Rendered, out: str | Path, config: RenderConfig) -> dict[str, Path]:
    """Write the episodes of one source as one GIF and one MP4 (episodes back to back)."""
    from PIL import Image

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    frames = np.concatenate(rendered.frames)
    paths = {
        "gif": write_gif(frames, out / "render.gif", fps=config.fps),
        "mp4": write_mp4(frames, out / "render.mp4", fps=config.fps),
        "png": out / "still.png",
        "trajectory": save_trajectory(out / "trajectory.npz", rendered.trajectories[0]),
        "json": out / "render.json",
    }
    Image.fromarray(rendered.frames[0][-1]).save(paths["png"])
    meta = {**_meta(rendered), "fps": config.fps, "seed": config.seed,
            "communities": config.communities}  # fmt: skip
    paths["json"].write_text(json.dumps(meta, indent=2))
    return paths


def compare_frames(rendered: Sequence[Rendered]) -> np.ndarray:
    """Side-by-side frames ``[T, H, W, 3]``, one titled panel per source; per episode the
    shorter panels hold their last frame until the longest one ends."""
    if not 2 <= len(rendered) <= 4:
        raise CollabError(f"--compare takes 2 to 4 sources, got {len(rendered)}")
    n_ep = len(rendered[0].frames)
    out = []
    for e in range(n_ep):
        length = max(r.lengths[e] for r in rendered)
        for t in range(length):
            panels = [draw.title_bar(r.frames[e][min(t, r.lengths[e] - 1)], r.source)
                      for r in rendered]  # fmt: skip
            out.append(draw.hstack_panels(panels))
    return np.stack(out)


def write_compare(
    rendered: Sequence[Rendered], out: str | Path, config: RenderConfig, *, still: int = -1
) -> dict[str, Path]:
    """Write one side-by-side video (GIF and MP4) and one still PNG of episode 0.

    ``still`` is the step of the still frame (-1: the last of the longest episode)."""
    from PIL import Image

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    frames = compare_frames(rendered)
    length0 = max(r.lengths[0] for r in rendered)
    if not -length0 <= still < length0:
        raise CollabError(f"--still={still} is outside episode 0, which has {length0} frames")
    paths = {
        "gif": write_gif(frames, out / "compare.gif", fps=config.fps),
        "mp4": write_mp4(frames, out / "compare.mp4", fps=config.fps),
        "png": out / "compare.png",
        "json": out / "compare.json",
    }
    Image.fromarray(frames[still % length0]).save(paths["png"])
    meta = {"panels": [_meta(r) for r in rendered], "frames": int(len(frames)),
            "fps": config.fps, "seed": config.seed}  # fmt: skip
    paths["json"].write_text(json.dumps(meta, indent=2))
    return paths
