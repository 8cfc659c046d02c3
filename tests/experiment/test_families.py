"""COLLAB on BenchMARL's other environment families: PettingZoo (MPE, SISL) and MAgent2, with
the labels in the observations and in the global state; SMACv2 and MeltingPot refused.

Real envs through BenchMARL's task classes; PettingZoo's envs are not vectorised, so the
training runs shorten their episodes (``task.max_cycles``) to stay in seconds.
"""

import pickle

import numpy as np
import pytest
import torch
from benchmarl.algorithms import MappoConfig
from benchmarl.environments import PettingZooTask
from benchmarl.experiment import Experiment
from benchmarl.hydra_config import load_experiment_config_from_hydra, load_model_config_from_hydra

from collabmarl.errors import CollabError
from collabmarl.experiment.build import build_experiment, compose_config, train
from collabmarl.experiment.task import (
    CollabMAgentTask,
    CollabPettingZooTask,
    CollabVmasTask,
    make_task,
    task_env,
)
from collabmarl.labeling import CoalitionConfig
from collabmarl.runs import find_runs, read_scalar

SPREAD = ["task=pettingzoo/simple_spread", "task.max_cycles=25"]


def linear_inputs(experiment) -> set[int]:
    """Input widths of every weight matrix in the losses (actors, critics, mixers)."""
    return {
        p.shape[-1]
        for loss in experiment.losses.values()
        for name, p in loss.named_parameters()
        if name.endswith("weight") and p.dim() >= 2
    }


def pz_config(task: PettingZooTask, **changes) -> dict:
    return {**task.get_from_yaml().config, **changes}


# simple_spread: 3 agents, observation 18, state 54 (the 3 observations), 5 actions. The
# default layout (roundrobin:3) gives scalar labels [0, 1, 2]: observation 19, state 57.
SPREAD_WIDTHS = {
    "ippo": ({19}, {18}),  # actor, decentralised critic
    "mappo": ({19, 57}, {18, 54}),  # actor, critic on the state
    "maddpg": ({19, 72}, {18, 69}),  # actor, critic on the state and 3 x 5 actions
    "masac": ({19, 72}, {18, 69}),
    "iddpg": ({19, 24}, {18, 23}),  # actor, decentralised critic 19 + 5
    "vdn": ({19}, {18}),  # agent Q-net; the mixer sums
    "qmix": ({19, 57}, {18, 54}),  # agent Q-net, hypernetworks on the state
}


@pytest.mark.heavy
@pytest.mark.parametrize("algorithm", sorted(SPREAD_WIDTHS))
def test_every_algorithm_trains_labeled_simple_spread(tmp_path, algorithm):
    experiment = train(
        [
            f"algorithm={algorithm}",
            *SPREAD,
            "experiment=smoke",
            f"experiment.save_folder={tmp_path}",
        ]
    )
    assert experiment.n_iters_performed == 1
    assert experiment.algorithm_name == f"c-{algorithm}"
    (run,) = find_runs(tmp_path)
    _, rewards = read_scalar(run, "collection_reward_episode_reward_mean")
    assert len(rewards) == 1 and np.isfinite(rewards).all()
    labeled, unlabeled = SPREAD_WIDTHS[algorithm]
    widths = linear_inputs(experiment)
    assert labeled <= widths, widths
    assert not unlabeled & widths, widths


@pytest.mark.heavy
def test_a_pettingzoo_run_evaluates(tmp_path):
    """collab evaluate's rollout of a run: 2 episodes in a SerialEnv of PettingZoo envs."""
    from collabmarl.experiment.sources import episode_returns

    train(["algorithm=mappo", *SPREAD, "experiment=smoke", f"experiment.save_folder={tmp_path}"])
    (run,) = find_runs(tmp_path)
    returns, per_group, lengths, identity = episode_returns(run, episodes=2, seed=0)
    assert len(returns) == 2 and np.isfinite(returns).all()
    assert list(per_group) == ["agent"] and lengths == [25, 25]
    assert identity["algorithm"] == "c-mappo"


def test_labels_reach_observations_and_state():
    """simple_adversary: one adversary, two good agents, state 28; one layout per group."""
    coalition = CoalitionConfig(layout={"adversary": "single", "agent": [1, 0]}, encoding="onehot")
    task = make_task("pettingzoo/simple_adversary", pz_config(PettingZooTask.SIMPLE_ADVERSARY),
                     coalition)  # fmt: skip
    assert isinstance(task, CollabPettingZooTask)
    env = task_env(task, 2, continuous_actions=True, seed=0, device="cpu")
    try:
        td = env.rollout(3)
    finally:
        env.close()
    assert td["next", "adversary", "observation"].shape == (2, 3, 1, 8 + 1)
    assert td["next", "agent", "observation"].shape == (2, 3, 2, 10 + 2)
    assert torch.equal(td["next", "agent", "observation"][..., 10:][0, 0],
                       torch.tensor([[0.0, 1.0], [1.0, 0.0]]))  # fmt: skip
    # the state: the env's 28 values, then each group's labels in group order
    state = td["next", "state"]
    assert state.shape == (2, 3, 28 + 1 + 4)
    assert torch.equal(state[..., 28:], torch.tensor([1.0, 0, 1, 1, 0]).expand(2, 3, 5))


