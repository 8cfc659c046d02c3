"""A dynamic layout in real (smoke) training: relabeling, what the policy sees, the history it
writes, and a restore from a checkpoint."""

import numpy as np
import pytest
import torch
from benchmarl.experiment.callback import Callback

from collabmarl.errors import CollabError
from collabmarl.experiment.build import build_experiment, compose_config
from collabmarl.experiment.relabel import STATE_KEY, Relabel, coalition_transforms
from collabmarl.experiment.resume import truncate_coalitions
from collabmarl.experiment.sources import run_source
from collabmarl.labeling.dynamic import match_labels, merge_communities, shuffle_labels
from collabmarl.runs import COALITIONS_FILE, append_jsonl, read_jsonl, read_scalar

# tau=2 keeps no edge (gaussian weights are at most 1): every agent is isolated, so the update
# is known whatever the untrained policy does: [0,0,0,0] -> [0,0,0,1] (the merge's tie rule).
SE = [
    "algorithm=mappo",
    "task=vmas/balance",
    "experiment=smoke",
    "coalition=se",
    "coalition.dynamic.interval=1",
    "coalition.dynamic.max_coalitions=2",
    "coalition.dynamic.episodes=2",
    "coalition.dynamic.steps=20",
    "coalition.dynamic.graph.window=5",
    "coalition.dynamic.graph.tau=2",
]


class SeenLabels(Callback):
    """The label column of (agents, observation) in each collected batch: what the actor and
    the critic train on."""

    def __init__(self):
        super().__init__()
        self.seen = []

    def on_batch_collected(self, batch):
        column = batch["agents", "observation"][..., -1]  # [envs, time, agents]
        per_agent = column.flatten(0, -2)
        assert (per_agent == per_agent[0]).all()  # one label per agent over the whole batch
        self.seen.append(per_agent[0].long().tolist())


def with_probe(experiment):
    probe = SeenLabels()
    probe.experiment = experiment
    experiment.callbacks.append(probe)
    return probe


def labels_of(env):
    (transform,) = coalition_transforms(env)
    return transform.labels.tolist()


def test_the_history_survives_a_torn_last_line(tmp_path):
    path = tmp_path / COALITIONS_FILE
    assert read_jsonl(path) == []
    for i in range(3):
        append_jsonl(path, {"iteration": i, "frames": 200 * (i + 1)})
    with open(path, "ab") as f:  # a writer killed in the middle of its line
        f.write(b'{"iteration": 3, "fra')
    assert [r["iteration"] for r in read_jsonl(path)] == [0, 1, 2]
    append_jsonl(path, {"iteration": 3, "frames": 800})  # the torn tail is cut, not glued on
    assert [r["iteration"] for r in read_jsonl(path)] == [0, 1, 2, 3]
    truncate_coalitions(tmp_path, 2)  # a restore from the checkpoint after 2 iterations
    assert [r["iteration"] for r in read_jsonl(path)] == [0, 1]
    path.write_bytes(b'{"iteration": 0}\nnot json\n{"iteration": 2}\n')
    with pytest.raises(CollabError, match=r"coalitions.jsonl line 2 is not JSON"):
        read_jsonl(path)


def test_se_relabels_training_and_a_restore_keeps_the_labels(tmp_path):
    experiment = build_experiment(
        compose_config([*SE, "experiment.max_n_iters=2", f"experiment.save_folder={tmp_path}"])
    )
    assert any(isinstance(c, Relabel) for c in experiment.callbacks)
    probe = with_probe(experiment)
    experiment.run()
    run = experiment.folder_name

    # the batch after the first update carries the new labels, in the columns the networks read
    assert probe.seen == [[0, 0, 0, 0], [0, 0, 0, 1]]
    assert labels_of(experiment.test_env) == [0, 0, 0, 1]  # evaluation, too

    lines = read_jsonl(run / COALITIONS_FILE)
    assert [(r["iteration"], r["frames"]) for r in lines] == [(0, 200), (1, 400)]
    assert [r["groups"]["agents"]["labels"] for r in lines] == [[0, 0, 0, 1]] * 2
    assert lines[0]["groups"]["agents"]["communities"] == [0, 1, 2, 3]
    for name, values in [("n_coalitions", [2, 2]), ("changed", [1, 0]),
                         ("nmi_previous", [0, 1]), ("h2", [0, 0])]:  # fmt: skip
        steps, logged = read_scalar(run, f"coalitions_agents_{name}")
        assert steps.tolist() == [0, 1] and logged.tolist() == values, name

    # the checkpoint holds the labels twice: BenchMARL's collector env, and ours
    (checkpoint,) = (run / "checkpoints").glob("*.pt")
    state = torch.load(checkpoint, weights_only=True)
    assert state[STATE_KEY]["agents"].tolist() == [0, 0, 0, 1]
    env_state = state["collector"]["env_state_dict"]
    assert [v.tolist() for k, v in env_state.items() if k.endswith(".labels")] == [[0, 0, 0, 1]]

    restored = build_experiment(
        compose_config(
            [
                "algorithm=mappo",
                "task=vmas/balance",
                f"experiment.restore_file={checkpoint}",
                "experiment.max_n_iters=3",
            ]
        )  # fmt: skip
    )
    assert restored.task.current_labels["agents"].tolist() == [0, 0, 0, 1]
    assert labels_of(restored.test_env) == labels_of(restored.collector.env) == [0, 0, 0, 1]
    probe = with_probe(restored)
    restored.run()
    assert probe.seen == [[0, 0, 0, 1]]  # not the starting [0, 0, 0, 0]
    lines = read_jsonl(run / COALITIONS_FILE)
    assert [r["iteration"] for r in lines] == [0, 1, 2]

    # what collab evaluate, render and entropy act on: the checkpoint's labels
    source = run_source(run)
    env = source.env(1, seed=0)
    assert source.labels.tolist() == labels_of(env) == [0, 0, 0, 1]
    env.close()
    source.close()


def test_shuffle_deals_the_se_sizes_at_random(tmp_path):
    """One update on a built (untrained) run: se would give [0,0,0,1] (see SE); shuffle deals
    the agents into a coalition of 3 and one of 1, drawn from the run's seed and iteration."""
    shuffle = [*SE[:3], "coalition=shuffle", *SE[4:], "seed=3"]
    experiment = build_experiment(compose_config([*shuffle, f"experiment.save_folder={tmp_path}"]))
    (relabel,) = [c for c in experiment.callbacks if isinstance(c, Relabel)]
    update = relabel.update()["agents"]
    merged = merge_communities(np.zeros((4, 4)), update.communities, 2)
    assert merged.tolist() == [0, 0, 0, 1]  # what se sets
    drawn = shuffle_labels(merged, np.random.default_rng([3, 0, 0]))  # seed, iteration, group
    assert update.labels.tolist() == match_labels(drawn, [0, 0, 0, 0], 2).tolist()
    assert sorted(np.bincount(update.labels).tolist()) == [1, 3]
    assert update.labels.tolist() != [0, 0, 0, 1]  # the sizes of se, not its coalitions
    assert labels_of(experiment.test_env) == update.labels.tolist()
    (line,) = read_jsonl(experiment.folder_name / COALITIONS_FILE)
    assert line["layout"] == "shuffle"
    assert line["groups"]["agents"]["labels"] == update.labels.tolist()
    experiment.close()
