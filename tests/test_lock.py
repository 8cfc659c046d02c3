"""requirements.lock fits pyproject.toml, and .venv is what the lock says.

The checker (``tests/lockfile.py``) is tested on planted mismatches first, so that a pass on
the real files means something.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load() -> Any:
    spec = importlib.util.spec_from_file_location("collabmarl_lockfile", ROOT / "tests/lockfile.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


lockfile = _load()
PYPROJECT = (ROOT / "pyproject.toml").read_text()
LOCK = (ROOT / "requirements.lock").read_text()
EXTRAS = lockfile.makefile_extras((ROOT / "Makefile").read_text())


def test_the_lock_fits_pyproject():
    assert lockfile.mismatches(PYPROJECT, LOCK, EXTRAS) == []


def test_the_lock_covers_every_extra_the_makefile_installs():
    assert set(EXTRAS) == {"dev", "pettingzoo", "magent2", "loggers", "docs", "trainers"}
    names = {r.name for r in lockfile.requirements(PYPROJECT, EXTRAS)}
    assert {
        "torch",
        "benchmarl",
        "mypy",
        "ruff",
        "uv",
        "magent2",
        "wandb",
        "mkdocs",
        "stable-baselines3",
        "supersuit",
    } <= names


def test_a_requirement_missing_from_the_lock_is_named():
    lock = "".join(line + "\n" for line in LOCK.splitlines() if not line.startswith("numpy=="))
    (problem,) = lockfile.mismatches(PYPROJECT, lock, EXTRAS)
    assert problem.startswith("numpy>=") and "not in the lock" in problem


def test_a_version_outside_its_range_is_named():
    lock = LOCK.replace("\nmypy==", "\nmypy==1.0.0\nold-mypy==", 1)
    assert lockfile.mismatches(PYPROJECT, lock, EXTRAS) == [
        "mypy==1.0.0 in the lock is outside mypy>=1.10; run make lock."
    ]


def test_a_new_requirement_of_pyproject_is_named():
    pyproject = PYPROJECT.replace('"tqdm>=4.66",', '"tqdm>=4.66",\n    "not-a-locked-package>=1",')
    assert lockfile.mismatches(pyproject, LOCK, EXTRAS) == [
        "not-a-locked-package>=1 is not in the lock; run make lock."
    ]


def test_the_lock_has_a_hash_for_every_package():
    blocks = LOCK.split("\n")
    pins = [i for i, line in enumerate(blocks) if lockfile.locked(line)]
    assert len(pins) == len(lockfile.locked(LOCK)) > 100
    assert all(blocks[i + 1].strip().startswith("--hash=sha256:") for i in pins)


@pytest.mark.skipif(
    Path(sys.prefix).resolve() != (ROOT / ".venv").resolve(),
    reason="checks the .venv that make install builds from the lock",
)
def test_dot_venv_is_the_lock():
    assert lockfile.drift(LOCK) == []