def test_aggregate_only_leaves_the_state_alone():
    coalition = CoalitionConfig(layout="contiguous:2", label=False, aggregate=True)
    task = make_task("pettingzoo/simple_spread", pz_config(PettingZooTask.SIMPLE_SPREAD), coalition)
    env = task_env(task, 1, continuous_actions=True, seed=0, device="cpu")
    try:
        spec = env.observation_spec
    finally:
        env.close()
    assert spec["agent", "observation"].shape == (3, 36)
    assert spec["state"].shape == (54,)


def test_task_classes_pickle_and_compare():
    """BenchMARL pickles the task into config.pkl; old runs pickled CollabVmasTask."""
    spread = make_task("pettingzoo/simple_spread", pz_config(PettingZooTask.SIMPLE_SPREAD),
                       CoalitionConfig())  # fmt: skip
    balance = make_task("vmas/balance", {"n_agents": 4, "max_steps": 100}, CoalitionConfig())
    assert isinstance(balance, CollabVmasTask)
    for task in (spread, balance):
        again = pickle.loads(pickle.dumps(task))
        assert type(again) is type(task) and again == task
        assert again.coalition.layout == task.coalition.layout
    assert spread.coalition.layout == "roundrobin:3"
    assert (spread.episode_limit(), balance.episode_limit()) == (100, 100)  # max_cycles, max_steps
    assert spread != make_task("pettingzoo/simple_spread",
                               pz_config(PettingZooTask.SIMPLE_SPREAD),
                               CoalitionConfig(layout="single"))  # fmt: skip


@pytest.mark.heavy
def test_layout_none_equals_plain_benchmarl_on_pettingzoo(tmp_path):
    """Same seed and config: the first iteration's rewards are identical, and its losses too, up to
    float32 rounding: after another training run in the same process (the order make test-heavy
    runs them in), the two runs' losses differ around the 7th digit."""
    overrides = ["algorithm=mappo", *SPREAD, "experiment=smoke", "seed=7"]
    spec = compose_config(overrides)
    plain_config = load_experiment_config_from_hydra(spec.cfg.experiment)
    plain_config.save_folder = str(tmp_path / "plain")
    (tmp_path / "plain").mkdir()
    task = PettingZooTask.SIMPLE_SPREAD.get_from_yaml()
    task.config["max_cycles"] = 25
    Experiment(
        task=task,
        algorithm_config=MappoConfig.get_from_yaml(),
        model_config=load_model_config_from_hydra(spec.cfg.model),
        critic_model_config=load_model_config_from_hydra(spec.cfg.critic_model),
        seed=7,
        config=plain_config,
    ).run()
    ours = train(
        [*overrides, "coalition.layout=none", f"experiment.save_folder={tmp_path / 'ours'}"]
    )
    assert ours.algorithm_name == "mappo"
    assert {54, 18} <= linear_inputs(ours)
    a, b = (_scalars(find_runs(tmp_path / name)[0]) for name in ("plain", "ours"))
    assert a.keys() == b.keys()
    for key in ["collection_reward_episode_reward_mean", "train_agent_loss_objective",
                "train_agent_loss_critic", "eval_reward_episode_reward_mean"]:  # fmt: skip
        assert key in a
    for key in a:
        if key.startswith("collection") and "reward" in key:  # before any update: the same
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
        else:  # losses, and the evaluation of the updated policy: the same up to float
            # rounding, which differs once a process has trained (seen: 2e-6 on an eval return)
            np.testing.assert_allclose(a[key], b[key], rtol=1e-5, atol=1e-6, err_msg=key)


def _scalars(run):
    names = [p.stem for p in (run / run.name / "scalars").glob("*.csv")]
    return {n: read_scalar(run, n)[1] for n in names if not n.startswith("timers")}


@pytest.mark.heavy
def test_sisl_multiwalker_trains_labeled(tmp_path):
    """multiwalker: 3 walkers, observation 31, 4 actions, no global state; layout [0,1,0]."""
    experiment = train(
        ["algorithm=mappo", "task=pettingzoo/multiwalker", "task.max_cycles=25",
         "experiment=smoke", f"experiment.save_folder={tmp_path}"]
    )  # fmt: skip
    assert experiment.algorithm_name == "c-mappo"
    assert experiment.state_spec is None
    widths = linear_inputs(experiment)
    assert {32, 96} <= widths and not {31, 93} & widths, widths  # actor; critic 3 x 32


