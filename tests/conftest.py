import pytest
import torch

from collabmarl.experiment.build import train

# Tests share two cores with each other and with whatever else runs here.
torch.set_num_threads(1)


@pytest.fixture(scope="session")
def balance_runs(tmp_path_factory):
    """A smoke MAPPO run without labels and a C-MAPPO run with labels [0,1,0,1], on balance."""
    root = tmp_path_factory.mktemp("balance_runs")
    common = ["algorithm=mappo", "task=vmas/balance", "experiment=smoke"]
    train([*common, "coalition=none", f"experiment.save_folder={root / 'base'}"])
    train([*common, "coalition.layout=[0,1,0,1]", f"experiment.save_folder={root / 'c'}"])
    return {"base": root / "base", "c": root / "c"}


@pytest.fixture(scope="session")
def dynamic_run(tmp_path_factory):
    """A smoke MAPPO run on balance with coalition=shuffle, relabeled after each of its 2
    iterations and checkpointed after each. tau=2 keeps no edge, so each update deals the agents
    into a coalition of 3 and one of 1 from the seed alone: seed 0 gives [0,0,0,1] after
    iteration 0 and [0,1,1,1] after iteration 1, both unlike the start, [0,0,0,0]."""
    root = tmp_path_factory.mktemp("dynamic_run")
    experiment = train(
        [
            "algorithm=mappo",
            "task=vmas/balance",
            "experiment=smoke",
            "experiment.max_n_iters=2",
            "experiment.checkpoint_interval=200",
            "experiment.evaluation_interval=400",
            "task.max_steps=25",
            "coalition=shuffle",
            "coalition.dynamic.interval=1",
            "coalition.dynamic.max_coalitions=2",
            "coalition.dynamic.episodes=2",
            "coalition.dynamic.steps=20",
            "coalition.dynamic.graph.window=5",
            "coalition.dynamic.graph.tau=2",
            "seed=0",
            f"experiment.save_folder={root}",
        ]
    )
    return experiment.folder_name
