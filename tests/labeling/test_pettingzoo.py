"""coalition_labels_v0 on real PettingZoo envs (MPE, SISL, MAgent2, classic): PettingZoo's own API
tests, every observation inside its space, and the labels where the layout puts them, checked
against the unwrapped env stepped with the same seed and actions."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
import torch
from pettingzoo.classic import rps_v2, tictactoe_v3
from pettingzoo.sisl import multiwalker_v9, pursuit_v4, waterworld_v4
from pettingzoo.test import api_test, parallel_api_test

# names, not the module: supersuit's module __getattr__ raises ImportError, which breaks doctest's
# collection of this file
from supersuit import agent_indicator_v0, dtype_v0, observation_lambda_v0

from collabmarl.errors import CollabError
from collabmarl.labeling import coalition_means
from collabmarl.pettingzoo import (
    AECCoalitionLabels,
    CoalitionLabelsParallel,
    agent_groups,
    coalition_labels_v0,
)

with warnings.catch_warnings():  # PettingZoo 1.25 warns that MPE moves to mpe2
    warnings.simplefilter("ignore", DeprecationWarning)
    from pettingzoo.mpe import (
        simple_adversary_v3,
        simple_crypto_v3,
        simple_spread_v3,
        simple_tag_v3,
        simple_world_comm_v3,
    )

ADVERSARY = {"adversary": "single", "agent": "contiguous:2"}
TAG = {"adversary": "contiguous:2", "agent": "single"}
CASES = [
    # module, kwargs, layout, encoding, aggregate, the labels the layout gives
    (simple_spread_v3, {}, "roundrobin:3", "scalar", False, [0, 1, 2]),
    (simple_spread_v3, {"N": 4}, "contiguous:2", "onehot", True, [0, 0, 1, 1]),
    (simple_adversary_v3, {}, ADVERSARY, "onehot", True, [0, 0, 1]),
    (simple_tag_v3, {}, TAG, "scalar", True, [0, 0, 1, 0]),
    (pursuit_v4, {"max_cycles": 30}, "roundrobin:3", "onehot", True, [0, 1, 2, 0, 1, 2, 0, 1]),
    (multiwalker_v9, {"max_cycles": 30}, [1, 0, 1], "scalar", False, [1, 0, 1]),
    (waterworld_v4, {"max_cycles": 30}, "individual", "onehot", True, [0, 1]),
]
IDS = [f"{c[0].__name__.split('.')[-1]}-{c[3]}{'-aggregate' if c[4] else ''}" for c in CASES]


def wrap(module, kwargs, layout, encoding, aggregate, parallel=True):
    env = module.parallel_env(**kwargs) if parallel else module.env(**kwargs)
    return coalition_labels_v0(env, layout, encoding, aggregate)


@pytest.mark.parametrize(("module", "kwargs", "layout", "encoding", "aggregate", "labels"), CASES,
                         ids=IDS)  # fmt: skip
def test_parallel_api_test_passes(module, kwargs, layout, encoding, aggregate, labels):
    env = wrap(module, kwargs, layout, encoding, aggregate)
    assert isinstance(env, CoalitionLabelsParallel)
    parallel_api_test(env, num_cycles=30)


@pytest.mark.parametrize(("module", "kwargs", "layout", "encoding", "aggregate", "labels"), CASES,
                         ids=IDS)  # fmt: skip
def test_api_test_passes_on_the_aec_env(module, kwargs, layout, encoding, aggregate, labels):
    env = wrap(module, kwargs, layout, encoding, aggregate, parallel=False)
    assert isinstance(env, AECCoalitionLabels)
    api_test(env, num_cycles=30)


def expected(env, raw, labels, encoding, aggregate):
    """What the wrapper must return for the raw observations ``raw`` (every agent present), by
    the definitions of CoalitionLabel: the label features, then the coalition mean
    (coalition_means)."""
    agents = env.possible_agents
    groups = {a: g for g, members in agent_groups(agents).items() for a in members}
    out = {}
    for agent in raw:
        obs = raw[agent]
        group = [a for a in agents if groups[a] == groups[agent]]
        lab = [labels[agents.index(a)] for a in group]
        k = max(lab) + 1
        row = (
            [float(labels[agents.index(agent)])]
            if encoding == "scalar"
            else np.eye(k)[labels[agents.index(agent)]].tolist()
        )
        parts = [obs, np.broadcast_to(np.asarray(row, obs.dtype), (*obs.shape[:-1], len(row)))]
        if aggregate:
            means = coalition_means(torch.tensor(lab)).double().numpy()
            stack = np.stack([raw[a].reshape(-1) for a in group]).astype(np.float64)
            parts.append((means @ stack)[group.index(agent)].reshape(obs.shape).astype(obs.dtype))
        out[agent] = np.concatenate(parts, axis=-1)
    return out


@pytest.mark.parametrize(("module", "kwargs", "layout", "encoding", "aggregate", "labels"), CASES,
                         ids=IDS)  # fmt: skip
def test_every_observation_lies_in_its_space_and_carries_the_layouts_labels(
    module, kwargs, layout, encoding, aggregate, labels
):
    env = wrap(module, kwargs, layout, encoding, aggregate)
    raw = module.parallel_env(**kwargs)
    assert list(env.labels.values()) == labels
    for episode in range(2):
        obs, _ = env.reset(seed=episode)
        raw_obs, _ = raw.reset(seed=episode)
        steps = 0
        while env.agents and steps < 30:
            want = expected(env, raw_obs, labels, encoding, aggregate)
            assert obs.keys() == want.keys()
            for agent, o in obs.items():
                space = env.observation_space(agent)
                assert space.contains(o), (agent, o)
                assert o.dtype == space.dtype
                np.testing.assert_allclose(o, want[agent], rtol=1e-6, atol=1e-6)
            actions = {a: env.action_space(a).sample() for a in env.agents}
            obs, *_ = env.step(actions)
            raw_obs, *_ = raw.step(actions)
            steps += 1
        assert steps > 0


def test_the_state_gains_every_agents_label_features():
    env = coalition_labels_v0(simple_spread_v3.parallel_env(N=4), "contiguous:2", "onehot")
    raw = simple_spread_v3.parallel_env(N=4)
    env.reset(seed=3)
    raw.reset(seed=3)
    state = env.state()
    assert state.shape == env.state_space.shape == (raw.state_space.shape[0] + 4 * 2,)
    np.testing.assert_array_equal(state[: raw.state().size], raw.state())
    np.testing.assert_array_equal(state[-8:], [1, 0, 1, 0, 0, 1, 0, 1])
    assert env.state_space.contains(state)
    aec = coalition_labels_v0(simple_spread_v3.env(N=4), "contiguous:2")
    aec.reset(seed=3)
    np.testing.assert_array_equal(aec.state()[-4:], [0, 0, 1, 1])
    assert aec.state_space.contains(aec.state())


def test_an_env_without_a_state_keeps_having_none():
    env = coalition_labels_v0(pursuit_v4.parallel_env(), "single")
    assert not hasattr(env, "state_space")
    env.reset(seed=0)
    with pytest.raises(NotImplementedError):
        env.state()


def test_an_image_gains_constant_label_planes_channels_last():
    env = coalition_labels_v0(pursuit_v4.parallel_env(), "contiguous:2", "onehot")
    obs, _ = env.reset(seed=0)
    assert env.observation_space("pursuer_0").shape == (7, 7, 3 + 2)
    assert (obs["pursuer_0"][..., 3:] == [1, 0]).all()
    assert (obs["pursuer_7"][..., 3:] == [0, 1]).all()


def test_observation_space_is_the_same_object_on_every_call():
    env = coalition_labels_v0(simple_spread_v3.parallel_env(), "single")
    assert env.observation_space("agent_0") is env.observation_space("agent_0")
    assert env.observation_spaces["agent_1"] is env.observation_space("agent_1")


def highs_differ(space, agent):
    """waterworld's Box with highs 1, 2, 3, 1, 2, 3, ... times its own, through SuperSuit."""
    high = space.high * (1 + np.arange(space.shape[0]) % 3)
    return gymnasium.spaces.Box(space.low, high.astype(space.dtype), dtype=space.dtype)


