"""``collab report --out`` over an existing report on a full disk leaves the old report intact
(issue 27): the new one is built in a temporary folder beside it and moved in only once whole."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from collabmarl.cli import main

REPS = 20


def _files(folder):
    return {p.relative_to(folder): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


@pytest.mark.heavy
@pytest.mark.timeout(300)
def test_a_report_that_does_not_fit_leaves_the_old_one_intact(
    fakes, tmp_path, small_disk, fill, capsys
):
    runs = tmp_path / "runs"
    fakes.write_set(runs, tasks=("balance",), algorithms=("mappo", "c-mappo"), seeds=(0, 1))
    out = small_disk / "report"
    argv = ["report", str(runs), "--out", str(out), "--reps", str(REPS), "--no-progress"]
    free = shutil.disk_usage(small_disk).free
    assert main(argv) == 0
    size = free - shutil.disk_usage(small_disk).free
    old = _files(out)
    (out / "notes.md").write_text("mine")  # not the report's: kept
    for leave in (0, size // 3, 2 * size // 3):
        filler = fill(small_disk, leave)
        assert main([*argv, "--seed", "1"]) == 2  # another seed: other numbers, other bytes
        err = capsys.readouterr().err
        assert "error: the disk is full: writing the report's " in err, err
        assert f"The old report in {out} is intact" in err
        assert re.search(r"has [\d,]+ bytes free", err), err  # measured before the clean-up
        assert "Traceback" not in err
        assert _files(out) == {**old, Path("notes.md"): b"mine"}
        filler.unlink()
    assert main([*argv, "--seed", "1"]) == 0  # space freed: the new report replaces the old
    new = _files(out)
    assert set(new) == set(old) | {Path("notes.md")}
    assert new[Path("metrics.json")] != old[Path("metrics.json")]
