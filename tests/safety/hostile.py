"""Hostile inputs for collab-marl's readers, and probes that feed one input to one reader.

Shared by ``tests/safety/test_fuzz_inputs.py`` and ``benchmarks/fuzz_inputs.py``, which load it
by path as ``collabmarl_safety_hostile`` (one module, one tally). Each strategy draws a
:class:`Case`: the bytes of one file (an object, for coalition layouts) and a regular expression
that the refusal must match, or None where the input may also be valid. Each probe runs the
reader and returns an :class:`Outcome`, which says whether the reader kept its contract: a
CollabError that names the problem (for the report loader: a listed ``Problem``), never another
exception, and no file left behind.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import hashlib
import io
import json
import math
import re
import shutil
import sys
import tempfile
import warnings
import zipfile
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from hypothesis import strategies as st

from collabmarl.entropy.trajectory import MAX_AGENTS, MAX_VALUES
from collabmarl.errors import CollabError
from collabmarl.labeling.spec import MAX_LABEL


@dataclass(frozen=True)
class Case:
    """One hostile input."""

    reader: str
    """Which reader it is for: npz, csv, grid, layout, marl-eval, run-files, entropy-cli,
    stored-config, checkpoint."""
    what: str
    """What is hostile about it, in a few words."""
    data: Any
    """The file's bytes; for layouts the object; for run-files ``{relative path: bytes}``."""
    expect: str | None
    """Regex the refusal must match; None: the input may be valid."""
    n_agents: int = 4
    """Agents to resolve a layout for."""


@dataclass
class Outcome:
    """What a reader did with one case."""

    status: str
    """``accepted``, ``refused`` (a CollabError, or a listed Problem) or ``other``."""
    message: str = ""
    leftovers: list[str] = field(default_factory=list)
    broken: str | None = None
    """How the reader broke its contract on this case; None: it kept it."""


TALLY: dict[str, Counter[str]] = {}
"""Per reader: inputs tried, accepted, refused, other exceptions, left output, broken."""


def record(case: Case, outcome: Outcome) -> Outcome:
    """Count one outcome in :data:`TALLY` and return it."""
    counts = TALLY.setdefault(case.reader, Counter())
    counts["tried"] += 1
    counts[outcome.status] += 1
    counts["left output"] += bool(outcome.leftovers)
    counts["broken"] += outcome.broken is not None
    return outcome


def summary(seconds: dict[str, float] | None = None) -> str:
    """The tally as a table; ``refused`` is a CollabError naming the problem (marl-eval: a
    listed Problem; run-files: a note naming the damaged file)."""
    head = (
        "reader",
        "inputs tried",
        "refused",
        "accepted",
        "other exceptions",
        "partial outputs left",
        "contract broken",
        *(("seconds",) if seconds else ()),
    )
    rows = [head]
    total: Counter[str] = Counter()
    for reader, c in sorted(TALLY.items()):
        total.update(c)
        time = (f"{seconds.get(reader, 0):.1f}",) if seconds else ()
        rows.append((reader, *(str(c[k]) for k in KEYS), *time))
    time = (f"{sum(seconds.values()):.1f}",) if seconds else ()
    rows.append(("total", *(str(total[k]) for k in KEYS), *time))
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = ["  ".join(v.ljust(w) if i == 0 else v.rjust(w) for i, (v, w) in
                       enumerate(zip(r, widths, strict=True))) for r in rows]  # fmt: skip
    lines.insert(1, "-" * len(lines[0]))
    lines.insert(len(lines) - 1, "-" * len(lines[0]))
    return "\n".join(lines)


KEYS = ("tried", "refused", "accepted", "other", "left output", "broken")


def _judge(case: Case, out: Outcome, *, name: str | None = None) -> Outcome:
    if out.status == "other":
        out.broken = f"escaped as {out.message}"
    elif out.status == "refused":
        if case.expect is not None and not re.search(case.expect, out.message):
            out.broken = f"message {out.message!r} does not match {case.expect!r}"
        elif name is not None and name not in out.message:
            out.broken = f"message {out.message!r} does not name the file {name}"
    elif case.expect is not None and out.broken is None:
        out.broken = "accepted an input that must be refused"
    if out.leftovers and out.broken is None:
        out.broken = f"left {out.leftovers}"
    return record(case, out)


def _attempt(read: Callable[[], Any]) -> tuple[Outcome, Any]:
    """Call a reader: ``refused`` on a CollabError, ``other`` on any other exception (what the
    probes look for), else ``accepted`` with what it returned."""
    try:
        found = read()
    except CollabError as err:
        return Outcome("refused", str(err)), None
    except Exception as err:  # noqa: BLE001 - what the probes are looking for
        return Outcome("other", f"{type(err).__name__}: {err}"[:300]), None
    return Outcome("accepted"), found


def _listing(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


def _fresh(work: Path | None) -> contextlib.AbstractContextManager[Any]:
    if work is not None:
        return contextlib.nullcontext(work)
    return tempfile.TemporaryDirectory(prefix="collab-fuzz-")


# ----------------------------------------------------------------------------- probes


def probe_trajectory(case: Case, work: Path | None = None) -> Outcome:
    """``load_trajectory`` on the case's bytes, as ``input.npz`` or ``input.csv``."""
    from collabmarl.entropy.trajectory import load_trajectory

    with _fresh(work) as folder:
        folder = Path(folder)
        path = folder / f"input.{case.reader}"
        path.write_bytes(case.data)
        before = _listing(folder)
        out, tr = _attempt(lambda: load_trajectory(path))
        if out.status == "accepted":
            pos = tr.positions
            if not (
                pos.dtype == np.float64
                and pos.ndim == 3
                and pos.shape[2] in (2, 3)
                and 1 <= pos.shape[1] <= MAX_AGENTS
                and np.isfinite(pos).all()
                and (tr.velocities is None or np.isfinite(tr.velocities).all())
                and (tr.dt is None or (math.isfinite(tr.dt) and tr.dt > 0))
            ):
                out.broken = f"accepted a bad trajectory: shape {pos.shape}, dt {tr.dt}"
        out.leftovers = sorted(_listing(folder) - before)
        return _judge(case, out, name=path.name)


def probe_entropy_cli(case: Case, work: Path | None = None) -> Outcome:
    """``collab entropy input.npz|csv --out out`` in-process: exit 2, ``error:``, no ``out``."""
    from collabmarl.analysis.cli import main

    reader = case.reader.removeprefix("entropy-cli-")
    with _fresh(work) as folder:
        folder = Path(folder)
        path = folder / f"input.{reader}"
        path.write_bytes(case.data)
        before = _listing(folder)
        err, so = io.StringIO(), io.StringIO()
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(so):
                code = main([str(path), "--out", str(folder / "out"), "--no-progress"])
        except SystemExit as exc:
            out = Outcome("other", f"SystemExit({exc.code}): {err.getvalue()[-200:]}")
        except Exception as exc:  # noqa: BLE001
            out = Outcome("other", f"{type(exc).__name__}: {exc}"[:300])
        else:
            text = err.getvalue()
            if code == 2 and "error: " in text:
                out = Outcome("refused", text.strip())
            elif code == 0:
                out = Outcome("accepted")
            else:
                out = Outcome("other", f"exit {code}: {text[-200:]}")
        out.leftovers = sorted(_listing(folder) - before)
        return _judge(case, out, name=path.name)


def probe_grid(case: Case, work: Path | None = None) -> Outcome:
    """``load_grid`` then ``expand`` on the case's YAML bytes (``{WORK}``: the folder)."""
    from collabmarl.sweep.grid import expand, load_grid

    with _fresh(work) as folder:
        folder = Path(folder)
        path = folder / "grid.yaml"
        path.write_bytes(case.data.replace(b"{WORK}", str(folder).encode()))
        before = _listing(folder)
        out, runs = _attempt(lambda: expand(load_grid(path)))
        if out.status == "accepted":
            for run in runs:
                ok = re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.+-]*", run.run_id)
                if not ok or not all(isinstance(o, str) for o in run.overrides):
                    out.broken = f"accepted a grid with run id {run.run_id!r}"
                    break
        out.leftovers = sorted(_listing(folder) - before)
        return _judge(case, out)


