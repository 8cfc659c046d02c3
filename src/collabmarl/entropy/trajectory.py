"""Multi-agent trajectories: the data the timeline reads, from files (rollouts make them in
:mod:`collabmarl.rollout`).

A trajectory holds positions [T, n, d] and optionally velocities, accelerations, the time step
and per-agent coalition labels. Files: ``.npz`` with ``positions`` (optional ``velocities``,
``accelerations``, ``labels``, ``dt``), or CSV with columns ``t, agent, x, y[, z]`` (optional
``vx, vy[, vz]`` and ``label``).
"""

from __future__ import annotations

import io
import warnings
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from collabmarl.errors import CollabError

__all__ = [
    "Trajectory",
    "load_trajectory",
    "save_trajectory",
    "MAX_AGENTS",
    "MAX_VALUES",
    "MAX_ABS",
]

MAX_AGENTS = 10_000
"""Most agents a trajectory file may hold; a larger one is refused before its data is read."""
MAX_VALUES = 50_000_000
"""Most numbers in one array of a trajectory file (400 MB as float64)."""
MAX_ABS = 1e12
"""Largest magnitude of a coordinate, velocity or acceleration; beyond it squared distances
overflow or lose all precision."""

_SHAPE = "[T, n, d] with d = 2 or 3 (frames, agents, coordinates)"
_KINDS = {"b": "true/false", "c": "complex numbers", "O": "Python objects", "U": "text",
          "S": "bytes", "V": "raw records", "M": "dates", "m": "time spans"}  # fmt: skip


@dataclass(frozen=True)
class Trajectory:
    """One episode of agents' dynamics.

    >>> tr = Trajectory(np.zeros((3, 2, 2)), dt=0.1)
    >>> tr.n_frames, tr.n_agents
    (3, 2)
    """

    positions: np.ndarray
    """Positions [T, n, d], d = 2 or 3."""
    velocities: np.ndarray | None = None
    """Velocities [T, n, d]; None: finite differences of positions."""
    accelerations: np.ndarray | None = None
    """Accelerations [T, n, d]; None: finite differences of velocities."""
    dt: float | None = None
    """Time between frames (VMAS: ``env.scenario.world.dt``)."""
    labels: np.ndarray | None = None
    """Given coalition label per agent [n], compared with the communities."""
    episode: int = 0
    """Episode index, when several are recorded together."""

    def __post_init__(self) -> None:
        pos = _real_array(self.positions, "positions")
        if pos.ndim != 3 or pos.shape[2] not in (2, 3) or pos.shape[0] < 1 or pos.shape[1] < 1:
            raise CollabError(f"positions must be {_SHAPE}, got shape {pos.shape}")
        object.__setattr__(self, "positions", pos)
        for name in ("velocities", "accelerations"):
            arr = getattr(self, name)
            if arr is not None:
                arr = _real_array(arr, name)
                if arr.shape != pos.shape:
                    raise CollabError(f"{name} has shape {arr.shape} but positions has {pos.shape}")
                object.__setattr__(self, name, arr)
        if self.labels is not None:
            lab = _label_array(self.labels)
            if lab.size != pos.shape[1]:
                raise CollabError(
                    f"labels has {lab.size} entries but the trajectory has {pos.shape[1]} agents"
                )
            object.__setattr__(self, "labels", lab)
        if self.dt is not None:
            dt = self.dt
            if isinstance(dt, bool) or not isinstance(dt, int | float | np.integer | np.floating):
                raise CollabError(f"dt={dt!r} must be a number of seconds > 0")
            if not np.isfinite(dt) or dt <= 0:
                raise CollabError(f"dt={dt} must be finite and > 0")
            object.__setattr__(self, "dt", float(dt))

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_agents(self) -> int:
        return int(self.positions.shape[1])


def _real_array(values: Any, name: str) -> np.ndarray:
    """``values`` as float64, refusing text, bools, complex numbers, objects and ragged lists."""
    try:
        arr = np.asarray(values)
    except (TypeError, ValueError) as exc:  # ragged nested lists
        raise CollabError(f"{name} is not a rectangular array of numbers ({exc})") from None
    if arr.dtype.kind not in "iuf":
        raise CollabError(
            f"{name} has dtype {arr.dtype} ({_KINDS.get(arr.dtype.kind, 'not numbers')}); it "
            "must hold real numbers"
        )
    return arr.astype(np.float64, copy=False)


