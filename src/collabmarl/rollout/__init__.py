"""Rollouts, in one place: the step loop, uniform random actions and the VMAS state a rollout
records (:mod:`.play`), and episode returns (:mod:`.returns`).

It knows nothing of runs or experiments; what acts (a trained run's policy, or random actions on
a task) is :mod:`collabmarl.experiment.sources`, one layer up. ``collab entropy``, ``collab
render``, ``collab evaluate``, ``collab demo`` and training's relabeling all roll out through
here, so that a policy, or uniform random actions, behave the same in each.
"""

from collabmarl.rollout.play import (
    Policy,
    agent_states,
    kept_random_state,
    play,
    random_policy,
    random_rollout,
    record_rollout,
    vmas_env,
)
from collabmarl.rollout.returns import env_returns, rollout_returns

__all__ = [
    "Policy",
    "agent_states",
    "env_returns",
    "kept_random_state",
    "play",
    "random_policy",
    "random_rollout",
    "record_rollout",
    "rollout_returns",
    "vmas_env",
]
