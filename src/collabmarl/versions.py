"""What a run ran on: the versions that shape its numbers, the git commit, the CPU and threads.

``collab train`` writes ``RUN/collab_versions.json`` when a run starts, and adds a segment when
a restored run goes on under other versions, so that a run trained across an upgrade says so.
``collab report`` and ``collab benchmark status`` read it to say which runs ran on what: two
trainings of one setting can part in the 6th digit from such a change, and a comparison across
versions is a different claim from one within a version. Both group runs into version sets by
what shapes the numbers (python, the packages, the CPU and the threads) and list the git
commits within a set (:func:`version_sets`), so that runs of one setup from many commits are
one set.
"""

from __future__ import annotations

import json
import platform
import re
import subprocess
from collections.abc import Iterable, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

from collabmarl.atomic import atomic_write_json
from collabmarl.runs import VERSIONS_FILE

__all__ = [
    "NOT_RECORDED",
    "PACKAGES",
    "collect",
    "describe",
    "commits_of",
    "describe_set",
    "differ",
    "read_versions",
    "record_versions",
    "version_sets",
    "without_commit",
]

PACKAGES = ("torch", "torchrl", "tensordict", "benchmarl", "vmas", "numpy", "collab-marl")
"""The distributions whose versions a run records."""
NOT_RECORDED = "not recorded"
"""What a run made before versions were recorded (or without its file) says."""
FORMAT = 1


