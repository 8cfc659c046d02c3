"""Roll out the trained policy of a run folder and record agents' states for the entropy toolkit."""

from __future__ import annotations

from pathlib import Path

import torch
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type

from collabmarl.entropy.trajectory import Trajectory, record_rollout
from collabmarl.errors import CollabError
from collabmarl.experiment.build import load_run
from collabmarl.experiment.collab import CollabExperiment
from collabmarl.experiment.task import CollabVmasTask
from collabmarl.labeling import resolve_labels
from collabmarl.runs import checkpoints, find_runs

__all__ = ["latest_checkpoint", "load_trained", "policy_rollout"]


def latest_checkpoint(source: str | Path) -> Path:
    """The newest checkpoint of a run: ``source`` is a checkpoint, a run folder, or a folder
    holding exactly one run (such as an ``experiment.save_folder``)."""
    source = Path(source)
    if source.is_file():
        return source
    if not source.is_dir():
        raise CollabError(f"run folder {str(source)!r} does not exist.")
    runs = find_runs(source)
    if not runs:
        raise CollabError(
            f"{source} holds no run: expected a config.pkl written by collab train or BenchMARL."
        )
    if len(runs) > 1:
        names = ", ".join(r.name for r in runs[:4])
        raise CollabError(f"{source} holds {len(runs)} runs ({names}, ...); pass one run folder.")
    found = checkpoints(runs[0])
    if not found:
        raise CollabError(
            f"run {runs[0]} has no checkpoint; train it with experiment.checkpoint_at_end=true "
            "or experiment.checkpoint_interval=N."
        )
    return found[0]


def load_trained(source: str | Path, *, trust_pickles: bool = False) -> CollabExperiment:
    """Rebuild a trained run for inference: its checkpoint loaded, its loggers off, so that
    nothing in the run folder's scalars or json changes. ``trust_pickles``: see
    :func:`~collabmarl.experiment.build.load_run`."""
    return load_run(
        latest_checkpoint(source),
        patch={"loggers": [], "create_json": False},
        trust_pickles=trust_pickles,
    )


def policy_rollout(
    source: str | Path,
    *,
    n_episodes: int = 1,
    n_steps: int | None = None,
    seed: int = 0,
    trust_pickles: bool = False,
) -> list[Trajectory]:
    """Record ``n_episodes`` episodes of a run's trained policy, acting deterministically.

    Positions and velocities come from the VMAS state of each agent; each trajectory carries
    the run's coalition labels (for NMI/ARI against communities) when it had any.
    """
    experiment = load_trained(source, trust_pickles=trust_pickles)
    task = experiment.task
    env = task.get_env_fun(
        num_envs=n_episodes,
        continuous_actions=experiment.continuous_actions,
        seed=seed,
        device=experiment.config.sampling_device,
    )()
    env = TransformedEnv(env, Compose(*task.get_env_transforms(env)))
    labels = None
    if isinstance(task, CollabVmasTask) and task.coalition.enabled:
        (group, agents), *rest = experiment.group_map.items()
        if not rest:
            labels = resolve_labels(task.coalition.parsed_layout, len(agents), group=group)
    steps = experiment.max_steps if n_steps is None else n_steps
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        trajectories = record_rollout(
            env,
            experiment.policy,
            n_steps=steps,
            seed=seed,
            labels=None if labels is None else labels.tolist(),
        )
    experiment.close()
    return trajectories
