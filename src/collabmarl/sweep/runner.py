"""Drive a sweep: expand the grid, skip what is done, send the rest to an executor, record.

Rerunning :func:`run_sweep` on the same folder skips done runs and resumes the others from
their newest checkpoints. The status file is rewritten at every change and every second while
runs are running (less often where that would take over a tenth of a core:
:func:`refresh_wait`), so ``collab benchmark status`` shows the sweep from another terminal.
"""

from __future__ import annotations

import contextlib
import sys
import threading
import time
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

import yaml

from collabmarl.atomic import DiskFull, atomic_write_text, remove_dead_temporaries
from collabmarl.errors import CollabError
from collabmarl.sweep.executors import Executor
from collabmarl.sweep.grid import GridSpec, RunSpec, expand
from collabmarl.sweep.space import space_warning
from collabmarl.sweep.status import GRID_FILE, STATUS_FILE, DriverLock, RunFiles, SweepStatus
from collabmarl.sweep.worker import Job, scored_without_checkpoint

__all__ = ["run_sweep", "frame_budgets", "select_runs"]


def run_sweep(
    grid: GridSpec,
    sweep_dir: str | Path,
    executor: Executor,
    *,
    retry_failed: bool = True,
    progress: bool = True,
    stream: IO[str] | None = None,
    refresh_s: float = 1.0,
    trust_run: bool = False,
) -> SweepStatus:
    """Run every run of ``grid`` that is not done yet into ``sweep_dir``; return the status.

    Args:
        grid: the grid.
        sweep_dir: the sweep folder; created if needed, and reused as is by later sittings.
        executor: where the runs run, already entered (``with executor: ...``).
        retry_failed: also run again the runs that failed in an earlier sitting (they resume
            from their checkpoints); False leaves them failed. A failed run that holds scores
            but no checkpoint is left failed either way, with a warning: a fresh start would
            delete it.
        progress: show a live display of runs and frames on ``stream`` (stderr).
        refresh_s: seconds between refreshes of the display and of the status file.
        trust_run: resume runs whose stored config selects code the package does not ship
            (``--trust-run``); by default every run to resume is checked first, since a sweep
            folder may have been copied from anyone.

    Raises:
        CollabError: if a run's config does not compose (a wrong algorithm, task or override)
            or cannot be scheduled, if a run to resume has a stored config that selects code
            the package does not ship, or if another live driver holds ``sweep_dir`` (see
            :class:`~collabmarl.sweep.status.DriverLock`); nothing runs then.
    """
    sweep_dir = Path(sweep_dir).resolve()
    runs = expand(grid)
    executor.check(runs, sweep_dir)
    budgets = frame_budgets(runs)
    beyond = [(r.run_id, f) for r in runs for f in grid.kept_frames if f > budgets[r.run_id]]
    if beyond:
        run_id, frames = beyond[0]
        raise CollabError(
            f"grid keep_checkpoints lists {frames} frames, past run {run_id}'s budget of "
            f"{budgets[run_id]}; list only frames that every run reaches."
        )
    sweep_dir.mkdir(parents=True, exist_ok=True)
    driver = DriverLock(sweep_dir).acquire()  # a second live driver is refused here
    try:
        if driver.stale is not None:
            print(
                f"note: {driver.path} names driver {driver.stale.describe()}, which is "
                "gone; its lock was free, taking over.",
                file=stream or sys.stderr,
            )
        return _sitting(
            grid, sweep_dir, runs, budgets, executor, driver,
            retry_failed=retry_failed, progress=progress, stream=stream, refresh_s=refresh_s,
            trust_run=trust_run,
        )  # fmt: skip
    finally:
        driver.release()