def test_bounds_hold_for_a_box_whose_highs_differ_where_agent_indicator_v0s_do_not():
    def make():
        return observation_lambda_v0(
            waterworld_v4.parallel_env(), lambda obs, space, agent: obs, highs_differ
        )

    indicator = agent_indicator_v0(make())
    obs, _ = indicator.reset(seed=0)
    assert not indicator.observation_space("pursuer_0").contains(obs["pursuer_0"])
    env = coalition_labels_v0(make(), "individual", "onehot")
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        assert all(env.observation_space(a).contains(o) for a, o in obs.items())
        obs, *_ = env.step({a: env.action_space(a).sample() for a in env.agents})


def walk_until_one_falls(envs, seed):
    """Step the multiwalker envs with the same seeded random actions until a walker has left
    the first; returns the last observations of each and the walker that left."""
    first = envs[0]
    for e in envs:
        e.reset(seed=seed)
    rng = np.random.default_rng(seed)
    while len(first.agents) == len(first.possible_agents):
        actions = {a: rng.uniform(-1, 1, 4).astype(np.float32) for a in first.agents}
        observations = [e.step(actions)[0] for e in envs]
    (gone,) = set(first.possible_agents) - set(first.agents)
    return observations, gone


def test_agents_that_leave_keep_their_label_and_come_back_with_it():
    # a walker that falls leaves the env (remove_on_fall) and the others walk on
    kwargs = {"terminate_on_fall": False, "remove_on_fall": True, "max_cycles": 300}
    envs = [
        coalition_labels_v0(multiwalker_v9.parallel_env(**kwargs), "individual"),
        coalition_labels_v0(multiwalker_v9.parallel_env(**kwargs), "single", aggregate=True),
        multiwalker_v9.parallel_env(**kwargs),
    ]
    env = envs[0]
    # a seed where walker_0 or walker_1 falls, so that the others' places in env.agents move
    seed = next(s for s in range(20) if walk_until_one_falls(envs[:1], s)[1] != "walker_2")
    (obs, mean_obs, raw_obs), gone = walk_until_one_falls(envs, seed)
    staying = [a for a in env.possible_agents if a != gone]
    assert env.agents == staying
    actions = {a: np.zeros(4, np.float32) for a in staying}
    obs, mean_obs, raw_obs = (e.step(actions)[0] for e in envs)
    assert {a: o[-1] for a, o in obs.items()} == {a: int(a[-1]) for a in staying}
    present = np.mean([raw_obs[a] for a in staying], axis=0)
    for agent in staying:
        np.testing.assert_allclose(mean_obs[agent][-31:], present, rtol=1e-6, atol=1e-6)
    obs, _ = env.reset(seed=1)
    assert {a: o[-1] for a, o in obs.items()} == {"walker_0": 0, "walker_1": 1, "walker_2": 2}


