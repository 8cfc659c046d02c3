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

from collabmarl.errors import CollabError
from collabmarl.experiment.sources import episode_returns, latest_checkpoint
from collabmarl.runs import EVAL_FILE, atomic_write_json, checkpoint_fingerprint

__all__ = ["evaluate_run"]

FORMAT = 1


def evaluate_run(
    run: str | Path,
    *,
    episodes: int = 100,
    seed: int = 0,
    force: bool = False,
    trust_pickles: bool = False,
) -> tuple[dict[str, Any], bool]:
    """Evaluate a run's newest checkpoint on ``episodes`` deterministic episodes.

    The result goes to ``RUN/collab_eval.json``: per-episode returns (BenchMARL's definition:
    reward summed over the episode up to its first done, averaged over agents, then over
    groups), the checkpoint used and its sha256, the seed and the episode count. When that file
    already holds the same checkpoint, episodes and seed, it is returned as is.

    Args:
        run: a run folder (or a folder holding exactly one run).
        episodes: number of episodes, run as one vectorised VMAS env.
        seed: seed of the evaluation env (episode starts); the torch generator is restored.
        force: recompute even when a matching evaluation is stored.
        trust_pickles: also load runs that have only BenchMARL's pickles (see
            :func:`~collabmarl.experiment.build.load_run`).

    Returns:
        ``(evaluation, computed)``: the stored dictionary, and whether it was computed now.

    Raises:
        CollabError: if ``episodes`` < 1, or the folder holds no run or no checkpoint.
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise CollabError(f"--episodes {episodes!r} must be a positive integer, e.g. 100.")
    checkpoint = latest_checkpoint(run)
    if checkpoint.parent.name != "checkpoints":
        raise CollabError(
            f"evaluate takes a run folder, not the file {checkpoint}; pass the folder that holds "
            "checkpoints/ and config.pkl."
        )
    folder = checkpoint.parent.parent
    target = folder / EVAL_FILE
    fingerprint = checkpoint_fingerprint(checkpoint)
    relative = str(checkpoint.relative_to(folder))
    if target.is_file() and not force:
        try:
            stored = json.loads(target.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            stored = {}
        same = (
            stored.get("checkpoint") == relative
            and stored.get("checkpoint_sha256") == fingerprint
            and stored.get("episodes") == episodes
            and stored.get("seed") == seed
            and len(stored.get("returns", [])) == episodes
        )
        if same:
            return stored, False
    start = time.perf_counter()
    returns, group_returns, lengths, identity = episode_returns(
        folder, episodes=episodes, seed=seed, trust_pickles=trust_pickles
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
    atomic_write_json(target, result)
    return result, True
