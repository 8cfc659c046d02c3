"""Final evaluation: the newest checkpoint of a run, many deterministic episodes (ERRATA item 12).

BenchMARL's marl-eval json reports ``absolute_metrics`` as the single best evaluation episode
ever seen, an optimistic bias. :func:`evaluate_run` re-evaluates the final policy instead and
stores every episode's return in ``RUN/collab_eval.json``, which reports then prefer.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path
from typing import Any

import torch

from collabmarl.errors import CollabError
from collabmarl.runs import atomic_write_json

__all__ = [
    "EVAL_FILE",
    "checkpoint_fingerprint",
    "episode_returns",
    "evaluate_run",
    "rollout_returns",
]

EVAL_FILE = "collab_eval.json"
"""Name of the final-evaluation file, beside the run's ``config.pkl``."""

FORMAT = 1


def checkpoint_fingerprint(path: str | Path) -> str:
    """sha256 of a checkpoint file, so that a stored evaluation is reused only for that file."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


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
    from collabmarl.experiment.rollout import latest_checkpoint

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


def episode_returns(
    run: Path, *, episodes: int, seed: int, trust_pickles: bool = False
) -> tuple[list[float], dict[str, list[float]], list[int], dict[str, Any]]:
    """Roll out the run's trained policy deterministically on ``episodes`` parallel episodes.

    Returns per-episode returns, per-group returns, episode lengths and the run's identity
    (``task``, ``algorithm``, ``run_seed``, ``frames``).
    """
    from torchrl.envs import Compose, TransformedEnv
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from collabmarl.experiment.rollout import load_trained

    experiment = load_trained(run, trust_pickles=trust_pickles)
    try:
        task = experiment.task
        with torch.random.fork_rng(), torch.no_grad():
            env = task.get_env_fun(
                num_envs=episodes,
                continuous_actions=experiment.continuous_actions,
                seed=seed,
                device="cpu",
            )()
            env = TransformedEnv(env, Compose(*task.get_env_transforms(env)))
            with set_exploration_type(ExplorationType.DETERMINISTIC):
                td = env.rollout(
                    max_steps=experiment.max_steps,
                    policy=experiment.policy,
                    auto_cast_to_device=True,
                    break_when_any_done=False,
                )
            env.close()
        total, per_group, lengths = rollout_returns(td, list(experiment.group_map))
        identity = {
            "task": task.name.lower(),
            "algorithm": experiment.algorithm_name,
            "run_seed": int(experiment.seed),
            "frames": int(experiment.total_frames),
        }
    finally:
        experiment.close()
    return (
        total.tolist(),
        {g: v.tolist() for g, v in per_group.items()},
        lengths.tolist(),
        identity,
    )


def rollout_returns(
    td: Any, groups: list[str]
) -> tuple[torch.Tensor, dict[str, torch.Tensor], torch.Tensor]:
    """Episode returns of a batched rollout ``td`` of shape ``(episodes, T)``.

    Each episode counts up to and including its first done, as in BenchMARL's evaluation
    logger: reward summed over time, averaged over the group's agents, then over groups.

    Returns ``(returns (episodes,), {group: returns (episodes,)}, lengths (episodes,))``.
    """
    done = td.get(("next", "done")).reshape(td.shape)  # (episodes, T)
    # alive[t] is True up to and including the first done.
    alive = (done.long().cumsum(-1) - done.long()) == 0
    per_group = {}
    for group in groups:
        reward = td.get(("next", group, "reward"))  # (episodes, T, n_agents, 1)
        per_step = reward.reshape(*td.shape, -1).mean(-1)
        per_group[group] = (per_step * alive).sum(-1)
    total = torch.stack(list(per_group.values())).mean(0)
    return total, per_group, alive.sum(-1)