def test_set_labels_between_episodes_and_mid_episode():
    env = coalition_labels_v0(
        simple_spread_v3.parallel_env(N=4), "se", "onehot", dynamic={"max_coalitions": 3}
    )
    assert env.labels == dict.fromkeys(env.possible_agents, 0)  # dynamic.start: single
    env.set_labels([0, 1, 2, 2])
    obs, _ = env.reset(seed=0)
    assert obs["agent_3"][-3:].tolist() == [0, 0, 1]
    env.set_labels({"agent_3": 0})
    assert env.labels == {"agent_0": 0, "agent_1": 1, "agent_2": 2, "agent_3": 0}
    assert obs["agent_3"][-3:].tolist() == [0, 0, 1]  # what was returned stays as it was
    assert env.relabel(obs)["agent_3"][-3:].tolist() == [1, 0, 0]
    obs, *_ = env.step({a: env.action_space(a).sample() for a in env.agents})
    assert obs["agent_3"][-3:].tolist() == [1, 0, 0]
    assert env.state()[-3:].tolist() == [1, 0, 0]


def test_set_labels_is_refused_past_the_coalitions_the_space_holds():
    env = coalition_labels_v0(simple_spread_v3.parallel_env(), "se", dynamic={"max_coalitions": 2})
    with pytest.raises(CollabError, match=r"must lie in 0..1.*dynamic=\{'max_coalitions': 3\}"):
        env.set_labels([0, 1, 2])
    static = coalition_labels_v0(simple_spread_v3.parallel_env(), "contiguous:2", "onehot")
    with pytest.raises(CollabError, match=r"0..1: the observation space holds 2.*layout='se'"):
        static.set_labels([2, 0, 0])
    with pytest.raises(CollabError, match=r"has 2 entries but the env has 3 possible_agents"):
        static.set_labels([0, 1])
    with pytest.raises(CollabError, match=r"\['agent_9'\], which are not agents of this env"):
        static.set_labels({"agent_9": 0})
    with pytest.raises(CollabError, match=r"labels \[-1, 0, 0\] .* a label is its coalition's"):
        static.set_labels([-1, 0, 0])
    with pytest.raises(CollabError, match=r"label 0.5, which is not an integer"):
        static.set_labels([0, 0.5, 1])
    assert static.labels == {"agent_0": 0, "agent_1": 0, "agent_2": 1}


