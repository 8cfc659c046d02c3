"""Rollouts, in one place: the step loop and uniform random actions (:mod:`.play`), the agents'
positions and velocities a rollout records, per environment family (:mod:`.states`), and
episode returns (:mod:`.returns`).

It knows nothing of runs or experiments; what acts (a trained run's policy, or random actions on
a task) is :mod:`collabmarl.experiment.sources`, one layer up. ``collab entropy``, ``collab
render``, ``collab evaluate``, ``collab demo`` and training's relabeling all roll out through
here, so that a policy, or uniform random actions, behave the same in each.
"""

from collabmarl.rollout.play import (
    Policy,
    kept_random_state,
    play,
    random_policy,
    random_rollout,
    record_rollout,
)
from collabmarl.rollout.returns import env_returns, rollout_returns
from collabmarl.rollout.states import StateReader, agent_states, state_reader, vmas_env

__all__ = [
    "Policy",
    "StateReader",
    "agent_states",
    "env_returns",
    "kept_random_state",
    "play",
    "random_policy",
    "random_rollout",
    "record_rollout",
    "rollout_returns",
    "state_reader",
    "vmas_env",
]
