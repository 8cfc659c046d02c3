"""Real BenchMARL training under the smoke preset: every algorithm, every paper task."""

import json

import numpy as np
import pytest
from benchmarl.algorithms import MappoConfig
from benchmarl.environments import VmasTask
from benchmarl.experiment import Experiment
from benchmarl.hydra_config import load_experiment_config_from_hydra, load_model_config_from_hydra

from collabmarl.experiment.build import compose_config, train
from collabmarl.runs import find_runs, read_scalar

ALGORITHMS = ["ippo", "mappo", "maddpg", "iddpg", "vdn", "qmix", "masac"]
TASKS = ["balance", "discovery", "passage", "wheel"]
# A passage iteration costs ~20 s even shortened: make test trains it with MAPPO only, and
# make test-heavy with the other six algorithms.
CELLS = [
    pytest.param(a, t, marks=pytest.mark.heavy) if t == "passage" and a != "mappo" else (a, t)
    for a in ALGORITHMS
    for t in TASKS
]


def linear_inputs(experiment) -> set[int]:
    """Input widths of every weight matrix in the losses (actors, critics, mixers)."""
    return {
        p.shape[-1]
        for loss in experiment.losses.values()
        for name, p in loss.named_parameters()
        if name.endswith("weight") and p.dim() >= 2
    }


@pytest.mark.parametrize(("algorithm", "task"), CELLS)
def test_c_variant_trains_one_iteration(tmp_path, algorithm, task):
    # Passage steps cost ~40 ms even with 2 envs and its episodes last 500 steps: shorten them.
    short = ["task.max_steps=25"] if task == "passage" else []
    experiment = train(
        [
            f"algorithm={algorithm}",
            f"task=vmas/{task}",
            "experiment=smoke",
            *short,
            f"experiment.save_folder={tmp_path}",
        ]
    )
    assert experiment.n_iters_performed == 1
    assert experiment.algorithm_name == f"c-{algorithm}"
    (run,) = find_runs(tmp_path)
    assert run.name.startswith(f"c-{algorithm}_{task}_mlp")
    data = json.loads((run / f"{run.name}.json").read_text())
    assert list(data["vmas"][task]) == [f"c-{algorithm}"]
    _, rewards = read_scalar(run, "collection_reward_reward_mean")
    assert len(rewards) == 1 and np.isfinite(rewards).all()
    assert (run / "checkpoints").is_dir()


def test_labels_reach_actor_critics_and_mixers(tmp_path):
    """On balance (obs 16, 4 agents, 2 actions) no layer may see the unlabeled width."""
    for algorithm, labeled, unlabeled in [
        ("mappo", {17, 68}, {16, 64}),  # actor, centralised critic 4 x 17
        ("qmix", {17, 68}, {16, 64}),  # agent Q-net, hypernetworks on the stacked obs
        ("maddpg", {17, 76}, {16, 72}),  # actor, critic 4 x (17 + 2)
        ("masac", {17, 76}, {16, 72}),
        ("iddpg", {17, 19}, {16, 18}),  # decentralised critic 17 + 2
    ]:
        experiment = train(
            [
                f"algorithm={algorithm}",
                "task=vmas/balance",
                "experiment=smoke",
                "coalition.layout=[0,0,1,1]",
                f"experiment.save_folder={tmp_path / algorithm}",
            ]
        )
        widths = linear_inputs(experiment)
        assert labeled <= widths, (algorithm, widths)
        assert not (unlabeled & widths), (algorithm, widths)


@pytest.mark.heavy  # 45 s; tests/scenarios/test_football.py trains football in make test
def test_football_trains_the_blue_team(tmp_path):
    experiment = train(
        [
            "algorithm=mappo",
            "task=vmas/football",
            "experiment=smoke",
            f"experiment.save_folder={tmp_path}",
        ]
    )
    assert list(experiment.group_map) == ["agent_blue"]
    assert experiment.observation_spec["agent_blue", "observation"].shape == (3, 57)


def _scalars(run):
    names = [p.stem for p in (run / run.name / "scalars").glob("*.csv")]
    return {n: read_scalar(run, n)[1] for n in names if not n.startswith("timers")}


