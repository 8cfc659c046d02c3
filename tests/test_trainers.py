"""Stable-Baselines3 on a coalition-labeled MPE env through SuperSuit's parameter sharing: PPO
learns briefly, every row of every step carries its agent's label, the monitor's values reach
SB3's logger, and relabeling reaches every env copy. collabmarl.trainers imports no trainer
until it is called."""

from __future__ import annotations

import re
import subprocess
import sys
import warnings

import numpy as np
import pandas as pd
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import configure

# names, not the module: supersuit's module __getattr__ raises ImportError, which breaks doctest's
# collection of this file
from supersuit import concat_vec_envs_v1, pettingzoo_env_to_vec_env_v1

from collabmarl.errors import CollabError
from collabmarl.pettingzoo import coalition_labels_v0
from collabmarl.trainers import live_wrappers, sb3_callback, sb3_vec_env

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from pettingzoo.mpe import simple_adversary_v3, simple_spread_v3

MPE = {"positions": slice(2, 4), "velocities": slice(0, 2), "dt": 0.1}
"""Where an MPE agent's own observation holds its position and velocity."""


def spread(layout="roundrobin:3", **kwargs):
    env = simple_spread_v3.parallel_env(N=3, max_cycles=25, continuous_actions=True)
    return coalition_labels_v0(env, layout, "onehot", **kwargs)


def vectorised(env, copies=2, num_cpus=0):
    vec = pettingzoo_env_to_vec_env_v1(env)
    return concat_vec_envs_v1(vec, copies, num_cpus=num_cpus, base_class="stable_baselines3")


class RowCheck(BaseCallback):
    """Asserts, at every step, that row r of the observations lies in the space and ends with
    the one-hot label of agent r mod n in its env copy, r // n; ``labels(e)`` gives them."""

    def __init__(self, labels, n_agents=3):
        super().__init__()
        self.labels, self.n, self.rows_seen = labels, n_agents, 0

    def _on_step(self):
        obs = self.locals["new_obs"]
        space = self.training_env.observation_space
        for r, row in enumerate(obs):
            assert space.contains(row.astype(space.dtype))
            label = self.labels(r // self.n)[r % self.n]
            assert row[18:].tolist() == np.eye(3)[label].tolist(), (r, row[18:], label)
            self.rows_seen += 1
        return True


def test_ppo_learns_with_labels_in_every_row_and_logs_the_monitor(tmp_path):
    env = spread()
    vec = vectorised(env)
    monitor = sb3_callback(env, **MPE)
    check = RowCheck(lambda e: [0, 1, 2])
    model = PPO("MlpPolicy", vec, n_steps=25, batch_size=50, n_epochs=1, device="cpu")
    assert model.observation_space.shape == (18 + 3,)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(total_timesteps=300, callback=CallbackList([check, monitor]))
    assert check.rows_seen == 300
    assert len(monitor.readings) == 4  # 2 copies x 50 steps / 25-step episodes
    assert {r.env for r in monitor.readings} == {0, 1}
    assert all(len(r.timeline) == 25 for r in monitor.readings)
    assert all(r.labels.tolist() == [0, 1, 2] for r in monitor.readings)
    logged = pd.read_csv(tmp_path / "progress.csv")
    h2 = [r.scalars()["H2"] for r in monitor.readings]
    assert logged["collab/H2"].notna().all()
    # each dump averages the episodes that ended since the last one
    assert logged["collab/H2"].mean() == pytest.approx(np.mean([np.mean(h2[:2]), np.mean(h2[2:])]))


def test_relabeling_reaches_every_env_copy_and_the_carried_observation():
    # tau above every weight: no edges, so the communities are single agents, kept as three
    # coalitions, where the start (single) had one
    dynamic = {"max_coalitions": 3, "episodes": 2, "graph": {"tau": 10.0, "window": 5}}
    env = spread("se", dynamic=dynamic)
    vec = vectorised(env)
    monitor = sb3_callback(env, **MPE, relabel_every=1, dynamic=dynamic)
    copies = live_wrappers(vec)
    check = RowCheck(lambda e: list(copies[e].labels.values()))
    model = PPO("MlpPolicy", vec, n_steps=25, batch_size=50, n_epochs=1, device="cpu")
    model.learn(total_timesteps=300, callback=CallbackList([check, monitor]))
    # each rollout (25 steps) ends 2 episodes, enough for an update
    update, again = monitor.updates
    assert sorted(update.labels.tolist()) == [0, 1, 2] and update.changed == 2
    assert again.labels.tolist() == update.labels.tolist() and again.changed == 0
    for wrapper in [env, *copies]:
        assert list(wrapper.labels.values()) == update.labels.tolist()
    carried = model._last_obs.reshape(2, 3, -1)[..., 18:]
    assert (carried == np.eye(3)[update.labels]).all()
    assert monitor.readings[-1].labels.tolist() == update.labels.tolist()


def test_labels_are_in_every_row_with_env_copies_in_other_processes():
    vec = vectorised(spread([2, 0, 1]), copies=3, num_cpus=2)
    try:
        obs = vec.reset()
        for _ in range(3):
            assert (obs.reshape(3, 3, -1)[..., 18:] == np.eye(3)[[2, 0, 1]]).all()
            obs, *_ = vec.step(np.stack([vec.action_space.sample() for _ in range(9)]))
        with pytest.raises(CollabError, match=r"out of this process.*num_cpus=0"):
            live_wrappers(vec)
    finally:
        vec.close()


def test_sb3_vec_env_seeds_each_copy_as_sb3_does():
    # SuperSuit's own SB3 wrapper cannot be seeded: its vector env has no seed()
    with pytest.raises(AttributeError, match=r"seed"):
        PPO("MlpPolicy", vectorised(spread()), seed=0, device="cpu")
    vec = sb3_vec_env(spread(), 2)
    assert vec.seed(3) == [3, 3, 3, 4, 4, 4]
    rows = vec.reset().reshape(2, 3, -1)
    for copy, seed in enumerate((3, 4)):
        raw = simple_spread_v3.parallel_env(N=3, max_cycles=25, continuous_actions=True)
        obs, _ = raw.reset(seed=seed)
        assert (
            rows[copy, :, :18] == np.stack([obs[a] for a in ("agent_0", "agent_1", "agent_2")])
        ).all()
    assert not (vec.reset() == rows.reshape(6, -1)).all()  # the seed is used once

    def trained(seed):
        model = PPO("MlpPolicy", sb3_vec_env(spread(), 2), n_steps=25, batch_size=50,
                    n_epochs=1, seed=seed, device="cpu")  # fmt: skip
        model.learn(total_timesteps=50)
        return np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()])

    first, again, other = trained(5), trained(5), trained(6)
    assert (first == again).all()
    assert not np.allclose(first, other)


