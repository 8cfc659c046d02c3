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