def collect(*, threads: int | None = None) -> dict[str, Any]:
    """This process's versions: python, :data:`PACKAGES`, the git commit of collab-marl's
    checkout (None when installed from a wheel) with a dirty flag, the CPU model and the torch
    threads (``threads``, or torch's current setting)."""
    import torch

    packages: dict[str, str | None] = {}
    for name in PACKAGES:
        try:
            packages[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            packages[name] = None
    return {
        "python": platform.python_version(),
        "packages": packages,
        "git": _git(),
        "cpu": _cpu_model(),
        "torch_threads": int(threads if threads is not None else torch.get_num_threads()),
    }


def record_versions(run: str | Path, *, iteration: int, threads: int | None = None) -> None:
    """Write ``RUN/collab_versions.json`` (atomically) for a run that starts at ``iteration``
    0, or add a segment from ``iteration`` on when a restored run's versions differ from its
    last segment's. A run restored from before versions were recorded gets a first segment
    that says so, from iteration 0."""
    path = Path(run) / VERSIONS_FILE
    now = collect(threads=threads)
    stored = read_versions(run) if iteration > 0 else None
    segments = [] if stored is None else stored["segments"]
    if iteration > 0 and stored is None:
        segments = [{"from_iteration": 0, "not_recorded": True}]
    if segments and _same(segments[-1], now):
        return
    segments.append({"from_iteration": int(iteration), **now})
    atomic_write_json(path, {"format": FORMAT, "segments": segments})


def read_versions(run: str | Path) -> dict[str, Any] | None:
    """``RUN/collab_versions.json`` if it is there and well formed, else None (plain JSON; a
    damaged file reads as not recorded)."""
    path = Path(run) / VERSIONS_FILE
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return None
    segments = data.get("segments") if isinstance(data, dict) else None
    if not isinstance(segments, list) or not segments:
        return None
    if not all(
        isinstance(s, dict)
        and (isinstance(s.get("packages"), dict) or s.get("not_recorded") is True)
        for s in segments
    ):
        return None
    return data


def describe(versions: dict[str, Any] | None) -> str:
    """One line for a run's versions (each segment's, joined by `` then ``), the key by which
    reports group runs.

    >>> describe(None)
    'not recorded'
    >>> describe({"segments": [{"python": "3.11.7", "packages": {"torch": "2.13.0"},
    ...     "git": {"commit": "0123456789abcdef", "dirty": True}, "cpu": "Xeon",
    ...     "torch_threads": 1}]})
    'python 3.11.7, torch 2.13.0, git 0123456789ab (dirty), cpu Xeon, 1 thread(s)'
    """
    if versions is None:
        return NOT_RECORDED
    return _THEN.join(_segment(s) for s in versions["segments"])


def without_commit(description: str) -> str:
    """A run's versions (:func:`describe`) without its git commits, equal consecutive segments
    once: what runs share that ran the same packages on the same CPU from other commits.

    >>> without_commit("python 3.11.7, git 0123456789ab, cpu X, 1 thread(s) then "
    ...                "python 3.11.7, git 89abcdef0123 (dirty), cpu X, 1 thread(s)")
    'python 3.11.7, cpu X, 1 thread(s)'
    """
    segments = [_COMMIT.sub("", s) for s in description.split(_THEN)]
    kept = [s for i, s in enumerate(segments) if i == 0 or s != segments[i - 1]]
    return _THEN.join(kept)


def commits_of(description: str) -> str | None:
    """The git commits of a run's versions (:func:`describe`), each once in a row, joined by
    `` then ``; None when no segment recorded one.

    >>> commits_of("python 3.11.7, git 0123456789ab, cpu X then "
    ...            "python 3.11.7, git 89abcdef0123 (dirty), cpu X")
    '0123456789ab then 89abcdef0123 (dirty)'
    >>> commits_of("not recorded") is None
    True
    """
    found = [m.group(1) for m in _COMMIT.finditer(description)]
    kept = [c for i, c in enumerate(found) if i == 0 or c != found[i - 1]]
    return _THEN.join(kept) if kept else None


def version_sets(runs: Iterable[tuple[str, str]]) -> list[dict[str, Any]]:
    """``(name, versions)`` pairs (:func:`describe`) grouped by what shapes the numbers: the
    versions but for the git commits (:func:`without_commit`), the largest set first. Each set
    is ``{"versions", "runs", "commits"}``: its versions without commits, its runs' names
    (sorted), and its commits (:func:`commits_of`) with the runs of each, the most runs first;
    a set whose runs recorded no commit (``not recorded``) has no ``commits``, as the reports
    drawn before commits were listed have none. The one grouping of a report and of a sweep's
    status.

    >>> sets = version_sets([("a", "numpy 2, git 0123456789ab, cpu X"),
    ...                      ("b", "numpy 2, git 89abcdef0123, cpu X"),
    ...                      ("c", "numpy 1, git 0123456789ab, cpu X")])
    >>> [(s["versions"], s["runs"], [c["commit"] for c in s["commits"]]) for s in sets]
    [('numpy 2, cpu X', ['a', 'b'], ['0123456789ab', '89abcdef0123']), \
('numpy 1, cpu X', ['c'], ['0123456789ab'])]
    """
    sets: dict[str, dict[str, list[str]]] = {}
    for name, description in runs:
        commits = sets.setdefault(without_commit(description), {})
        commits.setdefault(commits_of(description) or "", []).append(name)
    out = []
    for versions, commits in sets.items():
        names = sorted(n for found in commits.values() for n in found)
        listed = [
            {"commit": commit, "runs": sorted(found)}
            for commit, found in sorted(commits.items(), key=lambda kv: (-len(kv[1]), kv[0]))
            if commit
        ]
        out.append({"versions": versions, "runs": names, **({"commits": listed} if listed else {})})
    return sorted(out, key=lambda s: (-len(s["runs"]), s["versions"]))


def describe_set(found: dict[str, Any]) -> str:
    """One version set of :func:`version_sets` in words: its versions, then its commit, or how
    many commits and each with its number of runs, said the same way by a report and a
    sweep's status.

    >>> describe_set({"versions": "numpy 2", "runs": ["a"], "commits": [
    ...     {"commit": "0123456789ab", "runs": ["a"]}]})
    'numpy 2; git 0123456789ab'
    >>> describe_set({"versions": "numpy 2", "runs": ["a", "b", "c"], "commits": [
    ...     {"commit": "0123456789ab", "runs": ["a", "b"]},
    ...     {"commit": "89abcdef0123", "runs": ["c"]}]})
    'numpy 2; 2 git commits, whose code a comparison within the set also compares: \
0123456789ab (2 runs), 89abcdef0123 (1 run)'
    """
    commits: Sequence[dict[str, Any]] = found.get("commits", [])
    if not commits:
        return str(found["versions"])
    if len(commits) == 1:
        return f"{found['versions']}; git {commits[0]['commit']}"
    listed = ", ".join(
        f"{c['commit']} ({len(c['runs'])} run{'s' if len(c['runs']) > 1 else ''})" for c in commits
    )
    return (
        f"{found['versions']}; {len(commits)} git commits, whose code a comparison within the "
        f"set also compares: {listed}"
    )


def differ(sets: Sequence[dict[str, Any]]) -> str:
    """What it means to compare runs across these version sets (:func:`version_sets`), said
    the same way by a report and a sweep's status.

    >>> differ([{"versions": "numpy 2"}, {"versions": "numpy 1"}])
    'the runs ran on 2 version sets (other packages, CPU or threads), so a comparison across \
them also compares versions'
    """
    return (
        f"the runs ran on {len(sets)} version sets (other packages, CPU or threads), so a "
        "comparison across them also compares versions"
    )


_THEN = " then "
"""Between the segments of :func:`describe`."""
_COMMIT = re.compile(r", git ([^,\s]+(?: \(dirty\))?)")
"""The git part of a segment of :func:`describe`."""


def _segment(segment: dict[str, Any]) -> str:
    if segment.get("not_recorded"):
        return NOT_RECORDED
    parts = [f"python {segment.get('python')}"]
    parts += [f"{k} {v}" for k, v in segment["packages"].items()]
    git = segment.get("git")
    if isinstance(git, dict):
        dirty = " (dirty)" if git.get("dirty") else ""
        parts.append(f"git {str(git.get('commit'))[:12]}{dirty}")
    parts += [f"cpu {segment.get('cpu')}", f"{segment.get('torch_threads')} thread(s)"]
    return ", ".join(parts)


def _same(a: dict[str, Any], b: dict[str, Any]) -> bool:
    return {k: v for k, v in a.items() if k != "from_iteration"} == b


def _git(root: Path | None = None) -> dict[str, Any] | None:
    """The commit of the checkout collab-marl runs from (or of ``root``), and whether its
    tracked files differ from it; None outside a git checkout. ``--no-optional-locks``: a plain
    ``git status`` rewrites the index under ``.git/index.lock``, which a run killed at that
    moment would leave behind, blocking the user's next git command."""
    root = root or Path(__file__).resolve().parents[2]
    if not (root / ".git").exists():
        return None
    try:
        commit = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True, text=True, timeout=10, check=True,
        ).stdout.strip()  # fmt: skip
        status = subprocess.run(
            ["git", "--no-optional-locks", "-C", str(root), "status", "--porcelain",
             "--untracked-files=no"],
            capture_output=True, text=True, timeout=10, check=True,
        ).stdout  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit, "dirty": bool(status.strip())}


def _cpu_model() -> str:
    """The CPU's model name from ``/proc/cpuinfo``, else what ``platform`` says."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()