def test_the_callback_refuses_what_it_cannot_do():
    with pytest.raises(CollabError, match=r"layout 'roundrobin:3'; wrap it with layout='se'"):
        sb3_callback(spread(), **MPE, relabel_every=1)
    two_groups = coalition_labels_v0(simple_adversary_v3.parallel_env(), "se")
    with pytest.raises(CollabError, match=r"the groups adversary, agent"):
        sb3_callback(two_groups, **MPE, relabel_every=1)
    with pytest.raises(CollabError, match=r"env is a \w+; give the coalition_labels_v0"):
        sb3_callback(simple_spread_v3.parallel_env(), **MPE)
    with pytest.raises(CollabError, match=r"relabel_every=0 must be a number of rollouts"):
        sb3_callback(spread("se"), **MPE, relabel_every=0)


def test_importing_collabmarl_needs_no_trainer():
    code = (
        "import sys, collabmarl, collabmarl.trainers\n"
        "print(sorted(m for m in ('stable_baselines3', 'supersuit', 'ray.rllib', 'skrl')"
        " if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


def test_the_learning_check_runs_and_prints_a_score_before_and_after_training(
    benchmark_script, monkeypatch, capsys
):
    """``benchmarks/sb3_learning.py --smoke``: one seed, one rollout, a score per variant before
    and after training, and a summary row per variant."""
    bench = benchmark_script("sb3_learning")
    monkeypatch.setattr(sys, "argv", ["sb3_learning.py", "--smoke"])
    bench.main()
    out = capsys.readouterr().out
    runs = re.findall(r"^(bare|one-hot label) +0 +(\S+) +(\S+)$", out, re.M)
    assert [r[0] for r in runs] == ["bare", "one-hot label"], out
    assert all(np.isfinite(float(v)) for r in runs for v in r[1:])
    assert len(re.findall(r"^(bare|one-hot label) +mean ", out, re.M)) == 2