def _sitting(
    grid: GridSpec,
    sweep_dir: Path,
    runs: list[RunSpec],
    budgets: dict[str, int],
    executor: Executor,
    driver: DriverLock,
    *,
    retry_failed: bool,
    progress: bool,
    stream: IO[str] | None,
    refresh_s: float,
    trust_run: bool,
) -> SweepStatus:
    """One sitting of the sweep, by the driver that holds the folder's lock."""
    session = uuid.uuid4().hex[:12]
    # What a driver killed while it wrote the status or the grid left: only drivers write them.
    remove_dead_temporaries(sweep_dir, only=(STATUS_FILE, GRID_FILE))
    status = SweepStatus.load(sweep_dir)
    status.add(runs)
    ids = [r.run_id for r in runs]
    status.sync(ids)
    for run in runs:
        status.runs[run.run_id].max_frames = budgets[run.run_id]
    todo = _keep_scored(sweep_dir, select_runs(runs, status, retry_failed=retry_failed), stream)
    _check_stored_configs(sweep_dir, todo, trust_run=trust_run)  # before anything is written
    warning = space_warning(sweep_dir, grid, todo)
    if warning is not None:
        print(f"warning: {warning}", file=stream or sys.stderr)
    grid_text = yaml.safe_dump(grid.to_dict(), sort_keys=False)
    atomic_write_text(sweep_dir / GRID_FILE, grid_text, "the grid")
    status.save()

    def live() -> set[str]:
        """The sittings whose attempts are running: this one and those the executor adopted."""
        return {session, *executor.adopted_sessions()}

    lock = threading.Lock()
    display = _Display(status, ids, stream or sys.stderr, enabled=progress)
    stop = threading.Event()
    full: list[DiskFull] = []  # what stopped the sitting: a full disk, seen by either thread

    def refresh() -> None:
        wait = refresh_s
        while not stop.wait(wait):
            started = time.perf_counter()
            with lock:
                status.sync([r.run_id for r in todo], sessions=live())
                try:
                    status.save()
                except DiskFull as err:
                    full.append(err)
                    return
                display.update()
            driver.beat()
            wait = refresh_wait(refresh_s, time.perf_counter() - started)

    ticker = threading.Thread(target=refresh, name="sweep-status", daemon=True)
    ticker.start()
    job = Job(
        sweep_dir=str(sweep_dir), session=session,
        evaluate_episodes=grid.evaluate_episodes,
        keep_checkpoints=grid.kept_frames or str(grid.keep_checkpoints),
        trust_run=trust_run,
    )  # fmt: skip
    try:
        for run, result in executor.run(todo, job):
            with lock:
                files = RunFiles.of(sweep_dir, run.run_id)
                if "start" not in result:  # the worker died without its own record
                    attempts = files.read_attempts()
                    start = attempts[-1]["start"] if attempts else time.time()
                    files.write_result({**result, "start": start})
                status.sync([run.run_id], sessions=live())
                if result.get("disk_full"):
                    full.append(DiskFull(f"run {run.run_id} stopped, resumable: {result['error']}"))
                with contextlib.suppress(DiskFull):
                    status.save()  # the per-run files hold it all; the next sync rebuilds it
                display.update()
            if full:
                break
    finally:
        stop.set()
        ticker.join()
        with lock:
            status.sync(ids)  # a run cut off by Ctrl-C goes back to pending
            try:
                status.save()
            except DiskFull as err:
                full.append(err)
            display.close()
    if full:
        raise DiskFull(
            f"{full[0]} The sweep stopped; every run not done is pending in its folder's "
            "files, and rerunning the sweep resumes each from its last whole checkpoint."
        )
    return status


REFRESH_SHARE = 0.1
"""The most of a core the driver's refresh of the status may take: after a refresh of ``t``
seconds it waits ``t / REFRESH_SHARE - t`` at least (a sweep of 10,000 runs takes about a second
to refresh)."""
REFRESH_MAX_S = 20.0
"""The longest wait between refreshes, well inside :data:`~collabmarl.sweep.status.
HEARTBEAT_STALE_S`, as each refresh renews the driver's heartbeat."""


def refresh_wait(refresh_s: float, took: float) -> float:
    """Seconds until the next refresh of the status, after one that took ``took`` seconds:
    ``refresh_s``, or longer when refreshing would otherwise take more than
    :data:`REFRESH_SHARE` of a core, but never more than :data:`REFRESH_MAX_S`.

    >>> refresh_wait(1.0, 0.01), refresh_wait(1.0, 0.5), refresh_wait(1.0, 5.0)
    (1.0, 4.5, 20.0)
    """
    return min(REFRESH_MAX_S, max(refresh_s, took / REFRESH_SHARE - took))


