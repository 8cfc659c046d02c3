"""requirements.lock against pyproject.toml, and an environment against requirements.lock.

``make install`` installs exactly ``requirements.lock`` (``make lock`` writes it with uv from
``pyproject.toml``). :func:`mismatches` says where the two disagree: a requirement of the
package or of an extra that the Makefile installs, missing from the lock or locked outside its
range. ``tests/test_lock.py`` runs it; ``make test-latest`` runs ``python tests/lockfile.py
drift requirements.lock`` in its scratch venv to list what the newest releases change.
"""

from __future__ import annotations

import re
import sys
import tomllib
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import InvalidVersion, Version

ROOT = Path(__file__).resolve().parents[1]
_PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==(\S+)")


def locked(lock_text: str) -> dict[str, str]:
    r"""The ``name==version`` lines of a lock, by canonical name.

    >>> locked("numpy==2.4.6 \\\n    --hash=sha256:ab\nTorch==2.13.0+cpu\n")
    {'numpy': '2.4.6', 'torch': '2.13.0+cpu'}
    """
    pins = {}
    for line in lock_text.splitlines():
        match = _PIN.match(line)
        if match:
            pins[canonicalize_name(match[1])] = match[2]
    return pins


def makefile_extras(makefile_text: str) -> list[str]:
    """The extras of ``EXTRAS := a,b,c`` in the Makefile, which ``make lock`` locks."""
    match = re.search(r"^EXTRAS := (\S+)$", makefile_text, re.MULTILINE)
    if match is None:
        raise ValueError("the Makefile has no 'EXTRAS := ...' line")
    return match[1].split(",")


def requirements(pyproject_text: str, extras: list[str]) -> list[Requirement]:
    """The package's requirements and those of ``extras``, markers evaluated for this
    interpreter."""
    project = tomllib.loads(pyproject_text)["project"]
    found = [(Requirement(r), "") for r in project["dependencies"]]
    for extra in extras:
        found += [(Requirement(r), extra) for r in project["optional-dependencies"][extra]]
    return [r for r, extra in found if r.marker is None or r.marker.evaluate({"extra": extra})]


def mismatches(pyproject_text: str, lock_text: str, extras: list[str]) -> list[str]:
    """Each requirement that ``lock_text`` lacks or pins outside its range, as a sentence."""
    pins = locked(lock_text)
    problems = []
    for requirement in requirements(pyproject_text, extras):
        name = canonicalize_name(requirement.name)
        if name not in pins:
            problems.append(f"{requirement} is not in the lock; run make lock.")
            continue
        try:
            version = Version(pins[name])
        except InvalidVersion:
            problems.append(f"{name}=={pins[name]} in the lock is not a version.")
            continue
        if not requirement.specifier.contains(version, prereleases=True):
            problems.append(
                f"{name}=={version} in the lock is outside {requirement}; run make lock."
            )
    return problems


def drift(lock_text: str) -> list[tuple[str, str, str | None]]:
    """``(name, locked, installed)`` for each locked package that this interpreter has at
    another version (installed None: not installed)."""
    changed = []
    for name, version in sorted(locked(lock_text).items()):
        try:
            installed: str | None = metadata.version(name)
        except metadata.PackageNotFoundError:
            installed = None
        if installed is None or Version(installed) != Version(version):
            changed.append((name, version, installed))
    return changed


def main(argv: list[str]) -> int:
    """``python tests/lockfile.py drift LOCK``: print what this interpreter has that the lock
    pins otherwise. Always exits 0: drift is information, the suite after it is the test."""
    if len(argv) != 2 or argv[0] != "drift":
        print("usage: python tests/lockfile.py drift requirements.lock", file=sys.stderr)
        return 2
    changed = drift(Path(argv[1]).read_text())
    print(f"{len(changed)} packages differ from {argv[1]}:")
    for name, version, installed in changed:
        print(f"  {name}: locked {version}, here {installed or 'not installed'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
