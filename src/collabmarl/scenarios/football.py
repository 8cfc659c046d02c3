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
from benchmarl.experiment.callback import Callback

from collabmarl.errors import CollabError

__all__ = ["FootballGoals", "agents_per_group", "batch_goals", "goals", "goals_per_episode"]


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


def agents_per_group(config: dict[str, Any]) -> dict[str, int]:
    """Agents per group of VMAS football, from the task config: the blue team's group, the one
    whose labels and goals collab-marl reports."""
    return {"agent_blue": int(config["n_blue_agents"])}


class FootballGoals(Callback):
    """Goals scored and conceded on VMAS football, in training and in evaluation.

    The shaped return of football is mostly dense shaping, so it can rise while the team never
    scores. Logged in the scalars as

    - ``collection_<group>_goals_scored_per_episode`` (and ``conceded``) every iteration: goals
      over the episodes that ended in the collected batch, skipped when none ended;
    - ``eval_<group>_goals_scored_{min,mean,max}`` (and ``conceded``) at each evaluation;

    and in the marl-eval json as ``goals_scored`` / ``goals_conceded`` (one value per
    evaluation episode) at the same step as ``return``.
    """

    @property
    def group(self) -> str:
        groups = list(self.experiment.group_map)
        return next((g for g in groups if g.startswith("agent_blue")), groups[0])

    def on_batch_collected(self, batch: Any) -> None:
        group = self.group
        scored, conceded, episodes = batch_goals(batch, group=group)
        if episodes:
            self.experiment.logger.log(
                {
                    f"collection/{group}/goals_scored_per_episode": scored / episodes,
                    f"collection/{group}/goals_conceded_per_episode": conceded / episodes,
                },
                step=self.experiment.n_iters_performed,
            )

    def on_evaluation_end(self, rollouts: list[Any]) -> None:
        experiment = self.experiment
        group = self.group
        scored, conceded = goals_per_episode(rollouts, group=group)
        to_log: dict[str, float] = {}
        for name, values in (("goals_scored", scored), ("goals_conceded", conceded)):
            for stat in ("min", "mean", "max"):
                to_log[f"eval/{group}/{name}_{stat}"] = float(getattr(values, stat)())
        experiment.logger.log(to_log, step=experiment.n_iters_performed)
        writer = experiment.logger.json_writer
        if writer is not None:
            writer.write(
                metrics={"goals_scored": scored, "goals_conceded": conceded},
                total_frames=experiment.total_frames,
                evaluation_step=experiment.total_frames // experiment.config.evaluation_interval,
            )