def test_the_wrapper_of_an_aec_env_takes_labels_too():
    env = coalition_labels_v0(simple_spread_v3.env(), "single", dynamic=None)
    env.reset(seed=0)
    env.set_labels([0, 0, 0])
    obs, *_ = env.last()
    assert obs[-1] == 0


@pytest.mark.parametrize(
    ("layout", "match"),
    [
        ("[0,1]", r"coalition.layout=\[0,1\] has 2 labels but group 'agent' has 3 agents"),
        ("contiguous:4", r"asks for 4 coalitions but group 'agent' has only 3 agents"),
        ("blocks:2", r"'blocks:2' is not a known layout"),
        ({"agent": "single"}, r"gives no layout for group 'adversary'"),
        ({"adversary": "single", "agent": "single", "agnt": "single"},
         r"names the group 'agnt', which this env does not have; its groups are adversary, agent"),
        ("auto", r"auto stands for a BenchMARL task's default"),
        ("none", r"none adds nothing; use the env unwrapped"),
    ],
)  # fmt: skip
def test_layout_errors_are_those_of_coalition_layout(layout, match):
    module = simple_spread_v3 if isinstance(layout, str) else simple_adversary_v3
    with pytest.raises(CollabError, match=match):
        coalition_labels_v0(module.parallel_env(), layout)


def test_a_static_layout_refuses_dynamic_settings_and_se_starts_from_them():
    with pytest.raises(CollabError, match=r"coalition.dynamic is set but coalition.layout"):
        coalition_labels_v0(simple_spread_v3.parallel_env(), "single", dynamic={"episodes": 2})
    with pytest.raises(CollabError, match=r"gives label 2 .*max_coalitions=2 allows labels"):
        coalition_labels_v0(
            simple_spread_v3.parallel_env(), "se",
            dynamic={"start": "individual", "max_coalitions": 2},
        )  # fmt: skip
    with pytest.raises(CollabError, match=r"encoding='binary' is unknown"):
        coalition_labels_v0(simple_spread_v3.parallel_env(), "single", "binary")


