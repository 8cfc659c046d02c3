"""Final evaluation: the newest checkpoint, many deterministic episodes (docs/paper-notes.md §12).

BenchMARL's marl-eval json reports ``absolute_metrics`` as the single best evaluation episode
ever seen, an optimistic bias. :func:`evaluate_run` re-evaluates the final policy instead and
stores every episode's return in ``RUN/collab_eval.json``, which reports then prefer.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from collabmarl.atomic import atomic_write_json
from collabmarl.errors import CollabError
from collabmarl.experiment.sources import episode_returns, latest_checkpoint
from collabmarl.runs import EVAL_FILE, checkpoint_frames, checkpoints, verify_checkpoint

__all__ = ["evaluate_run"]

FORMAT = 1


def evaluate_run(
    run: str | Path,
    *,
    episodes: int = 100,
    seed: int = 0,
    force: bool = False,
    trust_run: bool = False,
    frames: int | None = None,
) -> tuple[dict[str, Any], bool]:
    """Evaluate a run's newest checkpoint (or the one at ``frames``) on ``episodes``
    deterministic episodes.

    The result goes to ``RUN/collab_eval.json``: per-episode returns (BenchMARL's definition:
    reward summed over the episode up to its first done, averaged over agents, then over
    groups), the checkpoint used and its sha256, the seed and the episode count. The newest
    checkpoint's evaluation is the file's top level; an earlier checkpoint's goes under
    ``checkpoints`` keyed by its frames (``"180000"``), beside it, for scores against budget.
    When the file already holds the same checkpoint (same sha256), episodes and seed, that
    evaluation is returned as is. The checkpoint is checked against its record first
    (:func:`~collabmarl.runs.verify_checkpoint`, whose sha256 is the one stored), so that a
    damaged one is refused before anything is computed or written.

    Args:
        run: a run folder (or a folder holding exactly one run).
        episodes: number of episodes, run as one vectorised VMAS env.
        seed: seed of the evaluation env (episode starts); the torch generator is restored.
        force: recompute even when a matching evaluation is stored.
        trust_run: load the run as its author wrote it (see
            :func:`~collabmarl.experiment.build.load_run`).
        frames: evaluate ``checkpoints/checkpoint_<frames>.pt``; None: the newest checkpoint.

    Returns:
        ``(evaluation, computed)``: the stored dictionary, and whether it was computed now.

    Raises:
        DamagedCheckpoint: if the checkpoint fails its check; nothing is written.
        CollabError: if ``episodes`` < 1, the folder holds no run or no checkpoint, or no
            checkpoint at ``frames``.
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise CollabError(f"--episodes {episodes!r} must be a positive integer, e.g. 100.")
    newest = latest_checkpoint(run)
    if newest.parent.name != "checkpoints":
        raise CollabError(
            f"evaluate takes a run folder, not the file {newest}; pass the folder that holds "
            "checkpoints/ and config.pkl."
        )
    folder = newest.parent.parent
    checkpoint = newest if frames is None else _checkpoint_at(folder, frames)
    if checkpoint == newest:
        frames = None  # the newest checkpoint's evaluation is the file's top level
    target = folder / EVAL_FILE
    fingerprint = verify_checkpoint(checkpoint)  # the sha256 its record holds
    relative = str(checkpoint.relative_to(folder))
    stored = _read(target)
    found = stored.get("checkpoints")
    earlier: dict[str, Any] = found if isinstance(found, dict) else {}
    previous = stored if frames is None else earlier.get(str(frames), {})
    if not force and isinstance(previous, dict):
        same = (
            previous.get("checkpoint") == relative
            and previous.get("checkpoint_sha256") == fingerprint
            and previous.get("episodes") == episodes
            and previous.get("seed") == seed
            and len(previous.get("returns", [])) == episodes
        )
        if same:
            return previous, False
    start = time.perf_counter()
    returns, group_returns, lengths, identity = episode_returns(
        checkpoint, episodes=episodes, seed=seed, trust_run=trust_run
    )
    result = {
        "format": FORMAT,
        **identity,
        "checkpoint": relative,
        "checkpoint_sha256": fingerprint,
        "episodes": episodes,
        "seed": seed,
        "deterministic": True,
        "returns": returns,
        "group_returns": group_returns,
        "episode_lengths": lengths,
        "mean_return": sum(returns) / len(returns),
        "wall_time_s": round(time.perf_counter() - start, 3),
    }
    if frames is None:
        written = {**result, **({"checkpoints": earlier} if earlier else {})}
    else:
        written = {**stored, "checkpoints": {**earlier, str(frames): result}}
    atomic_write_json(target, written)
    return result, True


def _checkpoint_at(folder: Path, frames: int) -> Path:
    """``RUN/checkpoints/checkpoint_<frames>.pt``, or an error naming the frames there are."""
    if isinstance(frames, bool) or not isinstance(frames, int) or frames <= 0:
        raise CollabError(f"--frames {frames!r} must be a positive whole number of frames.")
    path = folder / "checkpoints" / f"checkpoint_{frames}.pt"
    if not path.is_file():
        there = sorted(checkpoint_frames(p) for p in checkpoints(folder))
        raise CollabError(
            f"run {folder} has no checkpoint at {frames} frames; it has {there or 'none'}."
        )
    return path


def _read(target: Path) -> dict[str, Any]:
    """The stored evaluations, or {} when there are none or the file is not a JSON object."""
    try:
        stored = json.loads(target.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return {}
    return stored if isinstance(stored, dict) else {}
