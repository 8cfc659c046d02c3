"""Lazy package exports (collabmarl.lazy): the light commands start without the heavy stack, and
the packages still give every name of their __all__."""

from __future__ import annotations

import subprocess
import sys
import types

import pytest

import collabmarl.entropy
import collabmarl.labeling
from collabmarl.lazy import lazy_exports

HEAVY = ("torch", "tensordict", "numba", "sklearn", "scipy", "benchmarl", "vmas")


def test_the_status_commands_modules_import_none_of_the_heavy_stack():
    code = (
        "import sys, collabmarl.cli, collabmarl.sweep.cli, collabmarl.sweep.grid, "
        "collabmarl.sweep.status\n"
        f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("package", [collabmarl.entropy, collabmarl.labeling])
def test_every_public_name_resolves_to_its_submodules_object(package):
    for name in package.__all__:
        value = getattr(package, name)
        assert not isinstance(value, types.ModuleType), name
        assert name in dir(package)


def test_a_submodule_named_like_an_export_leaves_the_export_bound():
    import collabmarl.entropy.communities  # binds the submodule on the package

    assert callable(collabmarl.entropy.communities)
    assert collabmarl.entropy.communities.__module__ == "collabmarl.entropy.communities"


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        collabmarl.entropy.nope  # noqa: B018


def test_all_and_the_exports_must_agree():
    module = types.ModuleType("collabmarl_lazy_probe")
    sys.modules[module.__name__] = module
    try:
        with pytest.raises(ImportError, match=r"differ by \['b'\]"):
            lazy_exports(module.__name__, ["a", "b"], {"x": ("a",)})
    finally:
        del sys.modules[module.__name__]
