"""Lazy package exports (PEP 562): a package's public names, each imported from its submodule
on first use. Importing one light submodule (``collabmarl.labeling.config``, say) runs its
package's ``__init__`` first; with lazy exports that costs nothing, so a command that only reads
configs and JSON (``collab benchmark status``) starts without torch, numba or scikit-learn.

Reference: PEP 562, "Module __getattr__ and __dir__"; PEP 549's module ``__class__``
assignment (Python 3.5+) for the one case ``__getattr__`` misses: a submodule named like one of
the package's exports (``collabmarl.entropy.communities``, module and function), which the
import system binds on the package when the submodule loads.
"""

from __future__ import annotations

import importlib
import sys
import types
from collections.abc import Mapping
from typing import Any

__all__ = ["lazy_exports"]


class _LazyPackage(types.ModuleType):
    _lazy_home: dict[str, str]

    def __getattr__(self, name: str) -> Any:
        module = self._lazy_home.get(name)
        if module is None:
            raise AttributeError(f"module {self.__name__!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{self.__name__}.{module}"), name)
        super().__setattr__(name, value)
        return value

    def __setattr__(self, name: str, value: Any) -> None:
        if isinstance(value, types.ModuleType) and self._lazy_home.get(name) == name:
            value = getattr(value, name)  # the export, not the submodule of the same name
        super().__setattr__(name, value)

    def __dir__(self) -> list[str]:
        return sorted(set(self._lazy_home) | set(vars(self)))


def lazy_exports(package: str, public: list[str], exports: Mapping[str, tuple[str, ...]]) -> None:
    """Make ``package`` (a package's ``__name__``, from its ``__init__``) import each name of
    ``exports`` from its submodule (``{"config": ("CoalitionConfig", ...)}``) the first time it
    is asked for, then keep it. ``public``, the package's ``__all__``, must list the same
    names."""
    home = {name: module for module, names in exports.items() for name in names}
    if sorted(home) != sorted(public):
        raise ImportError(
            f"{package}: __all__ and its lazy exports differ by "
            f"{sorted(set(home) ^ set(public))}; list each name in both."
        )
    module = sys.modules[package]
    vars(module)["_lazy_home"] = home
    module.__class__ = _LazyPackage