def probe_layout(case: Case, work: Path | None = None) -> Outcome:
    """``parse_layout`` then ``resolve_labels`` for ``case.n_agents``."""
    from collabmarl.labeling.spec import parse_layout, resolve_labels

    out, labels = _attempt(lambda: resolve_labels(parse_layout(case.data), case.n_agents))
    if (
        out.status == "accepted"
        and labels is not None
        and not (
            labels.dtype == np.int64
            and labels.shape == (case.n_agents,)
            and (labels.size == 0 or (labels.min() >= 0 and labels.max() <= MAX_LABEL))
        )
    ):
        out.broken = f"accepted labels {labels!r}"
    return _judge(case, out)


GOOD_JSON = {
    "vmas": {"balance": {"mappo": {"seed_0": {
        "step_1": {"step_count": 600, "return": [1.0, 2.0], "agents_return": [1.0, 2.0]},
        "step_2": {"step_count": 1200, "return": [3.0, 4.0], "agents_return": [3.0, 4.0]},
        "absolute_metrics": {"return": [4.0], "agents_return": [4.0]},
    }}}},
}  # fmt: skip
"""A valid marl-eval json of one run, as BenchMARL's JsonWriter writes it."""


def write_run(root: Path, name: str, files: dict[str, bytes]) -> Path:
    """A run folder ``root/name`` with a placeholder ``config.pkl`` and ``files`` (``{run}`` in
    a path stands for the run folder's name)."""
    run = root / name
    run.mkdir(parents=True)
    (run / "config.pkl").write_bytes(b"")
    for rel, data in files.items():
        path = run / rel.format(run=run.name)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
    return run


def probe_marl_eval(case: Case, work: Path | None = None) -> Outcome:
    """``load_results`` over a good run and a run whose marl-eval json is the case's bytes; for
    run-files cases, a run whose other files (``collab_eval.json``, csv timers, config) are."""
    from collabmarl.report.loading import load_results

    files = case.data if isinstance(case.data, dict) else {"{run}.json": case.data}
    if "{run}.json" not in files:
        files = {"{run}.json": json.dumps(GOOD_JSON).encode(), **files}
    with _fresh(work) as folder:
        root = Path(folder) / "sweep"
        # Another task, algorithm and seed: the loader lists the second of two equal runs.
        other = {"vmas": {"wheel": {"qmix": {"seed_7": GOOD_JSON["vmas"]["balance"]["mappo"][
            "seed_0"]}}}}  # fmt: skip
        good = write_run(root, "good_run", {"{run}.json": json.dumps(other).encode()})
        bad = write_run(root, "bad_run", files)
        before = _listing(root)
        try:
            results = load_results([root])
        except Exception as err:  # noqa: BLE001 - a CollabError too: a good run is there
            out = Outcome("other", f"{type(err).__name__}: {err}"[:300])
        else:
            listed = [p for p in results.problems if p.where == str(bad)]
            runs = results.runs.set_index("run")
            if str(good) not in runs.index:
                out = Outcome("other", "the good run beside it was lost")
            elif any(p.excluded for p in listed):
                out = Outcome("refused", "; ".join(p.reason for p in listed))
            elif str(bad) in runs.index:
                row = runs.loc[str(bad)]
                notes = "; ".join(p.reason for p in listed)
                out = Outcome("accepted", notes)
                if not (math.isfinite(row["return"]) and int(row["frames"]) >= 0):
                    out.broken = f"accepted return {row['return']!r}, frames {row['frames']!r}"
                elif case.reader == "run-files" and case.expect is not None:
                    # A damaged side file must be named in a note; the run itself stays.
                    out.status = "refused"
                    out.message = notes
            else:
                out = Outcome("other", "the run is neither read nor listed as a problem")
        out.leftovers = sorted(_listing(root) - before)
        return _judge(case, out)


def probe_stored_config(case: Case, work: Path | None = None) -> Outcome:
    """``check_run_config`` (what every command that loads a run checks first) on a run folder
    whose ``collab_config.yaml`` is the case's mapping; no module may be imported meanwhile."""
    from collabmarl.experiment.build import check_run_config
    from collabmarl.experiment.trust import stored_config_problems

    stored_config_problems(GOOD_STORED)  # the registries it reads are imported once, here
    with _fresh(work) as folder:
        run = Path(folder) / "run"
        run.mkdir(exist_ok=True)
        (run / "collab_config.yaml").write_text(yaml.safe_dump(case.data))
        before = set(sys.modules)
        out, _ = _attempt(lambda: check_run_config(run))
        imported = sorted(set(sys.modules) - before)
        if imported:
            out.broken = f"imported {imported[:3]}"
        return _judge(case, out)


CHECKPOINT_DAMAGE = {
    "flipped byte": r"its sha256 differs from its record's",
    "cut short": r"it is (cut short|empty): [\d,]+ bytes, where its record says",
    "empty": r"it is empty: 0 bytes",
    "bytes inserted": r"it is longer: [\d,]+ bytes",
    "record missing": r"its record checkpoint_400\.pt\.json is missing",
    "record replaced": r"its record checkpoint_400\.pt\.json is unreadable",
    "record values": r"is unreadable|it is (cut short|empty|longer)|its sha256 differs",
}
"""What a damaged checkpoint of a run with records is refused for, by kind of damage."""


@functools.cache
def trained_save() -> Path:
    """A save folder holding one real smoke run (MAPPO on balance) with checkpoints at 200 and
    400 frames, trained once per process (seconds) and damaged only in copies."""
    from collabmarl.experiment.build import train

    save = Path(tempfile.mkdtemp(prefix="collab-fuzz-run-")) / "save"
    atexit.register(shutil.rmtree, save.parent, ignore_errors=True)
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        train(["algorithm=mappo", "task=vmas/balance", "experiment=smoke",
               "experiment.max_n_iters=2", "experiment.checkpoint_interval=200",
               "experiment.checkpoint_at_end=false", f"experiment.save_folder={save}"])  # fmt: skip
    return save


def damage_checkpoint(path: Path, damage: dict[str, Any]) -> None:
    """Damage the checkpoint ``path`` (or its record) as ``damage`` says: ``kind`` (a key of
    :data:`CHECKPOINT_DAMAGE`), ``offset`` (taken modulo the size), ``byte`` (xor, nonzero),
    ``junk`` (bytes, not empty), ``record`` (a record's bytes)."""
    from collabmarl.runs import checkpoint_record

    data = bytearray(path.read_bytes())
    at = damage["offset"] % len(data)
    kind = damage["kind"]
    if kind == "flipped byte":
        data[at] ^= damage["byte"]
    elif kind == "cut short":
        del data[at:]
    elif kind == "empty":
        data = bytearray()
    elif kind == "bytes inserted":
        data[at:at] = damage["junk"]
    elif kind == "record missing":
        checkpoint_record(path).unlink()
    else:
        checkpoint_record(path).write_bytes(damage["record"])
    path.write_bytes(bytes(data))