def test_layout_none_equals_plain_benchmarl(tmp_path):
    """Same seed and config: the first iteration's rewards and losses are identical."""
    overrides = ["algorithm=mappo", "task=vmas/balance", "experiment=smoke", "seed=7"]
    spec = compose_config(overrides)
    plain_config = load_experiment_config_from_hydra(spec.cfg.experiment)
    plain_config.save_folder = str(tmp_path / "plain")
    (tmp_path / "plain").mkdir()
    plain = Experiment(
        task=VmasTask.BALANCE.get_from_yaml(),
        algorithm_config=MappoConfig.get_from_yaml(),
        model_config=load_model_config_from_hydra(spec.cfg.model),
        critic_model_config=load_model_config_from_hydra(spec.cfg.critic_model),
        seed=7,
        config=plain_config,
    )
    plain.run()
    ours = train(
        [*overrides, "coalition.layout=none", f"experiment.save_folder={tmp_path / 'ours'}"]
    )
    assert ours.algorithm_name == "mappo"
    a, b = _scalars(find_runs(tmp_path / "plain")[0]), _scalars(find_runs(tmp_path / "ours")[0])
    assert a.keys() == b.keys()
    for key in [
        "collection_reward_episode_reward_mean",
        "train_agents_loss_objective",
        "train_agents_loss_critic",
        "eval_reward_episode_reward_mean",
    ]:
        assert key in a
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_restore_resumes_from_checkpoint(tmp_path):
    first = train(
        [
            "algorithm=mappo",
            "task=vmas/balance",
            "experiment=smoke",
            f"experiment.save_folder={tmp_path}",
        ]
    )
    (checkpoint,) = (first.folder_name / "checkpoints").glob("*.pt")
    resumed = train(
        [
            "algorithm=mappo",
            "task=vmas/balance",
            f"experiment.restore_file={checkpoint}",
            "experiment.max_n_iters=2",
        ]
    )
    assert resumed.folder_name == first.folder_name
    assert resumed.algorithm_name == "c-mappo"
    assert resumed.n_iters_performed == 2
    assert resumed.total_frames == 400
    iterations, _ = read_scalar(first.folder_name, "collection_reward_episode_reward_mean")
    assert iterations.tolist() == [0, 1]


@pytest.mark.heavy  # 45 s; test_restore_resumes_from_checkpoint restores in make test
def test_restore_from_an_earlier_checkpoint_logs_each_iteration_once(tmp_path):
    # 3 iterations with checkpoints at 200 and 400 frames, then a restart from 400 frames:
    # iteration 2 was logged, is trained again, and must appear once in csv and json.
    first = train(
        [
            "algorithm=mappo",
            "task=vmas/balance",
            "experiment=smoke",
            "experiment.max_n_iters=3",
            "experiment.checkpoint_interval=200",
            "experiment.checkpoint_at_end=false",
            f"experiment.save_folder={tmp_path}",
        ]
    )
    folder = first.folder_name
    assert read_scalar(folder, "counters_iter")[0].tolist() == [0, 1, 2]
    train(
        [
            "algorithm=mappo",
            "task=vmas/balance",
            f"experiment.restore_file={folder / 'checkpoints' / 'checkpoint_400.pt'}",
            "experiment.max_n_iters=4",
        ]
    )
    assert read_scalar(folder, "counters_iter")[0].tolist() == [0, 1, 2, 3]
    _, total = read_scalar(folder, "counters_total_frames")
    assert total.tolist() == [200, 400, 600, 800]
    data = json.loads((folder / f"{folder.name}.json").read_text())
    (run_data,) = data["vmas"]["balance"]["c-mappo"].values()
    steps = sorted(v["step_count"] for k, v in run_data.items() if k.startswith("step_"))
    assert steps == [200, 400, 600, 800]  # evaluations before the checkpoint are kept
    best = max(max(v["return"]) for k, v in run_data.items() if k.startswith("step_"))
    assert run_data["absolute_metrics"]["return"] == [best]


def test_frames_to_keep_take_the_place_of_benchmarls_rotation(tmp_path):
    """``keep_frames`` with ``keep_checkpoints_num`` set too: the rotation stands aside (its
    own deletes would find the files keep_frames removed gone), and what stays is the listed
    frames and the newest."""
    from collabmarl.experiment.build import build_experiment
    from collabmarl.runs import checkpoint_frames, checkpoints

    experiment = build_experiment(compose_config([
        "algorithm=mappo", "task=vmas/balance", "experiment=smoke", "experiment.max_n_iters=5",
        "experiment.checkpoint_interval=200", "experiment.keep_checkpoints_num=2",
        f"experiment.save_folder={tmp_path}",
    ]))  # fmt: skip
    experiment.keep_frames = frozenset({200})
    experiment.run()
    assert [checkpoint_frames(p) for p in checkpoints(experiment.folder_name)] == [1000, 200]
