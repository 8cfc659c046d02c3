"""Before a sweep starts: what its runs will hold on disk, against the sweep folder's free space.

A run's disk use is its checkpoints: each holds the model and its optimiser, and for an
off-policy algorithm (QMIX, VDN, MADDPG, ISAC...) its whole replay buffer, preallocated to
``off_policy_memory_size`` frames (a QMIX checkpoint on discovery with a 300k-frame buffer is
about 550 MB). A checkpoint's size is measured from one that a run of the same task and
algorithm already wrote in the sweep folder, else estimated from the config
(:func:`checkpoint_estimate`); it is held as many times as the grid's ``keep_checkpoints`` keeps
(:func:`kept_checkpoints`).
"""

from __future__ import annotations

import math
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from collabmarl.runs import checkpoints, find_runs
from collabmarl.sweep.grid import GridSpec, RunSpec, expand
from collabmarl.sweep.status import RunFiles

__all__ = ["RunSpace", "checkpoint_estimate", "kept_checkpoints", "n_checkpoints", "space_warning"]

FLOAT_BYTES = 4
ADAM_COPIES = 3
"""A parameter, and Adam's two moments of it, are each in the checkpoint."""
BUFFER_MARGIN = 1.2
"""BenchMARL's replay buffer holds more than one step of the env (episode rewards, indices):
a QMIX smoke checkpoint on balance, 10k frames, is 9.1 MB where the env's steps make 8.0."""
LOG_BYTES = 1 << 20
"""A run's csv scalars, json and small files: well under 1 MiB for a short run."""


@dataclass(frozen=True)
class RunSpace:
    """What one run holds on disk."""

    checkpoint: int
    """Bytes of one checkpoint."""
    measured: bool
    """Whether :attr:`checkpoint` was measured on a checkpoint in the sweep folder."""
    peak: int
    """Checkpoints held at once while it trains."""
    kept: int
    """Checkpoints it keeps once it is done."""

    @property
    def peak_bytes(self) -> int:
        return self.peak * self.checkpoint + LOG_BYTES

    @property
    def kept_bytes(self) -> int:
        return self.kept * self.checkpoint + LOG_BYTES


def kept_checkpoints(
    keep: str | Sequence[int], n_checkpoints: int, keep_num: int | None
) -> tuple[int, int]:
    """``(peak, kept)``: checkpoints a run holds at once while it trains, and once done.

    ``n_checkpoints`` is how many the run writes; ``keep_num`` is BenchMARL's
    ``keep_checkpoints_num`` (the newest it keeps while training; None keeps all). With a list
    of frames a run deletes the others as it trains
    (:attr:`~collabmarl.experiment.collab.CollabExperiment.keep_frames`), so it holds the
    listed ones, its newest and the one being written.

    >>> kept_checkpoints("all", 10, 3), kept_checkpoints("final", 10, 3)
    ((3, 3), (3, 1))
    >>> kept_checkpoints("none", 1, 3), kept_checkpoints([400, 800], 10, None)
    ((1, 0), (4, 3))
    """
    peak = n_checkpoints if keep_num is None else min(keep_num, n_checkpoints)
    if keep == "all":
        return peak, peak
    if keep == "final":
        return peak, min(1, peak)
    if keep == "none":
        return peak, 0
    return min(len(keep) + 2, peak), min(len(keep) + 1, peak)


def n_checkpoints(max_frames: int, interval: int, at_end: bool) -> int:
    """Checkpoints a run writes: one every ``interval`` frames (0: none), plus the final one
    (``checkpoint_at_end``) when the last interval does not end on it.

    >>> n_checkpoints(1000, 200, True), n_checkpoints(1000, 300, True), n_checkpoints(600, 0, True)
    (5, 4, 1)
    """
    every = max_frames // interval if interval > 0 else 0
    return every + int(at_end and (interval <= 0 or max_frames % interval != 0))


