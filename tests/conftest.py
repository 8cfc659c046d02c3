import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest
import torch

from collabmarl.experiment.build import train

# Tests share two cores with each other and with whatever else runs here.
torch.set_num_threads(1)

BENCHMARKS = Path(__file__).parents[1] / "benchmarks"


@pytest.fixture(scope="session")
def benchmark_script():
    """``load(name)``: the script ``benchmarks/<name>.py`` as a module, for the tests that check
    a benchmark's scenario. It is in ``sys.modules`` only while it runs (a dataclass looks its
    module up there): left there, Ray would pickle its functions by name, for workers that
    cannot import it."""

    def load(name: str) -> ModuleType:
        spec = importlib.util.spec_from_file_location(name, BENCHMARKS / f"{name}.py")
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        finally:
            del sys.modules[name]
        return module

    return load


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


@pytest.fixture
def small_disk(tmp_path):
    """An 8 MiB tmpfs at ``tmp_path/disk`` (root can mount one), unmounted afterwards: a real
    disk to fill (:func:`fill_disk`)."""
    import subprocess

    disk = tmp_path / "disk"
    disk.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=8m", "tmpfs", str(disk)],
                             capture_output=True, text=True)  # fmt: skip
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.strip()}")
    yield disk
    subprocess.run(["umount", "-l", str(disk)], check=False)


def fill_disk(disk, leave: int):
    """A filler file that leaves ``leave`` bytes free on ``disk``; returns its path."""
    import shutil

    filler = disk / "filler"
    filler.write_bytes(b"\0" * max(shutil.disk_usage(disk).free - leave, 0))
    return filler


@pytest.fixture
def fill():
    """:func:`fill_disk`, for tests (which cannot import conftest)."""
    return fill_disk
