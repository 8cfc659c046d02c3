"""Goals in VMAS football, from the rollouts BenchMARL already records.

VMAS football (``vmas/scenarios/football.py``) ends an episode at the first goal and reports,
in each agent's ``info``, ``sparse_reward``: ``+scoring_reward`` on the step where the agent's
team scores, ``-scoring_reward`` where it concedes, 0 otherwise. Counting its signs on one agent
gives goals scored and conceded, independent of the dense shaping that dominates the return.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch

from collabmarl.errors import CollabError

__all__ = ["goals", "goals_per_episode", "batch_goals"]


def goals(sparse_reward: torch.Tensor) -> tuple[int, int]:
    """Goals ``(scored, conceded)`` in one episode from one agent's ``sparse_reward`` ``[T]``.

    >>> goals(torch.tensor([0.0, 0.0, 100.0]))
    (1, 0)
    >>> goals(torch.tensor([0.0, -100.0]))
    (0, 1)
    """
    s = sparse_reward.reshape(-1)
    return int((s > 0).sum()), int((s < 0).sum())


def goals_per_episode(
    rollouts: Sequence[Any], group: str = "agent_blue"
) -> tuple[torch.Tensor, torch.Tensor]:
    """Goals scored and conceded by ``group`` in each rollout (a TensorDict ``[T]``, cut at its
    first done), as float tensors ``[n_episodes]``, the shape BenchMARL's json writer takes."""
    scored, conceded = [], []
    for td in rollouts:
        key = ("next", group, "info", "sparse_reward")
        if key not in td.keys(include_nested=True):
            raise CollabError(
                f"rollout has no {key}; goals need VMAS football's info (group {group!r})"
            )
        done = td.get(("next", "done")).reshape(td.batch_size[0], -1).any(-1)
        end = int(done.nonzero()[0, 0]) + 1 if done.any() else td.batch_size[0]
        sparse = td.get(key)[:end].reshape(end, -1)[:, 0]  # every agent of a team gets the same
        s, c = goals(sparse)
        scored.append(s)
        conceded.append(c)
    return torch.tensor(scored, dtype=torch.float), torch.tensor(conceded, dtype=torch.float)


def batch_goals(batch: Any, group: str = "agent_blue") -> tuple[int, int, int]:
    """Goals scored and conceded by ``group``, and episodes ended, in a collected batch of any
    batch shape (BenchMARL's ``[n_envs, T]`` for VMAS).

    An episode ends at its first goal or at ``max_steps``, and ``sparse_reward`` is non-zero
    only on a goal's step, so ``scored / episodes`` is the fraction of the batch's finished
    episodes that the team won; an episode that began in an earlier batch counts in the batch
    where it ends.
    """
    key = ("next", group, "info", "sparse_reward")
    if key not in batch.keys(include_nested=True):
        raise CollabError(f"batch has no {key}; goals need VMAS football's info (group {group!r})")
    sparse = batch.get(key)
    sparse = sparse.reshape(*batch.batch_size, -1)[..., 0]  # every agent of a team gets the same
    scored, conceded = goals(sparse)
    episodes = int(batch.get(("next", "done")).sum())
    return scored, conceded, episodes