def checkpoint_estimate(
    frame_bytes: int,
    obs: int,
    actions: int,
    *,
    groups: int,
    memory_frames: int,
    num_cells: Sequence[int],
) -> int:
    r"""Bytes of a checkpoint estimated from the config: the replay buffer (``memory_frames``
    frames of ``frame_bytes``, times :data:`BUFFER_MARGIN`; 0 for on-policy) plus a policy and a
    critic MLP of ``num_cells`` per group, each parameter with its two Adam moments, in float32.

    .. math:: B = 1.2 M f + 2 \cdot 3 \cdot 4 \cdot g \cdot P(\text{obs}, \text{cells}, \text{act})

    >>> checkpoint_estimate(100, 10, 2, groups=1, memory_frames=1000, num_cells=[4])
    121536
    """
    sizes = [obs, *num_cells, 2 * actions]
    params = sum(a * b + b for a, b in zip(sizes, sizes[1:], strict=False))
    buffer = math.ceil(memory_frames * frame_bytes * BUFFER_MARGIN)
    return buffer + 2 * ADAM_COPIES * FLOAT_BYTES * groups * params


def space_warning(sweep_dir: str | Path, grid: GridSpec, todo: Sequence[RunSpec]) -> str | None:
    """A warning when the free space of ``sweep_dir`` cannot hold what the runs of ``todo``
    will write: the checkpoints each keeps once done, plus the most that one run holds at once
    while it trains; None when it fits. A run whose task cannot be built is left out (it fails
    on its own, and is recorded so).
    """
    if not todo:
        return None
    sweep_dir = Path(sweep_dir)
    spaces = _spaces(sweep_dir, grid, todo)
    if not spaces:
        return None
    kept = sum(s.kept_bytes for s in spaces.values())
    extra = max(s.peak_bytes - s.kept_bytes for s in spaces.values())
    need = kept + extra
    free = shutil.disk_usage(sweep_dir).free
    if need <= free:
        return None
    big_id, big = max(spaces.items(), key=lambda item: item[1].checkpoint)
    how = "measured on a checkpoint in the sweep folder" if big.measured else "estimated"
    return (
        f"sweep folder {sweep_dir} has {_size(free)} free, but the {len(todo)} run(s) still to "
        f"run need about {_size(need)}: the largest checkpoint, of {big_id}, is about "
        f"{_size(big.checkpoint)} ({how}; an off-policy checkpoint holds its replay buffer), "
        f"kept {big.kept} time(s) (keep_checkpoints: {_keep_text(grid)}) and held up to "
        f"{big.peak} time(s) while it trains. Free space, or set keep_checkpoints to final or "
        "none in the grid; a run that fills the disk stops and resumes when rerun."
    )


def _spaces(sweep_dir: Path, grid: GridSpec, runs: Sequence[RunSpec]) -> dict[str, RunSpace]:
    measured = _measured(sweep_dir, expand(grid))
    keep = grid.kept_frames or str(grid.keep_checkpoints)
    cache: dict[tuple[str, ...], tuple[int, int, int | None, int] | None] = {}
    out = {}
    for run in runs:
        key = tuple(o for o in run.overrides if not o.startswith("seed=")) + run.execution
        if key not in cache:
            try:
                cache[key] = _from_config([*run.overrides, *run.execution])
            except Exception:  # the run fails on its own, recorded as failed; not the estimate's
                cache[key] = None
        probed = cache[key]
        if probed is None:
            continue
        estimate, count, keep_num, _ = probed
        found = measured.get((run.task, run.variant))
        peak, kept = kept_checkpoints(keep, count, keep_num)
        checkpoint = found if found is not None else estimate
        out[run.run_id] = RunSpace(checkpoint, found is not None, peak, kept)
    return out


