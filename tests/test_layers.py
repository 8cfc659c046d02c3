"""The house's layers: every import of a collabmarl module points down (or stays in its package),
and the maths packages import no simulator, plotting, training stack or CLI.

The order is that of docs/layout.md, bottom up.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import collabmarl

LAYERS = [
    {"errors", "conf", "lazy"},
    {"atomic"},
    {"__init__", "runs", "video"},
    {"entropy", "stats", "versions"},
    {"labeling", "scenarios"},
    {"pettingzoo", "trainers"},
    {"rollout"},
    {"experiment"},
    {"analysis", "demo", "report", "render", "sweep"},
    {"cli", "slurm_job"},
]
"""Packages (or top-level modules) of collabmarl, bottom up. A module may import its own
package and any package of a lower layer; never one of its own layer or above."""

MATHS = {"entropy", "stats"}
OUTSIDE_MATHS = {"vmas", "pettingzoo", "magent2", "torch", "torchrl", "tensordict", "benchmarl",
                 "matplotlib", "ray", "hydra", "argparse", "PIL", "av"}  # fmt: skip
"""What the maths packages must not import: simulators, the training stack, plotting, CLIs."""

ROOT = Path(collabmarl.__file__).parent
LAYER_OF = {name: i for i, names in enumerate(LAYERS) for name in names}


def unit(module: str) -> str:
    """The package (or top-level module) that a ``collabmarl.*`` module belongs to."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def imported(source: str, module: str) -> list[str]:
    """Every module that ``source`` (the text of ``module``) imports, at any depth of the file
    (function-level imports included), relative imports resolved."""
    names = []
    package = module.split(".")[:-1]  # a module's package; for an __init__, the package itself
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join([*package[: len(package) - node.level + 1], base]).strip(".")
            names.append(base)
    return names


def violations(module: str, source: str) -> list[str]:
    """The upward, sideways and maths-breaking imports of one module, as sentences."""
    here = unit(module)
    if here not in LAYER_OF:
        return [f"{module}: package {here!r} has no layer; add it to LAYERS and docs/layout.md"]
    found = []
    for name in imported(source, module):
        top = name.split(".")[0]
        if here in MATHS and top in OUTSIDE_MATHS:
            found.append(f"{module} (maths) imports {name}")
        if top != "collabmarl" or name == "collabmarl":
            continue
        there = unit(name)
        if there == here:
            continue
        if there not in LAYER_OF:
            found.append(f"{module} imports {name}, which has no layer")
        elif LAYER_OF[there] >= LAYER_OF[here]:
            way = "up" if LAYER_OF[there] > LAYER_OF[here] else "sideways"
            found.append(f"{module} (layer {here}) imports {name} ({way}: {there})")
    return found


def modules() -> list[tuple[str, Path]]:
    return [
        (".".join(["collabmarl", *p.relative_to(ROOT).with_suffix("").parts]), p)
        for p in sorted(ROOT.rglob("*.py"))
    ]


def test_every_import_points_down():
    found = [v for name, path in modules() for v in violations(name, path.read_text())]
    assert found == []


def test_every_package_has_a_layer():
    units = {unit(name) for name, _ in modules()}
    assert units <= set(LAYER_OF), units - set(LAYER_OF)
    assert len(modules()) > 40  # the walk found the package


@pytest.mark.parametrize(
    ("module", "source", "expected"),
    [
        ("collabmarl.entropy.exact", "import collabmarl.experiment", "up: experiment"),
        ("collabmarl.entropy.exact", "from collabmarl.experiment.build import train", "up"),
        ("collabmarl.entropy.tree", "def f():\n    from collabmarl.rollout import play", "up"),
        ("collabmarl.stats.metrics", "import matplotlib.pyplot as plt", "(maths) imports"),
        ("collabmarl.entropy.graphs", "import vmas", "(maths) imports"),
        ("collabmarl.report.tables", "from collabmarl.render import draw", "sideways: render"),
        ("collabmarl.rollout.play", "from ..analysis import figure", "up: analysis"),
        ("collabmarl.rollout.play", "from collabmarl.experiment import sources", "up"),
    ],
)
def test_the_check_catches_a_bad_import(module, source, expected):
    (found,) = violations(module, source)
    assert expected in found


def test_the_check_lets_good_imports_through():
    good = "import numpy\nfrom collabmarl.errors import CollabError\nfrom . import tree\n"
    assert violations("collabmarl.entropy.exact", good) == []
    assert violations("collabmarl.cli", "from collabmarl.sweep.cli import main") == []
