"""Episode returns of a rollout, as BenchMARL's evaluation logger defines them."""

from __future__ import annotations

from typing import Any

import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from collabmarl.rollout.play import Policy, random_policy

__all__ = ["env_returns", "rollout_returns"]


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


def env_returns(
    env: Any, policy: Policy | None, *, max_steps: int, seed: int
) -> tuple[torch.Tensor, dict[str, torch.Tensor], torch.Tensor]:
    """:func:`rollout_returns` of one rollout of every vectorised copy of ``env`` (a TorchRL
    multi-agent env) for ``max_steps`` steps; ``policy`` acts deterministically, None: uniform
    random actions seeded with ``seed``. The global torch generator is left as it was."""
    with torch.random.fork_rng(), torch.no_grad():
        act = policy or random_policy(env, torch.Generator().manual_seed(seed))
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            td = env.rollout(
                max_steps=max_steps,
                policy=act,
                auto_cast_to_device=True,
                break_when_any_done=False,
            )
    # each group's reward is (group, "reward"); a SerialEnv (PettingZoo, MAgent2) has no
    # group_map of its own
    groups = [key[0] for key in env.full_reward_spec.keys(True, True)]
    return rollout_returns(td, groups)