def _files(folder: Path) -> Counter[str]:
    """The sha256 of every file under ``folder``, as a multiset: what is kept, whatever its
    name."""
    return Counter(hashlib.sha256(p.read_bytes()).hexdigest() for p in folder.rglob("*")
                   if p.is_file())  # fmt: skip


def probe_checkpoint(case: Case, work: Path | None = None) -> Outcome:
    """A copy of a real run whose newest checkpoint (``target: newest``) or every checkpoint
    (``all``) is damaged, in a run with records or (``legacy``) in one written before them:
    ``load_checkpoint`` of the newest must refuse it naming the file (a legacy run's may load:
    it could not be checked); ``resume_point`` must go on from a checkpoint that loads and is
    not damaged (legacy: that loads), or refuse naming every damaged file; and no file may be
    lost or changed on the way, only renamed."""
    from collabmarl.experiment.resume import load_checkpoint
    from collabmarl.runs import checkpoint_record, checkpoints, find_runs
    from collabmarl.sweep.worker import resume_point

    damage = case.data
    with _fresh(work) as folder, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a legacy run's note that it could not be checked
        save = Path(folder) / "save"
        shutil.rmtree(save, ignore_errors=True)
        shutil.copytree(trained_save(), save)
        (run,) = find_runs(save)
        found = checkpoints(run)
        if damage["legacy"]:
            for checkpoint in found:
                checkpoint_record(checkpoint).unlink()
        damaged = found if damage["target"] == "all" else found[:1]
        for checkpoint in damaged:
            damage_checkpoint(checkpoint, damage)
        kept = _files(run)
        out, _ = _attempt(lambda: load_checkpoint(found[0]))
        resumed, point = _attempt(lambda: resume_point(save))
        if resumed.status == "other":
            out.broken = f"resume escaped as {resumed.message}"
        elif resumed.status == "refused":
            missed = [p.name for p in damaged if f"{p.name}: " not in resumed.message]
            if not re.search(r"no checkpoint of run .* passes its check", resumed.message):
                out.broken = f"resume refused with {resumed.message[:200]!r}"
            elif missed or len(damaged) < len(found):
                out.broken = f"resume refused, naming {missed} among the damaged ones"
        elif point is None or (point.checkpoint in damaged and not damage["legacy"]):
            out.broken = f"resumed from {point and point.checkpoint.name}, which is damaged"
        elif _attempt(lambda: load_checkpoint(point.checkpoint))[0].status != "accepted":
            out.broken = f"resumed from {point.checkpoint.name}, which does not load"
        if out.broken is None and _files(run) != kept:
            out.broken = "a file was lost or changed, not only renamed"
        return _judge(case, out, name=found[0].name)


PROBES: dict[str, Callable[..., Outcome]] = {
    "npz": probe_trajectory,
    "csv": probe_trajectory,
    "grid": probe_grid,
    "layout": probe_layout,
    "marl-eval": probe_marl_eval,
    "run-files": probe_marl_eval,
    "entropy-cli-npz": probe_entropy_cli,
    "entropy-cli-csv": probe_entropy_cli,
    "stored-config": probe_stored_config,
    "checkpoint": probe_checkpoint,
}


def probe(case: Case, work: Path | None = None) -> Outcome:
    """Run the case's reader on it."""
    return PROBES[case.reader](case, work)


# ----------------------------------------------------------------------------- building blocks

NONFINITE = [math.nan, math.inf, -math.inf]
SHAPES = st.tuples(st.integers(1, 5), st.integers(1, 4), st.sampled_from([2, 3]))