def _check_stored_configs(sweep_dir: Path, todo: Sequence[RunSpec], *, trust_run: bool) -> None:
    """Refuse the sitting before anything runs if a run to resume has a stored config that
    selects code the package does not ship
    (:func:`~collabmarl.experiment.build.check_run_config`)."""
    from collabmarl.experiment.build import check_run_config
    from collabmarl.runs import RUN_CONFIG

    for run in todo:
        for config in sorted(RunFiles.of(sweep_dir, run.run_id).folder.glob(f"*/{RUN_CONFIG}")):
            check_run_config(config.parent, trust_run=trust_run)


def _keep_scored(sweep_dir: Path, todo: list[RunSpec], stream: IO[str] | None) -> list[RunSpec]:
    """``todo`` without the runs that hold scores but no checkpoint to resume from
    (:func:`~collabmarl.sweep.worker.scored_without_checkpoint`), with a warning naming them:
    running one again would delete what it has."""
    kept = [
        r.run_id
        for r in todo
        if scored_without_checkpoint(RunFiles.of(sweep_dir, r.run_id).folder) is not None
    ]
    if kept:
        print(
            f"warning: {len(kept)} run(s) to run again are left as they are ({', '.join(kept)}): "
            "each holds scores but no checkpoint to resume from, and a fresh start would delete "
            "it. Move a run's folder aside to train it again from the start.",
            file=stream or sys.stderr,
        )
    return [r for r in todo if r.run_id not in kept]


def select_runs(
    runs: Sequence[RunSpec], status: SweepStatus, *, retry_failed: bool = True
) -> list[RunSpec]:
    """The runs still to run: not done, and not failed unless ``retry_failed``."""
    skip = {"done"} if retry_failed else {"done", "failed"}
    return [r for r in runs if status.runs[r.run_id].state not in skip]


def frame_budgets(runs: Sequence[RunSpec]) -> dict[str, int]:
    """Each run's frame budget, composing its config; a config that does not compose is an
    error here, before anything runs."""
    from benchmarl.hydra_config import (
        load_algorithm_config_from_hydra,
        load_experiment_config_from_hydra,
    )

    from collabmarl.experiment.build import compose_config

    cache: dict[tuple[str, ...], int] = {}
    budgets = {}
    for run in runs:
        # The budget does not depend on the seed or the coalition: compose once per rest.
        key = tuple(o for o in run.overrides if not o.startswith(("seed=", "coalition")))
        key += run.execution
        if key not in cache:
            cfg = compose_config([*run.overrides, *run.execution]).cfg
            experiment = load_experiment_config_from_hydra(cfg.experiment)
            on_policy = load_algorithm_config_from_hydra(cfg.algorithm).on_policy()
            try:
                experiment.validate(on_policy)
            except ValueError as err:
                raise CollabError(f"run {run.run_id}: {err}") from err
            cache[key] = int(experiment.get_max_n_frames(on_policy))
        budgets[run.run_id] = cache[key]
    return budgets


class _Display:
    """One tqdm bar over the sweep's frames, with the runs per state beside it."""

    def __init__(self, status: SweepStatus, ids: list[str], stream: IO[str], *, enabled: bool):
        self.status = status
        self.ids = ids
        self.bar: Any = None
        if enabled:
            from tqdm import tqdm

            done, total = self._frames()
            self.bar = tqdm(
                total=total, initial=done, unit="frame", unit_scale=True, file=stream,
                desc="sweep", dynamic_ncols=True, mininterval=0.5,
            )  # fmt: skip
            self.update()

    def _frames(self) -> tuple[int, int]:
        return self.status.frames(self.ids)

    def update(self) -> None:
        if self.bar is None:
            return
        done, _ = self._frames()
        counts = self.status.counts(self.ids)
        if done < self.bar.n:  # a run restarted behind its last progress: rate counts gains
            self.bar.initial -= self.bar.n - done
        self.bar.n = done
        self.bar.set_postfix_str(
            f"runs {counts['done']}/{len(self.ids)} done, {counts['running']} running, "
            f"{counts['pending']} pending, {counts['failed']} failed",
            refresh=False,
        )
        self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.update()
            self.bar.close()
