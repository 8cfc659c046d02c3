"""RLlib (new API stack) on a coalition-labeled MPE env: PPO with one policy shared by the agents
trains one iteration; its RLModule sees the label columns, and the cooperation monitor's values
reach ``result["env_runners"]``, equal to what the monitor gives on the episodes' observations
recorded step by step."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
from ray.tune.registry import register_env

from collabmarl.entropy import GraphConfig
from collabmarl.errors import CollabError
from collabmarl.pettingzoo import CooperationMonitor, coalition_labels_v0
from collabmarl.sweep.ray_executor import RaySession
from collabmarl.trainers import coalition_wrapper, rllib_callback

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from pettingzoo.mpe import simple_spread_v3

MPE = {"positions": [2, 3], "velocities": slice(0, 2), "dt": 0.1}
"""Where an MPE agent's own observation holds its position and velocity: the two forms the
callback takes, a list of columns (NumPy's mixed indexing once put those first) and a slice."""
LABELS = [2, 0, 1]


def spread():
    return simple_spread_v3.parallel_env(N=3, max_cycles=25, continuous_actions=True)


@pytest.fixture(scope="module")
def ray_home(tmp_path_factory):
    """A 1-CPU local Ray instance on loopback (RaySession), with $HOME an empty folder, and
    the run folder that every RLlib Algorithm makes (Ray Tune's ~/ray_results, read from $HOME
    when Ray is imported) in it too."""
    home = tmp_path_factory.mktemp("home")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HOME", str(home))
        results = str(home / "ray_results")
        mp.setattr("ray.tune.trainable.trainable.DEFAULT_STORAGE_PATH", results)
        for key in ("RAY_ADDRESS", "RAY_AUTH_TOKEN", "RAY_AUTH_TOKEN_PATH", "RAY_AUTH_MODE"):
            mp.delenv(key, raising=False)
        with RaySession(num_cpus=1):
            yield home
    assert not (home / ".ray").exists(), "Ray wrote under $HOME"


def test_ppo_sees_the_labels_and_logs_the_monitor(ray_home):
    register_env("labeled_spread", lambda _: ParallelPettingZooEnv(
        coalition_labels_v0(spread(), LABELS, "onehot")))  # fmt: skip
    monitors = []

    class Monitor(rllib_callback(**MPE)):
        def __init__(self):
            super().__init__()
            monitors.append(self)

    frames: dict[str, list] = {}  # each episode's observations, step by step

    def record(*, episode, **_):
        frames.setdefault(episode.id_, []).append(episode.get_observations(-1))

    config = (
        PPOConfig()
        .environment("labeled_spread")
        .env_runners(num_env_runners=0, rollout_fragment_length=60)
        .multi_agent(policies={"shared"}, policy_mapping_fn=lambda agent, *a, **k: "shared")
        .training(train_batch_size_per_learner=120, minibatch_size=60, num_epochs=1)
        .callbacks(Monitor, on_episode_step=record)
        .debugging(seed=0)
    )
    algo = config.build_algo()
    assert algo.logdir.startswith(str(ray_home))
    try:
        raw = spread().observation_space("agent_0").shape[0]
        assert algo.get_module("shared").observation_space.shape == (raw + 3,)
        result = algo.train()
    finally:
        algo.stop()

    # RLlib makes an instance for the algorithm and one for its (local) env runner
    (monitor,) = [m for m in monitors if m.readings]
    # 120 steps in two samples of 60: episodes end at 25, 50, 75 and 100; the third is cut in two
    assert len(monitor.readings) == 4
    # the same readings from the observations recorded step by step, labels in their columns
    episodes = [ep for ep in frames.values() if len(ep) == 25]
    assert len(episodes) == 4
    for reading, episode in zip(monitor.readings, episodes, strict=True):
        obs = np.stack([[step[a] for a in ("agent_0", "agent_1", "agent_2")] for step in episode])
        assert (obs[..., raw:] == np.eye(3)[LABELS]).all()
        expected = CooperationMonitor(3, labels=LABELS, graph=GraphConfig(), dt=0.1)
        for t in range(24):
            assert expected.step(obs[t, :, 2:4], obs[t, :, 0:2]) == []
        (last,) = expected.step(obs[24, :, 2:4], obs[24, :, 0:2], done=True)
        assert reading.labels.tolist() == LABELS
        assert reading.scalars() == pytest.approx(last.scalars(), nan_ok=True)
    logged = result["env_runners"]["collab"]
    for key in ("H1", "H2", "Hinf", "n_communities", "nmi", "ari"):
        # two samples of two episodes each: the mean of their means is the mean
        mean = np.mean([r.scalars()[key] for r in monitor.readings])
        assert logged[key] == pytest.approx(mean), key


def test_an_env_without_the_wrapper_is_named():
    assert coalition_wrapper(ParallelPettingZooEnv(spread())) is None
    labeled = coalition_labels_v0(spread(), "single")
    assert coalition_wrapper(ParallelPettingZooEnv(labeled)) is labeled
    callback = rllib_callback(**MPE)()
    with pytest.raises(CollabError, match=r"no coalition_labels_v0 wrapper; make the RLlib env"):
        callback.on_episode_end(episode=None, env=ParallelPettingZooEnv(spread()), env_index=0)