def npz(**arrays: Any) -> bytes:
    """An ``.npz`` archive's bytes (object arrays are pickled, as numpy does)."""
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def raw_npz(members: dict[str, bytes]) -> bytes:
    """A zip of raw members, e.g. a ``positions.npy`` whose header lies about its size."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return buf.getvalue()


def npy_header(shape: tuple[int, ...], descr: str = "<f8") -> bytes:
    """The header of a ``.npy`` file declaring ``shape``, with no data after it."""
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        buf, {"descr": descr, "fortran_order": False, "shape": shape}
    )
    return buf.getvalue()


@st.composite
def positions(draw: st.DrawFn, shape: Any = SHAPES) -> np.ndarray:
    t, n, d = draw(shape)
    seed = draw(st.integers(0, 2**32 - 1))
    return np.random.default_rng(seed).uniform(-3, 3, (t, n, d))


def insert_bytes(data: bytes, junk: bytes, at: int) -> bytes:
    at = at % (len(data) + 1)
    return data[:at] + junk + data[at:]


# ----------------------------------------------------------------------------- npz


@st.composite
def npz_cases(draw: st.DrawFn) -> Case:
    """Hostile ``.npz`` trajectories."""
    kind = draw(st.sampled_from(NPZ_KINDS))
    pos = draw(positions())
    t, n, d = pos.shape
    if kind == "non-finite value":
        name = draw(st.sampled_from(["positions", "velocities", "accelerations"]))
        arr = pos.copy()
        arr[tuple(draw(st.integers(0, s - 1)) for s in arr.shape)] = draw(
            st.sampled_from(NONFINITE)
        )
        arrays = {"positions": pos, name: arr}
        return Case("npz", kind, npz(**arrays), rf"{name}\[[0-9, ]+\] = .* is not finite")
    if kind == "huge value":
        arr = pos.copy()
        arr[0, draw(st.integers(0, n - 1)), 0] = draw(st.floats(1e13, 1e308)) * draw(
            st.sampled_from([1, -1])
        )
        return Case("npz", kind, npz(positions=arr), r"positions\[0, \d+, 0\] = .* is beyond")
    if kind == "wrong shape":
        shape = draw(st.lists(st.integers(0, 4), max_size=4).map(tuple).filter(
            lambda s: not (len(s) == 3 and s[0] >= 1 and s[1] >= 1 and s[2] in (2, 3))
        ))  # fmt: skip
        return Case("npz", kind, npz(positions=np.zeros(shape)), r"positions must be \[T, n, d\]")
    if kind == "wrong dtype":
        arr = draw(
            st.sampled_from(["text", "bytes", "complex", "bool", "date", "record", "object"])
        )
        values = {
            "text": pos.astype(str), "bytes": pos.astype("S8"), "complex": pos + 1j,
            "bool": pos > 0, "date": np.zeros(pos.shape, "datetime64[s]"),
            "record": np.zeros(pos.shape, "f8,i4"), "object": pos.astype(object),
        }[arr]  # fmt: skip
        key = draw(st.sampled_from(["positions", "velocities"]))
        arrays = {"positions": pos, key: values}
        return Case("npz", f"{kind} ({arr})", npz(**arrays), rf"{key} has dtype")
    if kind == "velocities shape":
        other = draw(SHAPES.filter(lambda s: s != pos.shape))
        return Case("npz", kind, npz(positions=pos, velocities=np.zeros(other)),
                    r"velocities has shape")  # fmt: skip
    if kind == "labels":
        bad = draw(st.sampled_from(["count", "fraction", "nan", "complex"]))
        labels = {
            "count": np.zeros(n + draw(st.integers(1, 3)), int), "fraction": np.full(n, 0.5),
            "nan": np.full(n, np.nan), "complex": np.zeros(n, complex),
        }[bad]  # fmt: skip
        return Case("npz", f"{kind} ({bad})", npz(positions=pos, labels=labels), r"labels")
    if kind == "dt":
        dt = draw(st.sampled_from([np.nan, np.inf, -1.0, 0.0, np.zeros(3), np.array("0.1"),
                                   np.array(True)]))  # fmt: skip
        return Case("npz", kind, npz(positions=pos, dt=dt), r"dt")
    if kind == "huge declared shape":
        agents = draw(st.integers(MAX_AGENTS + 1, 10**12))
        frames = draw(st.integers(1, 10**9))
        shape = draw(st.sampled_from([(frames, agents, 2), (MAX_VALUES, 2, 3), (1, agents, 3)]))
        data = raw_npz({"positions.npy": npy_header(shape) + b"\0" * 64})
        return Case("npz", kind, data, r"agents, more than|numbers a trajectory file may hold")
    if kind == "truncated":
        good = npz(positions=pos, velocities=pos)
        data = good[: draw(st.integers(0, len(good) - 1))]
        return Case("npz", kind, data, r"not a readable \.npz|the file is empty")
    if kind == "random bytes":
        data = draw(st.binary(max_size=300))
        return Case("npz", kind, data, r"not a readable \.npz|the file is empty|single \.npy")
    if kind == "a .npy, not .npz":
        buf = io.BytesIO()
        np.save(buf, pos)
        return Case("npz", kind, buf.getvalue(), r"single \.npy array, not an \.npz")
    if kind == "no positions":
        key = draw(st.sampled_from(["pos", "velocities", "x", "positions.npy"]))
        return Case("npz", kind, npz(**{key: pos}), r"no 'positions' array")
    # flipped bytes: may still be valid (a timestamp), so only the contract is checked
    data = bytearray(npz(positions=pos))
    for _ in range(draw(st.integers(1, 3))):
        data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
    return Case("npz", "flipped bytes", bytes(data), None)


NPZ_KINDS = ["non-finite value", "huge value", "wrong shape", "wrong dtype", "velocities shape",
             "labels", "dt", "huge declared shape", "truncated", "random bytes",
             "a .npy, not .npz", "no positions", "flipped bytes"]  # fmt: skip


# ----------------------------------------------------------------------------- csv


def csv_rows(pos: np.ndarray, *, dt: float = 0.1) -> list[list[str]]:
    """Rows ``t, agent, x, y[, z]`` of a trajectory."""
    t, n, d = pos.shape
    return [[repr(round(dt * f, 6)), f"a{i}", *(repr(float(v)) for v in pos[f, i])]
            for f in range(t) for i in range(n)]  # fmt: skip


def csv_text(header: list[str], rows: list[list[str]]) -> bytes:
    return ("\n".join(",".join(r) for r in [header, *rows]) + "\n").encode()


@st.composite
def csv_cases(draw: st.DrawFn) -> Case:
    """Hostile ``.csv`` trajectories."""
    kind = draw(st.sampled_from(CSV_KINDS))
    pos = draw(positions())
    t, n, d = pos.shape
    header = ["t", "agent", "x", "y", "z"][: 2 + d]
    rows = csv_rows(pos)
    row = draw(st.integers(0, len(rows) - 1))
    if kind == "non-finite value":
        col = draw(st.sampled_from([0, *range(2, 2 + d)]))
        rows[row][col] = draw(st.sampled_from(["nan", "inf", "-inf", "1e999", "NaN", ""]))
        return Case("csv", kind, csv_text(header, rows),
                    rf"column '{header[col]}' must hold finite numbers")  # fmt: skip
    if kind == "text in a number column":
        col = draw(st.sampled_from([0, *range(2, 2 + d)]))
        if draw(st.booleans()):
            for r in rows:  # a whole column of true/false
                r[col] = draw(st.sampled_from(["True", "false"]))
        else:
            rows[row][col] = draw(st.sampled_from(["abc", "True", "0x1F", "1e", "--1", "[1]", "é"]))
        return Case("csv", kind, csv_text(header, rows),
                    rf"column '{header[col]}' must hold finite numbers")  # fmt: skip
    if kind == "ragged row":
        if draw(st.booleans()):
            rows[row] = rows[row] + ["1.0"] * draw(st.integers(1, 3))
        else:
            rows[row] = rows[row][: draw(st.integers(1, len(header) - 1))]
        return Case("csv", kind, csv_text(header, rows),
                    r"not a readable CSV|must hold finite numbers|is empty in line")  # fmt: skip
    if kind == "empty file":
        data = draw(st.sampled_from([b"", b"\n", b"  \n\n", b"\r\n"]))
        return Case("csv", kind, data, r"the file is empty")
    if kind == "header only":
        return Case("csv", kind, csv_text(header, []), r"header but no rows")
    if kind == "not UTF-8":
        junk = draw(
            st.sampled_from([b"\xff", b"\xfe\xff", b"\xc3\x28", b"\x80abc", b"\xed\xa0\x80"])
        )
        data = insert_bytes(csv_text(header, rows), junk, draw(st.integers(0, 10**6)))
        return Case("csv", kind, data, r"is not UTF-8 text")
    if kind == "missing column":
        drop = draw(st.sampled_from(["t", "agent", "x", "y"]))
        j = header.index(drop)
        data = csv_text([h for h in header if h != drop], [r[:j] + r[j + 1 :] for r in rows])
        return Case("csv", kind, data, rf"missing column\(s\) \['{drop}'\]")
    if kind == "huge agent count":
        extra = draw(st.integers(1, 50))
        many = [["0", str(i), "0.5", "0.5"] for i in range(MAX_AGENTS + extra)]
        return Case("csv", kind, csv_text(["t", "agent", "x", "y"], many), r"agents, more than")
    if kind == "duplicate row":
        rows.insert(row, list(rows[row]))
        return Case("csv", kind, csv_text(header, rows), r"appears twice at t=")
    if kind == "missing row" and t >= 2 and n >= 2:
        del rows[row]
        return Case("csv", kind, csv_text(header, rows), r"rows for \d+ times x \d+ agents")
    if kind == "uneven t" and t >= 3:
        for r in rows:
            f = round(float(r[0]) / 0.1)
            r[0] = repr(0.1 * f + (0.37 if f == t - 1 else 0.0))
        return Case("csv", kind, csv_text(header, rows), r"column 't' is not evenly spaced")
    if kind == "two labels for one agent" and t >= 2:
        first = rows[0][0]
        labelled = [[*r, "1" if r[1] == "a0" and r[0] == first else "0"] for r in rows]
        return Case("csv", kind, csv_text([*header, "label"], labelled),
                    r"agent a0 has more than one label")  # fmt: skip
    if kind == "empty label or agent":
        col = draw(st.sampled_from(["agent", "label"]))
        labelled = [[*r, "0"] for r in rows]
        labelled[row][1 if col == "agent" else -1] = ""
        return Case("csv", kind, csv_text([*header, "label"], labelled),
                    rf"column '{col}' is empty in line {row + 2}")  # fmt: skip
    data = draw(st.one_of(st.binary(max_size=200), st.text(max_size=200).map(str.encode)))
    return Case("csv", "random bytes", data, None)


CSV_KINDS = ["non-finite value", "text in a number column", "ragged row", "empty file",
             "header only", "not UTF-8", "missing column", "huge agent count", "duplicate row",
             "missing row", "uneven t", "two labels for one agent", "empty label or agent",
             "random bytes"]  # fmt: skip


# ----------------------------------------------------------------------------- grid YAML

GOOD_GRID = {"tasks": ["vmas/balance"], "algorithms": ["mappo"], "variants": ["none", "c"],
             "seeds": [0], "experiment": "smoke"}  # fmt: skip

_scalars = st.one_of(
    st.integers(-(2**40), 2**40), st.floats(allow_nan=True), st.booleans(), st.none(),
    st.text(max_size=12),
)  # fmt: skip
_not_lists = st.one_of(_scalars, st.dictionaries(st.text(max_size=4), _scalars, max_size=2))
_junk = st.one_of(_scalars, st.lists(_scalars, max_size=2), st.dictionaries(
    st.text(max_size=4), _scalars, max_size=2))  # fmt: skip
_bad_names = st.one_of(
    st.sampled_from(["", "a/b", "../x", "a b", "m=1", ".hidden", "x;rm", "<script>", "é"]),
    st.integers(), st.floats(), st.booleans(), st.none(), st.lists(_scalars, max_size=2),
)  # fmt: skip


def _list_with(bad: st.SearchStrategy[Any], good: list[Any]) -> st.SearchStrategy[Any]:
    """A list holding ``good`` and at least one ``bad`` item, in a drawn order."""
    return st.tuples(st.lists(bad, min_size=1, max_size=2), st.randoms()).map(
        lambda x: x[1].sample(good + x[0], len(good) + len(x[0]))
    )


_bad_tasks = st.one_of(
    st.sampled_from(["balance", "vmas/../x", "vmas/a b", "../vmas/x", "vmas/", "/x", "vmas//x",
                     "vmas/.x", "vmas/x=1"]),
    st.text(max_size=8).filter(lambda t: "/" not in t), st.integers(), st.none(), st.floats(),
    st.lists(st.text(max_size=3), max_size=2),
)  # fmt: skip
_bad_variant = st.one_of(
    st.integers(), st.floats(), st.none(), st.lists(_scalars, max_size=2),
    st.sampled_from(["cc", "C", "", "c;a"]),
    st.fixed_dictionaries({"coalition": st.sampled_from(["cc", 5, None, ["c"]])}),
    st.fixed_dictionaries({"coalition": st.just("c"), "name": st.one_of(
        st.sampled_from(["x", "{algorithm}{", "{algorithm}{0}", "{algorithm}/x", "{foo}{algorithm}",
                         "../{algorithm}", "{algorithm}}", "{algorithm.x}", " {algorithm}"]),
        st.integers(), st.lists(st.text(max_size=3), max_size=1))}),
    st.fixed_dictionaries({"coalition": st.just("c"), "layot": st.just("contiguous:2")}),
    st.fixed_dictionaries({"coalition": st.just("c"), "layout": st.sampled_from(
        ["blocks:2", [-1, 0], [0.5], "contiguous:0", ["a"], 7])}),
    st.fixed_dictionaries({"coalition": st.just("c"), "label": st.sampled_from(["yes", 1, None])}),
    st.fixed_dictionaries({"coalition": st.just("c"), "encoding": st.sampled_from(["hot", 1])}),
    st.just({1: "c"}),
)  # fmt: skip
_bad_count = st.one_of(
    st.text(max_size=5), st.floats(allow_nan=True).filter(lambda v: not v.is_integer()),
    st.just(2.0), st.booleans(), st.integers(max_value=-1), st.lists(st.integers(0, 9), max_size=2),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=1),
)  # fmt: skip
_bad_resource = st.one_of(
    st.text(max_size=5), st.sampled_from([math.nan, math.inf, -math.inf, -1, -0.5, 1025, 1e9]),
    st.booleans(), st.none(), st.lists(st.integers(0, 3), max_size=2),
)  # fmt: skip

BAD_GRID_VALUES: dict[str, st.SearchStrategy[Any]] = {
    "tasks": st.one_of(_not_lists, st.just([]), _list_with(_bad_tasks, ["vmas/balance"])),
    "algorithms": st.one_of(_not_lists, st.just([]), _list_with(_bad_names, ["mappo"])),
    "variants": st.one_of(_not_lists, st.just([]), _list_with(_bad_variant, ["none"])),
    "seeds": st.one_of(_not_lists, st.just([]), _list_with(st.one_of(
        st.text(max_size=4), st.floats(), st.booleans(), st.none(), st.integers(max_value=-1),
        st.integers(min_value=2**32), st.lists(st.integers(0, 3), max_size=2)), [0])),
    "experiment": _bad_names,
    "name": _bad_names,
    "overrides": st.one_of(
        st.text(max_size=8), st.integers(),
        st.dictionaries(st.text(max_size=3), _scalars, max_size=1),
        _list_with(st.one_of(st.integers(), st.none(), st.sampled_from(["x", "seed", ""])),
                   ["experiment.lr=0.1"])),
    "task_overrides": st.one_of(
        st.text(max_size=8), st.integers(), st.lists(st.text(max_size=3), max_size=2),
        st.just({"vmas/wheel": ["task.max_steps=1"]}), st.just({"vmas/balance": "x=1"}),
        st.just({"vmas/balance": [5]}), st.just({"vmas/balance": None})),
    "checkpoint_interval": _bad_count,
    "num_cpus": st.one_of(_bad_resource, st.just(0)),
    "num_gpus": _bad_resource,
    "resources": st.one_of(
        st.text(max_size=5), st.integers(), st.lists(st.integers(), max_size=2),
        st.just({"tasks": ["vmas/x"]}), st.just({"gpus": 1}),
        st.fixed_dictionaries({"num_cpus": _bad_resource})),
}  # fmt: skip
"""Per grid key: values of a wrong type or range, each of which must be refused."""

PYTHON_TAGS = [
    b"!!python/object/apply:os.system ['touch {WORK}/pwned']\n",
    b"tasks: !!python/object/apply:os.system ['touch {WORK}/pwned']\nalgorithms: [mappo]\n",
    b"tasks: [vmas/balance]\nalgorithms: [!!python/name:os.system ]\n",
    b"tasks: !!python/object/new:subprocess.Popen [['touch', '{WORK}/pwned']]\n",
    b"tasks: [vmas/balance]\nalgorithms: [mappo]\nname: !!python/object:pathlib.Path {}\n",
]
"""YAML that would run code under ``yaml.load``: ``safe_load`` must refuse every one."""


def _yaml(data: Any) -> bytes:
    return yaml.safe_dump(data, allow_unicode=True, sort_keys=False).encode()


@st.composite
def grid_cases(draw: st.DrawFn) -> Case:
    """Hostile grid YAML files."""
    kind = draw(st.sampled_from(GRID_KINDS))
    if kind == "wrong type or range":
        key = draw(st.sampled_from(sorted(BAD_GRID_VALUES)))
        grid = {**GOOD_GRID, key: draw(BAD_GRID_VALUES[key])}
        expect = {
            "resources": r"resources|num_cpus",
            "tasks": r"task",
            "seeds": r"seed",
            "algorithms": r"algorithm",
            "variants": r"variant|coalition\.",
        }.get(key, key)
        return Case("grid", f"{kind} ({key})", _yaml(grid), expect)
    if kind == "unknown key":
        key = draw(st.text(min_size=1, max_size=10).filter(
            lambda k: k not in {*GOOD_GRID, "overrides", "task_overrides", "checkpoint_interval",
                                "num_cpus", "num_gpus", "name", "resources"}))  # fmt: skip
        return Case("grid", kind, _yaml({**GOOD_GRID, key: 1}), r"grid key .* is unknown")
    if kind == "non-string key":
        key = draw(st.one_of(st.integers(), st.booleans(), st.floats(allow_nan=False)))
        return Case("grid", kind, _yaml({**GOOD_GRID, key: 1}), r"grid key .* is unknown")
    if kind == "python tag":
        return Case("grid", kind, draw(st.sampled_from(PYTHON_TAGS)), r"is not valid YAML")
    if kind == "binary tag":  # safe_load makes bytes of it: a wrong type
        data = b"tasks: [vmas/balance]\nalgorithms: !!binary aGVsbG8=\n"
        return Case("grid", kind, data, r"grid algorithms=b'hello' must be a non-empty list")
    if kind == "not UTF-8":
        junk = draw(st.sampled_from([b"\xff", b"\xc3\x28", b"\x80"]))
        data = insert_bytes(_yaml(GOOD_GRID), junk, draw(st.integers(0, 10**6)))
        return Case("grid", kind, data, r"is not UTF-8 text")
    if kind == "empty":
        data = draw(st.sampled_from([b"", b"\n", b"# a comment\n", b"---\n", b"~\n", b"null\n"]))
        return Case("grid", kind, data, r"is empty")
    if kind == "not a mapping":
        data = _yaml(draw(st.one_of(st.lists(_scalars, max_size=3), _scalars.filter(
            lambda v: v is not None and v != ""))))  # fmt: skip
        return Case("grid", kind, data, r"must be a YAML mapping")
    if kind == "missing key":
        drop = draw(st.sampled_from(["tasks", "algorithms"]))
        grid = {k: v for k, v in GOOD_GRID.items() if k != drop}
        return Case("grid", kind, _yaml(grid), rf"grid needs {drop}")
    if kind == "deep nesting":
        depth = draw(st.integers(2000, 20000))
        data = draw(st.sampled_from(["[" * depth, "tasks: " + "[" * depth + "]" * depth,
                                     "{a: " * depth]))  # fmt: skip
        return Case("grid", kind, data.encode(), r"is not valid YAML")
    if kind == "truncated":
        good = _yaml({**GOOD_GRID, "overrides": ["experiment.lr=0.1"], "checkpoint_interval": 200})
        return Case("grid", kind, good[: draw(st.integers(0, len(good)))], None)
    data = draw(st.one_of(st.text(max_size=200).map(str.encode), st.binary(max_size=200)))
    return Case("grid", "random text", data, None)


GRID_KINDS = ["wrong type or range", "unknown key", "non-string key", "python tag", "binary tag",
              "not UTF-8",
              "empty", "not a mapping", "missing key", "deep nesting", "truncated",
              "random text"]  # fmt: skip


# ----------------------------------------------------------------------------- layouts

_bad_labels = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, -1, 0.5, True, False, None, "a", "", [0],
                     (1,), {}, b"0", 10**20, MAX_LABEL + 1, 1e300, complex(1, 0)]),
    st.integers(max_value=-1), st.integers(min_value=MAX_LABEL + 1),
    st.floats().filter(lambda v: not v.is_integer()), st.text(max_size=3),
)  # fmt: skip


@st.composite
def layout_cases(draw: st.DrawFn) -> Case:
    """Hostile coalition layouts."""
    kind = draw(st.sampled_from(LAYOUT_KINDS))
    n = draw(st.integers(1, 8))
    if kind == "random text":
        return Case("layout", kind, draw(st.text(max_size=40)), None, n)
    if kind == "near miss":
        text = draw(
            st.from_regex(
                r"\A ?(contiguous|roundrobin|single|individual|none|\[|)"
                r"[:\[\], 0-9a-zK_.+-]{0,14}\Z"
            )
        )
        return Case("layout", kind, text, None, n)  # fmt: skip
    if kind == "bad label in a list":
        labels = draw(_list_with(_bad_labels, [0] * (n - 1)))
        return Case("layout", kind, labels, r"coalition\.layout=.*label", len(labels))
    if kind == "wrong type":
        value = draw(st.sampled_from([{"a": 1}, b"[0,1]", {0, 1}, 1.5, 3, None, np.zeros(3),
                                      object()]))  # fmt: skip
        return Case("layout", kind, value, r"coalition\.layout=.* has type|label", n)
    if kind == "huge K":
        k = draw(st.integers(n + 1, 10**30))
        spec = f"{draw(st.sampled_from(['contiguous', 'roundrobin']))}:{k}"
        return Case("layout", kind, spec, rf"asks for {k} coalitions", n)
    agents = draw(st.sampled_from([0, -1, -(10**9), 10**7, 10**12, True, 2.5, "4", None]))
    spec = draw(st.sampled_from(["single", "individual", "contiguous:1", "roundrobin:1"]))
    return Case("layout", "bad agent count", spec, r"n_agents", agents)  # type: ignore[arg-type]


LAYOUT_KINDS = ["random text", "near miss", "bad label in a list", "wrong type", "huge K",
                "bad agent count"]  # fmt: skip


# ----------------------------------------------------------------------------- marl-eval json

_json_leaf = st.one_of(
    st.none(), st.booleans(), st.integers(-(2**70), 2**70), st.floats(allow_nan=True),
    st.text(max_size=8),
)  # fmt: skip
_json = st.recursive(
    _json_leaf,
    lambda inner: st.one_of(st.lists(inner, max_size=3),
                            st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=12,
)  # fmt: skip
HOSTILE_VALUES = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, "600", "x", None, [], {}, [[1.0, 2.0]],
                     [[1.0], 2.0], True, -5, 10**30, "x" * 300, [math.nan], ["1.0"], [True],
                     [10**400], {"0": 1.0}, [1e308, 1e308]]),
    _json,
)  # fmt: skip


def _paths(value: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every path to a value inside nested dicts and lists."""
    out = [prefix] if prefix else []
    if isinstance(value, dict):
        for k, v in value.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            out += _paths(v, (*prefix, i))
    return out