def test_spaces_that_cannot_take_a_label_are_refused_by_agent_and_the_fix_works():
    with pytest.raises(
        CollabError, match=r"agent 'player_0' observes Discrete\(4\); .*flatten"
    ) as err:
        coalition_labels_v0(rps_v2.parallel_env(), "single")
    with pytest.raises(CollabError, match=r"agent 'player_1' observes Dict\("):
        coalition_labels_v0(tictactoe_v3.env(), "individual")
    # the error's fix, as it spells it (SuperSuit's flatten_v0 fails on a Discrete space)
    assert "observation_lambda_v0(env, lambda obs, space: gymnasium.spaces.flatten(space, obs), " \
        "gymnasium.spaces.flatten_space)" in str(err.value)  # fmt: skip
    flat = observation_lambda_v0(rps_v2.parallel_env(),
                                 lambda obs, space: gymnasium.spaces.flatten(space, obs),
                                 gymnasium.spaces.flatten_space)  # fmt: skip
    env = coalition_labels_v0(flat, "individual")
    parallel_api_test(env, num_cycles=20)
    obs, _ = env.reset(seed=0)
    for label, agent in enumerate(env.possible_agents):
        assert obs[agent] in env.observation_space(agent)
        assert obs[agent][:4].sum() == 1 and obs[agent][-1] == label  # one-hot move, then label


def test_aggregate_is_refused_for_a_coalition_whose_spaces_differ():
    def make():
        def per_agent(space, agent):
            return highs_differ(space, agent) if agent == "pursuer_1" else space

        return observation_lambda_v0(
            waterworld_v4.parallel_env(), lambda obs, space, agent: obs, per_agent
        )

    with pytest.raises(CollabError, match=r"coalition 0 of group 'pursuer' holds 'pursuer_0'"):
        coalition_labels_v0(make(), "single", aggregate=True)
    env = coalition_labels_v0(make(), "se", aggregate=True, dynamic={"start": "individual"})
    with pytest.raises(CollabError, match=r"put agents whose spaces differ in different"):
        env.set_labels([0, 0])
    assert env.labels == {"pursuer_0": 0, "pursuer_1": 1}


def test_an_integer_image_takes_a_label_but_not_a_mean():
    uint8 = dtype_v0(pursuit_v4.parallel_env(), np.uint8)
    env = coalition_labels_v0(uint8, "contiguous:2")
    obs, _ = env.reset(seed=0)
    assert obs["pursuer_7"].dtype == np.uint8 and (obs["pursuer_7"][..., 3] == 1).all()
    with pytest.raises(CollabError, match=r"integer dtype uint8, which cannot hold a coalition"):
        coalition_labels_v0(dtype_v0(pursuit_v4.parallel_env(), np.uint8), "single",
                            aggregate=True)  # fmt: skip


def test_a_non_pettingzoo_env_is_refused():
    with pytest.raises(CollabError, match=r"not a PettingZoo ParallelEnv or AECEnv"):
        coalition_labels_v0(gymnasium.make("CartPole-v1"), "single")


@pytest.mark.parametrize(
    "module", [simple_adversary_v3, simple_tag_v3, simple_world_comm_v3, simple_crypto_v3]
)
def test_agent_groups_are_those_of_benchmarls_pettingzoo_tasks(module):
    from torchrl.envs import PettingZooWrapper

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torchrl_env = PettingZooWrapper(module.parallel_env(), use_mask=True)
    assert agent_groups(module.parallel_env().possible_agents) == torchrl_env.group_map


def test_the_overhead_benchmark_steps_every_variant_through_the_same_episodes(benchmark_script):
    bench = benchmark_script("wrapper_overhead")
    envs = {v: bench.make(3, v) for v in bench.VARIANTS}
    rng = np.random.default_rng(0)
    actions = [{a: int(rng.integers(5)) for a in envs["bare"].possible_agents} for _ in range(60)]
    seconds = bench.seconds_per_step(envs, actions)
    assert seconds.keys() == bench.VARIANTS.keys()
    assert all(s > 0 for s in seconds.values())
    # 60 steps of 25-step episodes: every env is 10 steps into its third episode, in step
    bare = envs["bare"].unwrapped
    for env in envs.values():
        assert env.unwrapped.steps == bare.steps == 10
        for agent in bare.agents:
            np.testing.assert_array_equal(env.unwrapped.observe(agent), bare.observe(agent))