def _check_values(arr: np.ndarray, name: str) -> None:
    """Every value finite and within :data:`MAX_ABS`; the message names the first bad one."""
    bad = ~(np.abs(arr) <= MAX_ABS)
    if bad.any():
        where = tuple(int(v) for v in np.argwhere(bad)[0])
        value = arr[where]
        index = ", ".join(map(str, where))
        if not np.isfinite(value):
            raise CollabError(
                f"{name}[{index}] = {value} is not finite; fill or drop that frame (every agent "
                "needs a number at every frame)"
            )
        raise CollabError(
            f"{name}[{index}] = {value:g} is beyond +-{MAX_ABS:g}; rescale to the simulation's "
            "units"
        )


def _label_array(values: Any) -> np.ndarray:
    """Labels as a flat array of integers or text; floats must be whole numbers."""
    try:
        lab = np.asarray(values).ravel()
    except (TypeError, ValueError) as exc:
        raise CollabError(f"labels is not a flat list of coalition labels ({exc})") from None
    kind = lab.dtype.kind
    if kind == "O" and all(isinstance(v, str) for v in lab):
        return lab.astype(str)
    if kind == "f":
        whole = np.isfinite(lab) & (np.abs(lab) < 2**53)
        whole[whole] &= lab[whole] == np.round(lab[whole])
        if not whole.all():
            raise CollabError(
                f"labels[{int(np.argmin(whole))}] = {lab[np.argmin(whole)]} is not a whole "
                "number; labels are coalition indices 0, 1, 2, ... or names"
            )
        return lab.astype(np.int64)
    if kind not in "iuUS":
        raise CollabError(
            f"labels has dtype {lab.dtype} ({_KINDS.get(kind, 'not labels')}); labels are "
            "coalition indices 0, 1, 2, ... or names"
        )
    return lab


def load_trajectory(path: str | Path, *, dt: float | None = None) -> Trajectory:
    """Read a trajectory from ``.npz`` or ``.csv``; errors name the file and what is wrong.

    Sizes, shapes and dtypes are checked before the data is read: a file that declares more
    than :data:`MAX_AGENTS` agents or :data:`MAX_VALUES` numbers is refused without reading it.
    Every value must be finite and within :data:`MAX_ABS`.

    Parameters
    ----------
    path : path to ``.npz`` (``positions [T, n, d]``...) or ``.csv`` (``t, agent, x, y[, z]``)
    dt : float, optional
        Overrides the file's time step (npz ``dt``; CSV: the spacing of ``t``).
    """
    p = Path(path)
    if not p.is_file():
        what = "is not a file" if p.exists() else "does not exist"
        raise CollabError(f"trajectory file {p} {what}")
    suffix = p.suffix.lower()
    if suffix not in (".npz", ".csv"):
        raise CollabError(f"{p}: unknown trajectory format {suffix!r}; use .npz or .csv")
    try:
        tr = _load_npz(p, dt) if suffix == ".npz" else _load_csv(p, dt)
        for name in ("positions", "velocities", "accelerations"):
            if getattr(tr, name) is not None:
                _check_values(getattr(tr, name), name)
    except CollabError as exc:
        raise CollabError(f"{p}: {exc}") from exc
    return tr


_NPZ_KEYS = ("positions", "velocities", "accelerations", "labels", "dt")
_NPZ_FIX = "write it with save_trajectory or np.savez(path, positions=array)"


def _load_npz(p: Path, dt: float | None) -> Trajectory:
    with open(p, "rb") as f:
        head = f.read(6)
    if not head:
        raise CollabError(f"the file is empty (0 bytes); {_NPZ_FIX}")
    if head == b"\x93NUMPY":
        raise CollabError(f"holds a single .npy array, not an .npz archive; {_NPZ_FIX}")
    headers = _npz_headers(p)
    _check_npz_headers(headers)
    try:
        with np.load(p, allow_pickle=False) as data:
            get = {k: data[k] for k in _NPZ_KEYS if k in headers}
    except Exception as exc:  # numpy and zipfile raise several types for damaged data
        raise CollabError(f"not a readable .npz archive ({exc}); {_NPZ_FIX}") from exc
    file_dt = float(get["dt"].reshape(())) if "dt" in get else None
    return Trajectory(
        get["positions"],
        get.get("velocities"),
        get.get("accelerations"),
        dt if dt is not None else file_dt,
        get.get("labels"),
    )