def _replace(value: Any, path: tuple[Any, ...], new: Any) -> Any:
    if not path:
        return new
    copy = dict(value) if isinstance(value, dict) else list(value)
    copy[path[0]] = _replace(value[path[0]], path[1:], new)
    return copy


def _rename(value: dict[str, Any], depth: int, name: str) -> dict[str, Any]:
    """``value`` with the one key at ``depth`` (0: env, 1: task, 2: algorithm, 3: seed) renamed."""
    ((key, inner),) = value.items()
    return {name: inner} if depth == 0 else {key: _rename(inner, depth - 1, name)}


def _dump(value: Any) -> bytes:
    return json.dumps(value).encode()  # NaN and Infinity, as Python's json writes them


@st.composite
def marl_eval_cases(draw: st.DrawFn) -> Case:
    """Hostile marl-eval json files."""
    kind = draw(st.sampled_from(MARL_EVAL_KINDS))
    good = json.dumps(GOOD_JSON, indent=2).encode()
    if kind == "truncated":
        return Case("marl-eval", kind, good[: draw(st.integers(0, len(good) - 1))],
                    r"corrupt marl-eval json")  # fmt: skip
    if kind == "not UTF-8":
        junk = draw(st.sampled_from([b"\xff", b"\xc3\x28", b"\x80", b"\xed\xa0\x80"]))
        data = insert_bytes(good, junk, draw(st.integers(0, 10**6)))
        return Case("marl-eval", kind, data, r"corrupt marl-eval json .*not UTF-8|corrupt")
    if kind == "random json":
        return Case("marl-eval", kind, _dump(draw(_json)), r"marl-eval json")
    if kind == "random bytes":
        return Case("marl-eval", kind, draw(st.binary(max_size=200)), r"marl-eval json")
    if kind == "wrong structure":
        level = draw(st.integers(0, 4))  # 0: the file, 1: env, ..., 4: the seed's entries
        node: Any = GOOD_JSON
        path: tuple[Any, ...] = ()
        for _ in range(level):
            ((key, node),) = node.items()
            path = (*path, key)
        new = draw(st.sampled_from([[node], list(node.values()), "x", 5, None, [],
                                    {**node, "extra": node}]))  # fmt: skip
        if new == {**node, "extra": node} and level == 4:
            new = None
        return Case("marl-eval", f"{kind} (level {level})", _dump(_replace(GOOD_JSON, path, new)),
                    r"marl-eval json")  # fmt: skip
    if kind == "bad step":
        field_ = draw(st.sampled_from(["step_count", "return"]))
        new = draw(st.sampled_from({
            "step_count": ["600", 600.5, None, True, -1, 10**30, [600], {"n": 600}, math.nan],
            "return": ["1.0", 1.0, [[1.0, 2.0]], [[1.0], 2.0], [math.nan], [math.inf], ["1"],
                       [True], [None], {"a": 1.0}, [10**400], [1e308, 1e308], "abc"],
        }[field_]))  # fmt: skip
        step = draw(st.sampled_from(["step_1", "step_2"]))
        path = ("vmas", "balance", "mappo", "seed_0", step, field_)
        # a list per episode of lists of one length, or of flags: marl-eval's mean reads both
        averaged = field_ == "return" and new in ([[1.0, 2.0]], [True])
        return Case("marl-eval", f"{kind} ({field_})", _dump(_replace(GOOD_JSON, path, new)),
                    None if averaged else rf"marl-eval json .*{step}")  # fmt: skip
    if kind == "step without step_count":
        doc = _replace(GOOD_JSON, ("vmas", "balance", "mappo", "seed_0", "step_2"),
                       {"return": [1.0]})  # fmt: skip
        return Case("marl-eval", kind, _dump(doc), r"step_2' has step_count=None")
    if kind == "duplicate frames":
        doc = _replace(GOOD_JSON, ("vmas", "balance", "mappo", "seed_0", "step_2", "step_count"),
                       600)  # fmt: skip
        return Case("marl-eval", kind, _dump(doc), r"are both at 600 frames")
    if kind == "bad name":
        depth = draw(st.integers(1, 3))  # task, algorithm, run key (the env name is not read)
        bad = ["", " ", "COMBINED", "x" * 300]
        name = draw(st.sampled_from([*bad, "seed_x", "seed_1.5", "seed_", "seed_٣", "seed_1_0"]))
        if depth == 3:  # as marl-eval, any run key names a run; only an empty or huge one is bad
            expect = r"run key .* must be a seed" if name in ("", " ", "x" * 300) else None
        else:
            expect = r"name .* must be 1 to" if name in bad else None
        return Case("marl-eval", f"{kind} (level {depth})", _dump(_rename(GOOD_JSON, depth, name)),
                    expect)  # fmt: skip
    if kind == "deep nesting":
        depth = draw(st.integers(2000, 200000))
        return Case("marl-eval", kind, ("[" * depth + "]" * depth).encode(),
                    r"corrupt marl-eval json .*nested too deeply")  # fmt: skip
    if kind == "huge number":
        digits = draw(st.integers(4301, 20000))
        doc = _dump(GOOD_JSON).replace(b"600", b"6" * digits, 1)
        return Case("marl-eval", kind, doc, r"corrupt marl-eval json")
    # one leaf or subtree replaced by a hostile value: may still be valid (agents_return)
    paths = _paths(GOOD_JSON)
    path = paths[draw(st.integers(0, len(paths) - 1))]
    doc = _replace(GOOD_JSON, path, draw(HOSTILE_VALUES))
    return Case("marl-eval", "mutated value", _dump(doc), None)


