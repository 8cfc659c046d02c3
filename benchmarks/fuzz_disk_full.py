"""A full disk, fuzzed: how many fill points were tried, and how many files came out torn
(issue 27: a full disk loses nothing).

The disk is a real one: a tmpfs (root can mount one) holding the sweep folder, filled by a filler
file to leave N bytes free, for many N between 0 and what the sweep writes. Each fill point runs
``collab benchmark run`` (one MAPPO run with a dynamic ``se`` layout on balance, three
iterations, a checkpoint every iteration, evaluated at the end: a checkpoint, csv rows, the
marl-eval json, ``collab_config.yaml``, ``config.pkl``, ``coalitions.jsonl``,
``attempts.jsonl``, ``progress.json``, ``result.json``, ``status.json``, ``collab_eval.json``),
then checks:

- the command exits 2 with one ``error: the disk is full: ...`` line naming the file, what was
  written and the free space, and no traceback (or exits 0 when everything fit);
- every file reads whole as its reader reads it: JSON parses, JSON lines parse (a torn last line
  is counted apart: the reader skips it), csv rows are ``step,value`` (a torn last row likewise),
  checkpoints pass the check against their records and load weights-only, YAML parses,
  ``config.pkl`` is whole pickles (checked opcode by opcode with :mod:`pickletools`, nothing
  unpickled); no temporary or partial file is left;
- the run is pending, not done or failed; once the filler is removed, the next driver finishes
  it, resuming from the newest checkpoint that was on disk.

Then ``collab report --out`` is run over an existing report on the same disk at more fill
points: every file of the old report must be byte for byte as it was (a report that fits is
drawn again byte for byte, so the same holds when it succeeds).

Usage (root): .venv/bin/python benchmarks/fuzz_disk_full.py [--points 24] [--report-points 12]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import pickletools
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

GRID = {
    "name": "disk-full",
    "experiment": "smoke",
    "tasks": ["vmas/balance"],
    "algorithms": ["mappo"],
    "variants": [{"coalition": "se", "dynamic.interval": 1, "dynamic.episodes": 2,
                  "dynamic.steps": 25}],
    "seeds": [0],
    "overrides": ["experiment.max_n_iters=3"],
    "checkpoint_interval": 200,
    "evaluate_episodes": 2,
}  # fmt: skip
DISK = "24m"
WHAT = re.compile(r"writing (.+?) (?:to|under) (\S+) failed")


@dataclass
class Tally:
    """What the fill points found."""

    points: int = 0
    kinds: Counter[str] = field(default_factory=Counter)
    """Fill points per write that the disk stopped (or ``fit``)."""
    files: int = 0
    torn: list[str] = field(default_factory=list)
    """Files a reader takes for whole that are not, or that no reader can read."""
    torn_tails: int = 0
    """Last lines cut short, without their newline, which the readers skip."""
    bad_exits: list[str] = field(default_factory=list)
    bad_states: list[str] = field(default_factory=list)
    resumed: int = 0
    bad_resumes: list[str] = field(default_factory=list)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=24, help="sweep fill points (24)")
    parser.add_argument("--report-points", type=int, default=12, help="report fill points (12)")
    parser.add_argument(
        "--report-only",
        action="store_true",
        help="one sweep (for the report's runs), then only the report's points",
    )
    args = parser.parse_args()
    begin = time.perf_counter()
    with tempfile.TemporaryDirectory() as scratch, _tmpfs(Path(scratch) / "disk") as disk:
        sweep_tally, runs = fuzz_sweep(disk, Path(scratch), 0 if args.report_only else args.points)
        report_tally = fuzz_report(disk, runs, Path(scratch), args.report_points)
    seconds = time.perf_counter() - begin
    print(f"\nfull-disk fuzz, {seconds:.0f} s, tmpfs of {DISK}")
    broken = 0
    for name, tally in (("sweep", sweep_tally), ("report", report_tally)):
        kinds = ", ".join(f"{k}: {n}" for k, n in sorted(tally.kinds.items()))
        print(f"\n{name}: {tally.points} fill points ({kinds})")
        print(f"  {tally.files} files checked, {len(tally.torn)} torn, {tally.torn_tails} torn "
              f"last lines skipped by their readers")  # fmt: skip
        print(f"  {len(tally.bad_exits)} bad exits, {len(tally.bad_states)} runs not pending")
        if name == "sweep":
            print(f"  {tally.resumed} resumed to done once space was freed, "
                  f"{len(tally.bad_resumes)} did not")  # fmt: skip
        for line in [*tally.torn, *tally.bad_exits, *tally.bad_states, *tally.bad_resumes][:10]:
            print(f"  - {line[:1500]}")
        broken += len(tally.torn) + len(tally.bad_exits) + len(tally.bad_states)
        broken += len(tally.bad_resumes)
    return 1 if broken else 0


def fuzz_sweep(disk: Path, scratch: Path, points: int) -> tuple[Tally, Path]:
    """The sweep at ``points`` fill points; returns the tally and a copy of a finished sweep's
    runs (outside the disk), for the report."""
    grid = scratch / "grid.yaml"
    grid.write_text(json.dumps(GRID))
    sweep = disk / "sweep"
    free = shutil.disk_usage(disk).free
    with _first_writes(disk) as first:
        code, err = _collab(["benchmark", "run", str(grid), "--out", str(sweep), "--executor",
                             "local", "--no-progress"])  # fmt: skip
    if code != 0:
        raise SystemExit(f"the reference sweep failed ({code}):\n{err}")
    used = free - shutil.disk_usage(disk).free
    runs = scratch / "runs"
    shutil.copytree(sweep / "runs", runs)
    shutil.rmtree(sweep)
    aimed = sorted({max(free - left, 0) for left in first.values()})
    leaves = sorted({*fill_points(used, points), *aimed}) if points else []
    print(f"the sweep writes {used:,} bytes; {len(leaves)} fill points from 0 to {used:,}, "
          f"{len(aimed)} of them where the first write of each kind of file began: "
          f"{', '.join(sorted(first))}", flush=True)  # fmt: skip
    tally = Tally()
    for leave in leaves:
        filler = _fill(disk, leave)
        code, err = _collab(["benchmark", "run", str(grid), "--out", str(sweep), "--executor",
                             "local", "--no-progress"])  # fmt: skip
        tally.points += 1
        kind = _check_exit(code, err, leave, tally)
        tally.kinds[kind] += 1
        _check_files(sweep, tally, f"leave={leave}")
        newest = _newest_checkpoint(sweep)
        state = _state(sweep)
        if code == 2 and state in ("done", "failed"):
            tally.bad_states.append(f"leave={leave}: the run is {state} after a full disk")
        filler.unlink()
        code, err = _collab(["benchmark", "run", str(grid), "--out", str(sweep), "--executor",
                             "local", "--no-progress"])  # fmt: skip
        resumed = _resumed_from(sweep)
        if code != 0 or _state(sweep) != "done":
            tally.bad_resumes.append(f"leave={leave}: rerun gave {code}, {_state(sweep)}: {err}")
        elif kind != "fit" and resumed != newest:
            tally.bad_resumes.append(f"leave={leave}: resumed from {resumed}, newest was {newest}")
        elif kind != "fit":
            tally.resumed += 1
        _check_files(sweep, tally, f"leave={leave}, resumed")
        print(f"  leave {leave:>9,} B: {kind}; resumed from {newest}", flush=True)
        shutil.rmtree(sweep)
    return tally, runs


def fuzz_report(disk: Path, runs: Path, scratch: Path, points: int) -> Tally:
    """``collab report --out`` over an existing report at ``points`` fill points."""
    out = disk / "report"
    argv = ["report", str(runs), "--out", str(out), "--no-progress", "--reps", "50"]
    free = shutil.disk_usage(disk).free
    with _first_writes(disk) as first:
        code, err = _collab(argv)
    if code != 0:
        raise SystemExit(f"the reference report failed ({code}):\n{err}")
    used = free - shutil.disk_usage(disk).free
    old = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    aimed = sorted({max(free - left, 0) for left in first.values()})
    leaves = sorted({*fill_points(used, points), *aimed})
    print(f"the report writes {used:,} bytes; {len(leaves)} fill points from 0 to {used:,}, "
          f"{len(aimed)} aimed at: {', '.join(sorted(first))}", flush=True)  # fmt: skip
    tally = Tally()
    for leave in leaves:
        filler = _fill(disk, leave)
        code, err = _collab(argv)
        tally.points += 1
        tally.kinds[_check_exit(code, err, leave, tally)] += 1
        now = {p.relative_to(out): p for p in out.rglob("*") if p.is_file()}
        tally.files += len(now)
        for name, data in old.items():
            if name not in now or now[name].read_bytes() != data:
                tally.torn.append(f"leave={leave}: report file {name} is not the old one")
        for extra in sorted(set(now) - set(old)):
            tally.torn.append(f"leave={leave}: {extra} left in the report folder")
        filler.unlink()
    return tally


_WATCH: dict[str, object] = {}


def _audit(event: str, args: tuple) -> None:  # type: ignore[type-arg]
    """Note the free space before the first write of each kind of file under the watched disk
    (:func:`_first_writes`); ``open`` events come from Python's and ``os.open``."""
    if event != "open" or "disk" not in _WATCH:
        return
    with contextlib.suppress(Exception):  # an audit hook must never break the open it watches
        _note(*args)