def _measured(sweep_dir: Path, runs: Sequence[RunSpec]) -> dict[tuple[str, str], int]:
    """The checkpoint size per (task, algorithm name) of ``runs``, measured on the largest
    checkpoint of the first of them that has one in the sweep folder.

    The runs of one task and algorithm name share their config but for the seed, so their
    checkpoints are of one size: one run is measured per pair, by listing its own folder. (A
    walk of the whole sweep folder, reading each run's marl-eval json for its names, took
    21 ms of CPU per 100 runs, about 2 s at 10,000: ``benchmarks/sweep_scale.py``.)
    """
    found: dict[tuple[str, str], int] = {}
    for run in runs:
        key = (run.task, run.variant)
        if key in found:
            continue
        folder = RunFiles.of(sweep_dir, run.run_id).folder
        files = (
            [p for bench in find_runs(folder) for p in checkpoints(bench)]
            if folder.is_dir()
            else []
        )
        if files:
            found[key] = max(p.stat().st_size for p in files)
    return found


def _from_config(overrides: list[str]) -> tuple[int, int, int | None, int]:
    """``(checkpoint bytes, checkpoints written, keep_checkpoints_num, max frames)`` of a run,
    from its composed config and a one-env probe of its task (for the sizes of a frame)."""
    from benchmarl.hydra_config import (
        load_algorithm_config_from_hydra,
        load_experiment_config_from_hydra,
    )
    from omegaconf import OmegaConf

    from collabmarl.experiment.build import coalition_config, compose_config
    from collabmarl.experiment.task import make_task, task_env

    spec = compose_config(overrides)
    cfg = spec.cfg
    experiment = load_experiment_config_from_hydra(cfg.experiment)
    algorithm = load_algorithm_config_from_hydra(cfg.algorithm)
    on_policy = algorithm.on_policy()
    max_frames = int(experiment.get_max_n_frames(on_policy))
    count = n_checkpoints(max_frames, experiment.checkpoint_interval, experiment.checkpoint_at_end)
    task_cfg = OmegaConf.to_container(cfg.task, resolve=True)
    assert isinstance(task_cfg, dict)
    task = make_task(
        spec.task_name, {str(k): v for k, v in task_cfg.items()}, coalition_config(cfg)
    )
    env = task_env(task, 1, continuous_actions=algorithm.supports_continuous_actions(),
                   seed=0, device="cpu")  # fmt: skip
    try:
        frame = env.fake_tensordict()
        frame_bytes = int(frame.bytes())
        obs, actions, groups = _sizes(env)
    finally:
        env.close()
    cells = _num_cells(cfg.model)
    estimate = checkpoint_estimate(
        frame_bytes, obs, actions, groups=groups,
        memory_frames=0 if on_policy else int(experiment.off_policy_memory_size),
        num_cells=cells,
    )  # fmt: skip
    return estimate, count, experiment.keep_checkpoints_num, max_frames


def _sizes(env: Any) -> tuple[int, int, int]:
    """Largest observation and action width of one agent, over the env's groups, and the
    number of groups (each has its own policy and critic)."""
    obs = max((math.prod(s.shape[-1:]) for s in env.full_observation_spec.values(True, True)),
              default=1)  # fmt: skip
    actions = max((math.prod(s.shape[-1:]) for s in env.full_action_spec.values(True, True)),
                  default=1)  # fmt: skip
    groups = max(1, len([k for k in env.full_action_spec if isinstance(k, str)]))
    return obs, actions, groups


def _num_cells(model: Any) -> list[int]:
    """The hidden widths of an MLP model config (or of each layer of a sequence), else
    BenchMARL's default [256, 256]."""
    cells = model.get("num_cells") if hasattr(model, "get") else None
    if cells is None and hasattr(model, "get") and model.get("layers"):
        cells = [c for layer in model["layers"].values() for c in (layer.get("num_cells") or [])]
    return [int(c) for c in cells] if cells else [256, 256]


def _keep_text(grid: GridSpec) -> str:
    keep = grid.keep_checkpoints
    return ", ".join(map(str, keep)) if isinstance(keep, list) else str(keep)


def _size(n: int) -> str:
    """``n`` bytes, readable.

    >>> _size(550_000_000), _size(2_048)
    ('550.0 MB', '2.0 kB')
    """
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n} B"