MARL_EVAL_KINDS = ["truncated", "not UTF-8", "random json", "random bytes", "wrong structure",
                   "bad step", "step without step_count", "duplicate frames", "bad name",
                   "deep nesting", "huge number", "mutated value"]  # fmt: skip


TIMERS_CSV = "{run}/scalars/timers_%s.csv"
_TIMER_NAMES = ("collection_time", "training_time", "evaluation_time", "iteration_time")


def _good_timers() -> dict[str, bytes]:
    return {TIMERS_CSV % n: b"0,1.0\n1,1.5\n" for n in _TIMER_NAMES}


@st.composite
def run_file_cases(draw: st.DrawFn) -> Case:
    """Hostile side files of a run with a good marl-eval json: ``collab_eval.json``, the csv
    timers, ``collab_config.yaml`` and the label history ``coalitions.jsonl``. The run must
    still be read, with a note."""
    kind = draw(st.sampled_from(["collab_eval.json", "timers csv", "collab_config.yaml",
                                 "coalitions.jsonl"]))  # fmt: skip
    if kind == "coalitions.jsonl":
        return draw(_coalition_cases())
    if kind == "collab_eval.json":
        data = draw(
            st.one_of(
                st.binary(max_size=100),
                _json.map(_dump),
                st.sampled_from(
                    [
                        b'{"checkpoint": 5, "returns": [1.0]}',
                        b'{"checkpoint": "c.pt"}',
                        b'{"checkpoint": "c.pt", "returns": "abc"}',
                        b"[" * 5000,
                        b'{"checkpoint": "c.pt", "returns": [[1, 2]]}',
                        b"\xff{}",
                        b'{"checkpoint": "c.pt", "returns": [NaN]}',
                        b'{"checkpoint": ',
                    ]
                ),
            )
        )
        return Case("run-files", kind, {"collab_eval.json": data}, r"collab_eval\.json")
    if kind == "timers csv":
        name = draw(st.sampled_from(_TIMER_NAMES))
        data = draw(
            st.one_of(
                st.sampled_from(
                    [
                        b"1\n2\n",
                        b"0,1,2\n",
                        b"0,1\n1\n",
                        b"0,nan\n",
                        b"0,-1\n",
                        b"a,b\n",
                        b"\xff\xfe",
                        b"0.5,1\n",
                        b"-1,1\n",
                        b"1e300,1\n",
                        b"0,inf\n",
                        b"0,1\n0,1,2\n",
                    ]
                ),
                st.binary(min_size=1, max_size=60).filter(lambda b: b"\n" in b or b"," in b),
            )
        )
        return Case("run-files", f"{kind} ({name})", {**_good_timers(), TIMERS_CSV % name: data},
                    None)  # fmt: skip
    data = draw(st.one_of(st.binary(max_size=100), st.text(max_size=60).map(str.encode),
                          st.sampled_from([b"- 1\n", b"coalition: 5\n", b"coalition: [a]\n",
                                           b"!!python/object/apply:os.system ['true']\n",
                                           b"[" * 400])))  # fmt: skip
    return Case("run-files", kind, {"collab_config.yaml": data, **_good_timers()}, None)