def test_sisl_waterworld_is_labeled():
    """waterworld: 2 pursuers, observation 242, no state; default layout contiguous:2."""
    config = pz_config(PettingZooTask.WATERWORLD, max_cycles=5)
    task = make_task("pettingzoo/waterworld", config, CoalitionConfig(encoding="onehot"))
    env = task_env(task, 1, continuous_actions=True, seed=0, device="cpu")
    try:
        td = env.rollout(2)
    finally:
        env.close()
    assert torch.equal(td["next", "pursuer", "observation"][0, :, 242:], torch.eye(2))


@pytest.mark.heavy
def test_magent2_adversarial_pursuit_trains_labeled(tmp_path):
    """25 predators and 50 prey with image observations (10x10x5, 9x9x5) and an image state
    (45x45x5): the labels are planes, 1 per agent in each observation and 75 in the state."""
    experiment = train(
        ["algorithm=mappo", "task=magent/adversarial_pursuit", "task.max_cycles=10",
         "model=layers/cnn", "model@critic_model=layers/cnn", "experiment=smoke",
         "experiment.on_policy_collected_frames_per_batch=20",
         "experiment.on_policy_minibatch_size=10", f"experiment.save_folder={tmp_path}"]
    )  # fmt: skip
    assert isinstance(experiment.task, CollabMAgentTask)
    assert experiment.algorithm_name == "c-mappo"
    assert experiment.observation_spec["predator", "observation"].shape == (25, 10, 10, 6)
    assert experiment.observation_spec["prey", "observation"].shape == (50, 9, 9, 6)
    assert experiment.state_spec["state"].shape == (45, 45, 5 + 25 + 50)
    channels = {
        p.shape[1]
        for loss in experiment.losses.values()
        for name, p in loss.named_parameters()
        if p.dim() == 4  # the first convolutions: actor on the observation, critic on the state
    }
    assert {6, 80} <= channels and not {5} & channels, channels


def test_magent2_labels_are_planes():
    config = {**_magent_config(), "max_cycles": 3}
    task = make_task("magent/adversarial_pursuit", config, CoalitionConfig())
    assert task.coalition.layout == "contiguous:5"
    env = task_env(task, 1, continuous_actions=False, seed=0, device="cpu")
    try:
        td = env.reset()
    finally:
        env.close()
    planes = td["predator", "observation"][..., -1]  # [25, 10, 10]
    assert torch.equal(
        planes, torch.arange(5.0).repeat_interleave(5)[:, None, None].expand(25, 10, 10)
    )
    state = td["state"]
    assert torch.equal(state[0, 0, 5:30], torch.arange(5.0).repeat_interleave(5))
    assert torch.equal(state[3, 7, 30:], torch.arange(5.0).repeat_interleave(10))


def _magent_config():
    from benchmarl.environments import MAgentTask

    return dict(MAgentTask.ADVERSARIAL_PURSUIT.get_from_yaml().config)


@pytest.mark.parametrize(
    ("task", "match"),
    [
        ("smacv2/protoss_5_vs_5", r"task='smacv2/protoss_5_vs_5' is a smacv2 task: SMACv2 runs "
                                  r"the StarCraft II game binary, which is not on PyPI"),
        ("meltingpot/coins", r"task='meltingpot/coins' is a meltingpot task: dm-meltingpot 2.4.1 "
                             r"is published as source only"),
    ],
    ids=["smacv2", "meltingpot"],
)  # fmt: skip
def test_refused_families_stop_before_anything_is_written(tmp_path, capfd, task, match):
    spec = compose_config(["algorithm=mappo", f"task={task}", f"experiment.save_folder={tmp_path}"])
    with pytest.raises(CollabError, match=match) as err:
        build_experiment(spec)
    assert str(err.value).endswith("Use a task of vmas/*, pettingzoo/* or magent/*.")
    assert list(tmp_path.iterdir()) == []
    out, _ = capfd.readouterr()
    assert out == ""


def test_a_missing_extra_is_named(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "magent2" else real(name, *a)
    )
    with pytest.raises(
        CollabError,
        match=r"needs the magent2 package, which is not installed; "
        r"install it with pip install 'collab-marl\[magent2\]'",
    ):
        make_task("magent/adversarial_pursuit", _magent_config(), CoalitionConfig())  # fmt: skip


@pytest.mark.heavy
def test_every_listed_default_fits_its_task():
    """Each default of conf/task_coalitions.yaml resolves for every agent group of its task
    (built once to count them), and has a reason."""
    from collabmarl.experiment.task import _task_coalitions, default_layout
    from collabmarl.scenarios.registry import task_configs

    names = [name for name in _task_coalitions() if name != "fallback"]
    assert {
        "pettingzoo/simple_spread",
        "pettingzoo/multiwalker",
        "magent/adversarial_pursuit",
    } < set(names)
    for name in names:
        config = dict(task_configs()[name].get_from_yaml().config)
        task = make_task(name, config, CoalitionConfig())
        layout, reason = default_layout(name)
        assert task.coalition.layout == layout
        assert reason.strip() and not reason.lower().startswith(("todo", "tbd")), name