def _note(path: object, mode: object, flags: object) -> None:
    writes = (isinstance(mode, str) and any(c in mode for c in "wax+")) or (
        isinstance(flags, int) and flags & (os.O_WRONLY | os.O_RDWR)
    )
    disk = _WATCH["disk"]
    if not writes or not isinstance(path, str) or not path.startswith(str(disk)):
        return
    first = _WATCH["first"]
    kind = _kind_of(Path(path))
    if kind is not None and kind not in first:  # type: ignore[operator]
        first[kind] = shutil.disk_usage(disk).free  # type: ignore[index]


def _kind_of(path: Path) -> str | None:
    """The kind of file a write opens (its temporary name's too), or None for logs."""
    name = re.sub(r"^\.(.+?)\.(?:partial|[A-Za-z0-9_]{8})$", r"\1", path.name)
    if name.endswith(".txt") or name == "filler" or name.startswith(".report-new"):
        return None
    if name.startswith("checkpoint_"):
        return "checkpoint record" if name.endswith(".json") else "checkpoint"
    if name.endswith(".csv"):
        return "csv row"
    if name.endswith(".json") and name.startswith(("se-mappo", "mappo")):
        return "marl-eval json"
    if path.parent.name == "figures":
        return "report figure"
    if path.parent.name == "tables":
        return "report table"
    return name


