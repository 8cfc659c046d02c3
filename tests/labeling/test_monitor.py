"""CooperationMonitor gives what collab entropy's library function gives on the same frames,
relabels as coalition=se does, and reads MPE positions where the wrapper leaves them."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest

from collabmarl.entropy import GraphConfig, Trajectory, entropy_timeline
from collabmarl.errors import CollabError
from collabmarl.labeling import CooperationMonitor, DynamicConfig, coalition_update, window_graph
from collabmarl.pettingzoo import coalition_labels_v0

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from pettingzoo.mpe import simple_spread_v3

GRAPH = GraphConfig(alpha=1.0, tau=0.2)


def walk(n_frames=12, n_agents=5, d=2, seed=0):
    """Two clusters of agents drifting at random: positions [T, n, d]."""
    rng = np.random.default_rng(seed)
    start = np.where(np.arange(n_agents)[:, None] < n_agents // 2, 0.0, 3.0) + rng.normal(
        0, 0.3, (n_agents, d)
    )
    return start + np.cumsum(rng.normal(0, 0.05, (n_frames, n_agents, d)), axis=0)


def feed(monitor, frames):
    readings = []
    for t, frame in enumerate(frames):
        readings += monitor.step(frame, done=t == len(frames) - 1)
    return readings


@pytest.mark.parametrize("d", [2, 3])
def test_a_reading_is_the_timeline_of_collab_entropy(d):
    frames = walk(d=d)
    monitor = CooperationMonitor(5, labels=[0, 0, 1, 1, 1], graph=GRAPH, dt=0.1)
    (reading,) = feed(monitor, frames)
    want = entropy_timeline(
        Trajectory(frames, dt=0.1), graph=GRAPH, labels=[0, 0, 1, 1, 1], progress=False
    )
    pd.testing.assert_frame_equal(reading.timeline, want)
    assert reading.scalars()["H2"] == pytest.approx(want["H2"].mean())
    assert reading.scalars()["nmi"] == pytest.approx(want["nmi"].mean())
    assert reading.communities.tolist() == [int(c) for c in want["communities"].iloc[-1].split()]


def test_vectorised_env_copies_are_read_one_by_one():
    a, b = walk(seed=1), walk(seed=2)[:8]
    batched = CooperationMonitor(5, n_envs=2, labels=[0, 0, 1, 1, 1], graph=GRAPH, dt=0.1)
    readings = []
    for t in range(12):
        frame = np.stack([a[t], b[min(t, 7)]])
        readings += batched.step(frame, done=[t == 11, t == 7])
    assert [r.env for r in readings] == [1, 0]
    for reading, frames in zip(readings, (b, a), strict=True):
        single = CooperationMonitor(5, labels=[0, 0, 1, 1, 1], graph=GRAPH, dt=0.1)
        pd.testing.assert_frame_equal(reading.timeline, feed(single, frames)[0].timeline)


def test_without_labels_nmi_and_ari_are_nan():
    (reading,) = feed(CooperationMonitor(5, graph=GRAPH, dt=0.1), walk())
    assert np.isnan(reading.scalars()["nmi"]) and reading.labels is None


def test_relabel_is_the_se_update_on_the_last_episodes():
    dynamic = DynamicConfig(episodes=2, max_coalitions=3, graph=GraphConfig(alpha=1.0, tau=0.3,
                                                                            window=4))  # fmt: skip
    monitor = CooperationMonitor(5, labels=[0] * 5, dt=0.1, dynamic=dynamic)
    episodes = [walk(seed=s) for s in range(3)]
    for frames in episodes:
        feed(monitor, frames)
    update = monitor.relabel()
    w = window_graph([Trajectory(f, dt=0.1) for f in episodes[1:]], dynamic.graph)
    want = coalition_update(w, [0] * 5, 3)
    # the two clusters; the larger keeps the label all agents had
    assert update.labels.tolist() == want.labels.tolist() == [1, 1, 0, 0, 0]
    assert update.h2 == want.h2
    assert monitor.labels.tolist() == [1, 1, 0, 0, 0]


def test_shuffle_deals_the_se_coalitions_at_random_from_its_seed():
    def relabeled(shuffle):
        dynamic = {"episodes": 1, "graph": {"alpha": 1.0, "window": 3, "tau": 0.3}}
        monitor = CooperationMonitor(5, labels=[0] * 5, dt=0.1, dynamic=dynamic, shuffle=shuffle)
        feed(monitor, walk())
        return monitor.relabel().labels.tolist()

    se = relabeled(None)
    dealt = [relabeled(seed) for seed in range(8)]
    assert dealt == [relabeled(seed) for seed in range(8)]
    assert all(sorted(np.bincount(d)) == sorted(np.bincount(se)) == [2, 3] for d in dealt)
    assert len({tuple(d) for d in dealt}) > 1


def test_the_monitor_refuses_what_it_cannot_read():
    monitor = CooperationMonitor(5, graph=GRAPH)
    with pytest.raises(CollabError, match=r"positions has shape \(4, 2\); give \[5, d\] or"):
        monitor.step(np.zeros((4, 2)))
    with pytest.raises(CollabError, match=r"positions has 4 coordinates per agent; give 2 or 3"):
        monitor.step(np.zeros((5, 4)))
    with pytest.raises(CollabError, match=r"labels \[0, 1\] has 2 entries but the monitor"):
        monitor.set_labels([0, 1])
    with pytest.raises(CollabError, match=r"relabel needs the labels in force"):
        monitor.relabel()
    monitor.set_labels([0] * 5)
    with pytest.raises(CollabError, match=r"last 4 episodes \(dynamic.episodes\) but 0 have"):
        monitor.relabel()
    with pytest.raises(CollabError, match=r"n_envs=0 must be an integer of at least 1"):
        CooperationMonitor(5, n_envs=0)


def test_mpe_positions_and_velocities_are_the_observations_first_columns():
    env = coalition_labels_v0(simple_spread_v3.parallel_env(N=3), "roundrobin:3")
    world = env.unwrapped.world
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step({a: env.action_space(a).sample() for a in env.agents})
        for agent, body in zip(env.possible_agents, world.agents, strict=True):
            np.testing.assert_allclose(obs[agent][2:4], body.state.p_pos, rtol=1e-6)
            np.testing.assert_allclose(obs[agent][0:2], body.state.p_vel, rtol=1e-6)