GOOD_COALITIONS = {"iteration": 0, "frames": 600, "layout": "se", "groups": {"agents": {
    "labels": [0, 0, 1, 1], "communities": [0, 0, 1, 2], "h2": 1.5, "n_coalitions": 2,
    "changed": 2, "nmi": 0.0}}}  # fmt: skip
"""One good line of a run's ``coalitions.jsonl``."""


@st.composite
def _coalition_cases(draw: st.DrawFn) -> Case:
    """``coalitions.jsonl``: one good line with one value replaced (named, line 1), or any
    bytes (which may be a valid empty or torn file); a note, never another error."""
    if draw(st.booleans()):
        path = draw(st.sampled_from(_paths(GOOD_COALITIONS)))
        new = draw(st.sampled_from([math.nan, math.inf, -1, True, "x", None, [], {}, 10**30,
                                    [0.5], [-1], [10**5], "x" * 300, [[0]]]))  # fmt: skip
        if path == ("groups", "agents", "h2") and new == 10**30:
            new = -1  # a huge entropy would be valid
        if path == ("layout",) and isinstance(new, str):
            new = 5  # any name is a layout's
        data = _dump(_replace(GOOD_COALITIONS, path, new)) + b"\n"
        return Case("run-files", f"coalitions.jsonl ({'.'.join(map(str, path))})",
                    {"coalitions.jsonl": data}, r"coalitions\.jsonl line 1")  # fmt: skip
    data = draw(st.one_of(st.binary(max_size=100), _json.map(lambda v: _dump(v) + b"\n"),
                          st.just(b"[" * 5000 + b"\n"), st.just(b"\xff\n")))  # fmt: skip
    return Case("run-files", "coalitions.jsonl (bytes)", {"coalitions.jsonl": data}, None)


