"""A full disk stops a write with a clear error and leaves nothing torn behind (a start on issue
27: the checkpoint and the JSON files; the other writers are still to be covered).

The disk is a real one: a small tmpfs mounted as the run folder (root can), filled to just
below what the write needs.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from collabmarl.cli import main
from collabmarl.errors import CollabError
from collabmarl.runs import atomic_write_json

pytestmark = pytest.mark.timeout(300)


@pytest.fixture
def small_disk(tmp_path):
    """An 8 MiB tmpfs at ``tmp_path/disk``, unmounted afterwards."""
    disk = tmp_path / "disk"
    disk.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=8m", "tmpfs", str(disk)],
                             capture_output=True, text=True)  # fmt: skip
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.strip()}")
    yield disk
    subprocess.run(["umount", "-l", str(disk)], check=False)


def _fill(disk: Path, leave: int) -> Path:
    """A file that leaves ``leave`` bytes free on ``disk``."""
    import shutil

    filler = disk / "filler"
    filler.write_bytes(b"\0" * max(shutil.disk_usage(disk).free - leave, 0))
    return filler


def test_a_checkpoint_that_does_not_fit_stops_training_with_a_clear_error(small_disk, capsys):
    _fill(small_disk, leave=600_000)  # the run's csv and json fit; its 1.1 MB checkpoint not
    overrides = ["algorithm=mappo", "task=vmas/balance", "experiment=smoke"]
    code = main(["train", *overrides, f"experiment.save_folder={small_disk / 'runs'}"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "the disk is full: writing a checkpoint to" in err and "bytes free" in err
    assert "rerun the same command" in err
    (run,) = (small_disk / "runs").iterdir()
    left = sorted(p.name for p in (run / "checkpoints").iterdir())
    assert left == [], f"a torn checkpoint was left: {left}"


def test_a_json_file_that_does_not_fit_keeps_its_old_version(small_disk):
    path = small_disk / "status.json"
    atomic_write_json(path, {"old": True})
    _fill(small_disk, leave=0)
    with pytest.raises(CollabError, match=r"the disk is full: writing a JSON file to .*status"):
        atomic_write_json(path, {"new": "x" * 100_000})
    assert json.loads(path.read_text()) == {"old": True}
    assert sorted(p.name for p in small_disk.iterdir()) == ["filler", "status.json"]