@contextlib.contextmanager
def _first_writes(disk: Path):  # type: ignore[no-untyped-def]
    """Within the block: the free space of ``disk`` before the first write of each kind of
    file, as a dict kind -> free bytes."""
    if "hooked" not in _WATCH:
        sys.addaudithook(_audit)  # an audit hook stays for the process: gated by _WATCH
    first: dict[str, int] = {}
    _WATCH.update(hooked=True, disk=disk, first=first)
    try:
        yield first
    finally:
        _WATCH.clear()
        _WATCH["hooked"] = True


def fill_points(total: int, n: int) -> list[int]:
    """``n`` free-space values from 0 to well past ``total``: a third of them one 4 KiB page
    apart from 0 (the small files: each takes a page of a tmpfs), a third 16 KiB apart after
    that (the csv files and the first rows), the rest spread evenly to ``total`` (the
    checkpoints), and one at twice ``total``, where everything fits.

    >>> fill_points(1_000_000, 7)
    [0, 4096, 12288, 28672, 363370, 681685, 2000000]
    """
    third = (n - 1) // 3
    small = [i * 4096 for i in range(third)]
    start = third * 4096
    medium = [start + 4096 + i * 16384 for i in range(third)]
    rest = n - 1 - 2 * third
    begin = medium[-1] + 16384 if medium else start
    spread = [begin + (total - begin) * (i + 1) // (rest + 1) for i in range(rest)]
    return sorted({*small, *medium, *spread, 2 * total})


def _check_exit(code: int, err: str, leave: int, tally: Tally) -> str:
    """The write the disk stopped, from the error (``fit`` when the command succeeded); a bad
    exit is tallied."""
    if code == 0:
        return "fit"
    lines = [line for line in err.strip().splitlines() if line.startswith("error: ")]
    found = WHAT.search(err)
    if code != 2 or "Traceback" in err or not lines or "the disk is full" not in lines[-1]:
        tally.bad_exits.append(f"leave={leave}: exit {code}: {err.strip()[-1500:]}")
        return "bad exit"
    if found is None or "bytes free" not in err:
        tally.bad_exits.append(f"leave={leave}: the error names no file or free space: {err}")
        return "bad exit"
    what, path = found.groups()
    if what.startswith("the report's"):
        return what
    name = re.sub(r"checkpoint_\d+", "checkpoint_N", Path(path).name)
    return what if name.startswith("se-mappo") else f"{what} ({name})"


def _check_files(folder: Path, tally: Tally, where: str) -> None:
    """Read every file under ``folder`` as its reader does; tally the torn ones."""
    import yaml

    from collabmarl.experiment.resume import load_checkpoint
    from collabmarl.runs import read_jsonl

    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        tally.files += 1
        name = path.name
        try:
            if name.startswith(".") and name not in (".lock",) or name.endswith(".partial"):
                raise ValueError("a temporary or partial file was left")
            data = path.read_bytes()
            if name.endswith(".json"):
                json.loads(data)
            elif name.endswith(".jsonl"):
                read_jsonl(path)
                tally.torn_tails += bool(data) and not data.endswith(b"\n")
            elif name.endswith(".csv"):
                _check_csv(data)
                tally.torn_tails += bool(data) and not data.endswith(b"\n")
            elif name.endswith(".pt"):  # checked against its record, then weights-only
                load_checkpoint(path)
            elif name.endswith(".yaml"):
                yaml.safe_load(data)
            elif name == "config.pkl":
                _check_pickles(data, count=8)
        except Exception as err:
            tally.torn.append(f"{where}: {path.relative_to(folder)}: {type(err).__name__}: {err}")


def _check_csv(data: bytes) -> None:
    """Every whole row is ``step,value``; a torn last row is what :func:`read_scalar` drops."""
    from collabmarl.atomic import whole_lines

    for line in whole_lines(data.decode()):
        step, value = line.split(",")
        int(step), float(value)


def _check_pickles(data: bytes, count: int) -> None:
    """``data`` is ``count`` whole pickles, each walked opcode by opcode to its STOP
    (:func:`pickletools.genops` executes nothing)."""
    stream = io.BytesIO(data)
    for _ in range(count):
        for _op in pickletools.genops(stream):
            pass
    if stream.read():
        raise ValueError("bytes after the last pickle")


def _collab(argv: list[str]) -> tuple[int, str]:
    """``collab ARGV`` in this process (a new driver each time, as a user's next command is;
    torch and BenchMARL are imported once): its exit status and its stderr, with the traceback
    of anything that escaped it."""
    import traceback

    from collabmarl.cli import main as collab

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = collab(argv)
        except BaseException:  # what a user would see as a traceback
            traceback.print_exc()
            code = 1
    return code, err.getvalue()


def _fill(disk: Path, leave: int) -> Path:
    """A filler file that leaves ``leave`` bytes free on ``disk``."""
    filler = disk / "filler"
    with open(filler, "wb") as f:
        f.truncate(0)
        want = max(shutil.disk_usage(disk).free - leave, 0)
        block = b"\0" * (1 << 20)
        with contextlib.suppress(OSError):  # the disk is full: as full as it gets
            while want > 0:
                want -= f.write(block[: min(want, len(block))])
                f.flush()
    return filler


def _state(sweep: Path) -> str:
    from collabmarl.sweep.status import SweepStatus

    status = SweepStatus.load(sweep)
    status.sync()
    states = [r.state for r in status.runs.values()]
    return states[0] if len(states) == 1 else f"{states}"


def _newest_checkpoint(sweep: Path) -> int | None:
    from collabmarl.runs import checkpoint_frames, checkpoints, find_runs

    found = [checkpoints(run) for run in find_runs(sweep / "runs")] if sweep.is_dir() else []
    newest = [files[0] for files in found if files]
    return checkpoint_frames(newest[0]) if newest else None


def _resumed_from(sweep: Path) -> int | None:
    from collabmarl.sweep.status import RunFiles

    (run,) = (sweep / "runs").iterdir()
    attempts = RunFiles.of(sweep, run.name).read_attempts()
    return attempts[-1].get("resumed_from") if attempts else None


@contextlib.contextmanager
def _tmpfs(where: Path):  # type: ignore[no-untyped-def]
    where.mkdir(parents=True)
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={DISK}", "tmpfs", str(where)],
                             capture_output=True, text=True, check=False)  # fmt: skip
    if mounted.returncode != 0:
        raise SystemExit(f"cannot mount a tmpfs (run as root): {mounted.stderr.strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


if __name__ == "__main__":
    raise SystemExit(main())