def _npz_headers(p: Path) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Shape and dtype of each known array in the archive, read from the .npy headers only."""
    headers: dict[str, tuple[tuple[int, ...], np.dtype]] = {}
    try:
        with zipfile.ZipFile(p) as archive:
            names = archive.namelist()
            for key in _NPZ_KEYS:
                if key in names:
                    raise CollabError(f"{key!r} in the archive is not a .npy array; {_NPZ_FIX}")
                if f"{key}.npy" not in names:
                    continue
                with archive.open(f"{key}.npy") as f:
                    version = np.lib.format.read_magic(f)
                    if version == (1, 0):
                        shape, _, dtype = np.lib.format.read_array_header_1_0(f)
                    elif version == (2, 0):
                        shape, _, dtype = np.lib.format.read_array_header_2_0(f)
                    else:
                        raise CollabError(f"{key} is a .npy of format {version}; {_NPZ_FIX}")
                headers[key] = (tuple(int(n) for n in shape), dtype)
            if not headers and not names:
                raise CollabError(f"the archive holds no array; {_NPZ_FIX}")
            if "positions" not in headers:
                found = sorted(n.removesuffix(".npy") for n in names)
                raise CollabError(f"no 'positions' array; the archive holds {found}")
    except CollabError:
        raise
    except Exception as exc:  # zipfile, zlib and numpy raise several types for damaged data
        raise CollabError(f"not a readable .npz archive ({exc}); {_NPZ_FIX}") from exc
    return headers


def _check_npz_headers(headers: dict[str, tuple[tuple[int, ...], np.dtype]]) -> None:
    """Refuse wrong dtypes and shapes, and sizes beyond the limits, before reading any data."""
    for key, (shape, dtype) in headers.items():
        allowed = "iuUSf" if key == "labels" else "iuf"
        if dtype.kind not in allowed:
            what = _KINDS.get(dtype.kind, "not numbers")
            extra = ", which are pickles and never loaded" if dtype.kind == "O" else ""
            raise CollabError(
                f"{key} has dtype {dtype} ({what}{extra}); store {key} as "
                + ("integers or text" if key == "labels" else "real numbers")
            )
        if int(np.prod(shape, dtype=object)) > MAX_VALUES:
            raise CollabError(
                f"{key} has shape {shape}, more than the {MAX_VALUES:,} numbers a trajectory "
                "file may hold; split the episode into shorter files"
            )
    shape = headers["positions"][0]
    if len(shape) != 3 or shape[2] not in (2, 3) or shape[0] < 1 or shape[1] < 1:
        raise CollabError(f"positions must be {_SHAPE}, got shape {shape}")
    if shape[1] > MAX_AGENTS:
        raise CollabError(
            f"positions has shape {shape}: {shape[1]:,} agents, more than the {MAX_AGENTS:,} a "
            "trajectory file may hold; split the agents into groups"
        )
    for key in ("velocities", "accelerations"):
        if key in headers and headers[key][0] != shape:
            raise CollabError(f"{key} has shape {headers[key][0]} but positions has {shape}")
    if "labels" in headers and int(np.prod(headers["labels"][0])) != shape[1]:
        raise CollabError(
            f"labels has shape {headers['labels'][0]}, but the trajectory has {shape[1]} agents; "
            "give one label per agent"
        )
    if "dt" in headers and int(np.prod(headers["dt"][0])) != 1:
        raise CollabError(f"dt has shape {headers['dt'][0]}; it must be one number (seconds)")


def _load_csv(p: Path, dt: float | None) -> Trajectory:
    raw = p.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise CollabError(f"is not UTF-8 text ({exc}); save the CSV as UTF-8") from None
    if not text.strip():
        raise CollabError(
            "the file is empty; a trajectory CSV needs a header t,agent,x,y[,z] and one row per "
            "agent and frame"
        )
    try:
        with warnings.catch_warnings():
            # Rows longer than the header: an error, not an index column (pandas' default) nor
            # a warning and dropped values (index_col=False alone).
            warnings.simplefilter("error", pd.errors.ParserWarning)
            df = pd.read_csv(io.StringIO(text), index_col=False)
    except Exception as exc:  # pandas raises parser errors of several types
        raise CollabError(f"not a readable CSV file ({exc})") from exc
    missing = [c for c in ("t", "agent", "x", "y") if c not in df.columns]
    if missing:
        raise CollabError(
            f"missing column(s) {missing}; a trajectory CSV needs t, agent, x, y[, z], found "
            f"{list(df.columns)[:10]}"
        )
    if df.empty:
        raise CollabError("the CSV has a header but no rows; add one row per agent and frame")
    axes = ["x", "y", "z"] if "z" in df.columns else ["x", "y"]
    vel_cols = ["v" + a for a in axes]
    for col in ["t", *axes, *[c for c in vel_cols if c in df.columns]]:
        if pd.api.types.is_bool_dtype(df[col]):
            bad = np.ones(len(df), dtype=bool)
        else:
            values = pd.to_numeric(df[col], errors="coerce").to_numpy(dtype=np.float64)
            bad = ~np.isfinite(values)
        if bad.any():
            row = int(np.argmax(bad))
            value = df[col].iloc[row]
            shown = "an empty cell or NaN" if pd.isna(value) else repr(str(value)[:40])
            raise CollabError(
                f"column {col!r} must hold finite numbers; line {row + 2} has {shown}"
            )
    for col in ("agent", "label"):
        if col in df.columns and df[col].isna().any():
            row = int(np.argmax(df[col].isna().to_numpy())) + 2
            raise CollabError(f"column {col!r} is empty in line {row}; every row needs its {col}")
    if df.duplicated(["t", "agent"]).any():
        row = df[df.duplicated(["t", "agent"])].iloc[0]
        raise CollabError(f"agent {row['agent']} appears twice at t={row['t']}")
    times = np.sort(df["t"].unique())
    agents = sorted(df["agent"].unique(), key=lambda a: (str(type(a)), a))
    if len(agents) > MAX_AGENTS:
        raise CollabError(
            f"{len(agents):,} agents, more than the {MAX_AGENTS:,} a trajectory file may hold; "
            "split the agents into groups"
        )
    if len(df) != len(times) * len(agents):
        raise CollabError(
            f"{len(df)} rows for {len(times)} times x {len(agents)} agents; every agent needs a "
            "row at every t"
        )
    index = {a: i for i, a in enumerate(agents)}
    df = df.assign(_agent=df["agent"].map(index)).sort_values(["t", "_agent"], kind="stable")
    shape = (len(times), len(agents), len(axes))
    positions = df[axes].to_numpy(dtype=np.float64).reshape(shape)
    velocities = None
    if all(c in df.columns for c in vel_cols):
        velocities = df[vel_cols].to_numpy(dtype=np.float64).reshape(shape)
    labels = None
    if "label" in df.columns:
        per_agent = df.groupby("agent", sort=False)["label"].nunique()
        if (per_agent > 1).any():
            raise CollabError(f"agent {per_agent.idxmax()} has more than one label")
        labels = df.iloc[: len(agents)]["label"].to_numpy()
    if dt is None and len(times) > 1:
        steps = np.diff(times)
        if not np.allclose(steps, steps[0], rtol=1e-6):
            raise CollabError("column 't' is not evenly spaced; resample or pass dt")
        dt = float(steps[0])
    return Trajectory(positions, velocities, None, dt, labels)


def save_trajectory(path: str | Path, trajectory: Trajectory) -> Path:
    """Write a trajectory as ``.npz`` (readable by :func:`load_trajectory`)."""
    arrays: dict[str, Any] = {"positions": trajectory.positions}
    for name in ("velocities", "accelerations", "labels"):
        value = getattr(trajectory, name)
        if value is not None:
            arrays[name] = value
    if trajectory.dt is not None:
        arrays["dt"] = np.float64(trajectory.dt)
    p = Path(path)
    np.savez_compressed(p, **arrays)
    return p
