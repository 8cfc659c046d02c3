"""Football: goals scored and conceded in training batches and per evaluation episode, in csv
scalars and marl-eval json."""

import json

import pytest
import torch
from tensordict import TensorDict

from collabmarl.errors import CollabError
from collabmarl.experiment.build import train
from collabmarl.runs import read_scalar
from collabmarl.scenarios.football import batch_goals, goals_per_episode


def _rollout(sparse, done_at=None):
    t = len(sparse)
    done = torch.zeros(t, 1, dtype=torch.bool)
    if done_at is not None:
        done[done_at] = True
    info = torch.tensor(sparse, dtype=torch.float).unsqueeze(-1).expand(t, 3)
    return TensorDict({("next", "done"): done, ("next", "agent_blue", "info", "sparse_reward"):
                       info}, batch_size=[t])  # fmt: skip


def test_goals_count_signs_up_to_the_first_done():
    rollouts = [_rollout([0, 0, 100, 0], done_at=2), _rollout([0, -100, 100], done_at=1),
                _rollout([0, 0, 0])]  # fmt: skip
    scored, conceded = goals_per_episode(rollouts)
    assert scored.tolist() == [1.0, 0.0, 0.0]
    assert conceded.tolist() == [0.0, 1.0, 0.0]


def test_goals_need_football_info():
    td = TensorDict({("next", "done"): torch.zeros(2, 1, dtype=torch.bool)}, batch_size=[2])
    with pytest.raises(CollabError, match="goals need VMAS football's info"):
        goals_per_episode([td])


def test_batch_goals_count_over_every_env_and_step():
    # [n_envs=2, T=4]: env 0 scores at t=1 then times out at t=3; env 1 concedes at t=2
    sparse = torch.tensor([[0, 100, 0, 0], [0, 0, -100, 0]], dtype=torch.float)
    done = torch.tensor([[0, 1, 0, 1], [0, 0, 1, 0]], dtype=torch.bool).unsqueeze(-1)
    batch = TensorDict({("next", "done"): done, ("next", "agent_blue", "info", "sparse_reward"):
                        sparse[..., None, None].expand(2, 4, 3, 1)}, batch_size=[2, 4])  # fmt: skip
    assert batch_goals(batch) == (1, 1, 3)
    with pytest.raises(CollabError, match="group 'agent_red'"):
        batch_goals(batch, group="agent_red")


def test_smoke_c_mappo_football_logs_goals(tmp_path):
    experiment = train(["algorithm=mappo", "task=vmas/football", "experiment=smoke",
                        "task.max_steps=25", f"experiment.save_folder={tmp_path}"])  # fmt: skip
    assert experiment.algorithm_name == "c-mappo"
    run = experiment.folder_name
    for stat in ("min", "mean", "max"):
        for name in ("goals_scored", "goals_conceded"):
            steps, values = read_scalar(run, f"eval_agent_blue_{name}_{stat}")
            assert len(values) == 1 and 0 <= values[0] <= 1  # an episode ends at its first goal
    for name in ("goals_scored", "goals_conceded"):  # 100 steps an env, episodes of <= 25
        steps, values = read_scalar(run, f"collection_agent_blue_{name}_per_episode")
        assert steps.tolist() == [0] and 0 <= values[0] <= 1
    data = json.loads((run / f"{run.name}.json").read_text())
    (seed_data,) = data["vmas"]["football"]["c-mappo"].values()
    (step,) = [v for k, v in seed_data.items() if k.startswith("step_")]
    assert len(step["goals_scored"]) == len(step["goals_conceded"]) == len(step["return"]) == 2
    assert "goals_scored" in seed_data["absolute_metrics"]