GOOD_MODEL = {"name": "mlp", "num_cells": [64], "layer_class": "torch.nn.Linear",
              "activation_class": "torch.nn.Tanh", "activation_kwargs": None,
              "norm_class": None, "norm_kwargs": None}  # fmt: skip
GOOD_STORED = {
    "experiment": {"loggers": ["csv"], "wandb_extra_kwargs": {}, "project_name": "benchmarl"},
    "algorithm": {"share_param_critic": True},
    "task": {"max_steps": 100},
    "model": GOOD_MODEL,
    "critic_model": GOOD_MODEL,
    "coalition": {"layout": "auto"},
    "seed": 0,
    "choices": {"task": "vmas/balance", "algorithm": "mappo"},
}
"""A stored config that selects only what the package ships (the other values do not matter
to the check)."""
_SEGMENT = st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,10}", fullmatch=True)
DOTTED = st.lists(_SEGMENT, min_size=1, max_size=5).map(".".join)
"""Random dotted paths: what a planted class key could name."""
_CLASS_KEYS = ["layer_class", "activation_class", "norm_class", "gnn_class", "mlp_layer_class",
               "cnn_activation_class", "local_nn_activation_class", "subclass",
               "x_class"]  # fmt: skip


@st.composite
def stored_config_cases(draw: st.DrawFn) -> Case:
    """A stored ``collab_config.yaml`` with one planted value: a random dotted path (or a real,
    importable module) at a class key of the model or the critic model, nested in sequence
    layers to a random depth; a ``_target_`` anywhere; an interpolation at any leaf; an unknown
    task, algorithm, model, logger or wandb setting. Sometimes the value is an allowed class."""
    from collabmarl.experiment.trust import ALLOWED_CLASSES

    data = json.loads(json.dumps(GOOD_STORED))
    kind = draw(st.sampled_from(["class path", "target", "interpolation", "name"]))
    refusal = r"collab_config\.yaml selects code that collab-marl does not ship.*--trust-run"
    if kind == "class path":
        value = draw(st.one_of(DOTTED, st.sampled_from(["os.system", "subprocess.Popen",
                                                        "this.s", "antigravity.geohash",
                                                        "builtins.eval", "torch.load"]),
                               st.sampled_from(sorted(ALLOWED_CLASSES))))  # fmt: skip
        group = draw(st.sampled_from(["model", "critic_model"]))
        model: dict[str, Any] = {**GOOD_MODEL, draw(st.sampled_from(_CLASS_KEYS)): value}
        for i in range(draw(st.integers(0, 3))):
            model = {"layers": {f"l{i + 1}": model}, "intermediate_sizes": []}
        data[group] = model
        expect = None if value in ALLOWED_CLASSES else refusal
        return Case("stored-config", f"class path ({group}, {value[:40]})", data, expect)
    paths = [p for p in _paths(data) if p[0] != "seed"]
    path = draw(st.sampled_from(paths))
    if kind == "target":
        where = (
            _replace(data, path[:-1], {**_get(data, path[:-1]), "_target_": draw(DOTTED)})
            if isinstance(_get(data, path[:-1]), dict)
            else {**data, "_target_": draw(DOTTED)}
        )
        return Case("stored-config", "_target_", where, refusal)
    if kind == "interpolation":
        new = draw(st.sampled_from(["${oc.env:HOME}", "${oc.decode:'1'}", "x${now:%H}",
                                    "${oc.env:PATH,torch.nn.Tanh}"]))  # fmt: skip
        return Case("stored-config", f"interpolation ({'.'.join(map(str, path))})",
                    _replace(data, path, new), refusal)  # fmt: skip
    where = draw(st.sampled_from([("choices", "task"), ("choices", "algorithm"),
                                  ("model", "name"), ("critic_model", "name")]))  # fmt: skip
    bad = draw(st.one_of(DOTTED.filter(lambda v: v not in ("mlp", "gnn", "cnn", "gru", "lstm",
                                                           "deepsets", "mappo", "ippo", "qmix",
                                                           "vdn", "iql", "maddpg", "iddpg",
                                                           "masac", "isac")),
                         st.sampled_from([5, None, ["mappo"], {"a": 1}])))  # fmt: skip
    if where[1] == "task" and bad is None:
        bad = "vmas/no_such_task"
    if where == ("choices", "algorithm") and bad is None:
        bad = "no_such_algorithm"
    data = _replace(data, where, bad)
    if draw(st.booleans()):
        extra = draw(
            st.sampled_from(
                [
                    ("loggers", ["csv", draw(DOTTED)]),
                    ("wandb_extra_kwargs", {"base_url": "http://x"}),
                ]
            )
        )
        data["experiment"][extra[0]] = extra[1]
    return Case("stored-config", f"name ({'.'.join(where)})", data, refusal)


_RECORD_VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(-(2**70), 2**70), st.floats(allow_nan=True),
    st.text(max_size=70), st.just("0" * 64), st.just("A" * 64), st.lists(st.integers(), max_size=2),
)  # fmt: skip


@st.composite
def checkpoint_cases(draw: st.DrawFn) -> Case:
    """A checkpoint damaged at a random offset (a flipped byte, cut short there, bytes inserted
    there), emptied, or its record gone, replaced by random bytes, or holding hostile values;
    the newest checkpoint or every one; in a run with records or one written before them."""
    kind = draw(st.sampled_from(sorted(CHECKPOINT_DAMAGE)))
    legacy = (
        kind not in ("record missing", "record replaced", "record values")
        and draw(st.integers(0, 3)) == 0
    )
    target = "newest" if kind == "record missing" else draw(st.sampled_from(["newest", "all"]))
    record = draw(st.binary(max_size=80))
    if kind == "record values":
        fields = {"file": draw(_RECORD_VALUES), "bytes": draw(_RECORD_VALUES),
                  "sha256": draw(_RECORD_VALUES)}  # fmt: skip
        dropped = draw(st.sampled_from([None, "bytes", "sha256"]))
        record = json.dumps({k: v for k, v in fields.items() if k != dropped}).encode()
    damage = {
        "kind": kind,
        "offset": draw(st.one_of(st.integers(0, 4096), st.integers(0, 2**40))),
        "byte": draw(st.integers(1, 255)),
        "junk": draw(st.binary(min_size=1, max_size=64)),
        "record": record,
        "target": target,
        "legacy": legacy,
    }
    what = f"{kind} ({target}{', run without records' if legacy else ''})"
    return Case("checkpoint", what, damage, None if legacy else CHECKPOINT_DAMAGE[kind])


def _get(value: Any, path: tuple[Any, ...]) -> Any:
    for key in path:
        value = value[key]
    return value


STRATEGIES: dict[str, st.SearchStrategy[Case]] = {
    "npz": npz_cases(),
    "csv": csv_cases(),
    "grid": grid_cases(),
    "layout": layout_cases(),
    "marl-eval": marl_eval_cases(),
    "run-files": run_file_cases(),
    "entropy-cli-npz": npz_cases()
    .filter(lambda c: c.expect is not None)
    .map(lambda c: Case("entropy-cli-npz", c.what, c.data, c.expect)),
    "entropy-cli-csv": csv_cases()
    .filter(lambda c: c.expect is not None)
    .map(lambda c: Case("entropy-cli-csv", c.what, c.data, c.expect)),
    "stored-config": stored_config_cases(),
    "checkpoint": checkpoint_cases(),
}
"""Every strategy, by reader."""
