"""Runs as plain Ray tasks, on a local Ray instance started for the sweep or on a cluster.

Hygiene of the local instance (:class:`RaySession`):

- no dashboard (``include_dashboard=False``) and usage stats off (``RAY_USAGE_STATS_ENABLED=0``,
  set before ``ray.init``);
- Ray's temp, socket and log folders under a short fresh folder ``/tmp/collab-ray-XXXXXXXX``
  (Unix socket paths must stay under 108 characters, so not under the sweep folder), removed at
  shutdown; folders left by a driver that was killed are removed by the next session;
- a 100 MiB object store (Ray's minimum is 75 MiB); results are small dicts;
- every port on 127.0.0.1 only (:data:`LOOPBACK_SWITCH`), never the machine's network address;
- ``ray.shutdown()`` on exit, on Ctrl-C and on SIGTERM;
- workers at the driver's priority (``RAY_worker_niceness=0``): Ray's default of nice 15 makes
  runs lose every core to any other process, which on a shared machine starves the sweep and
  makes it incomparable with the sequential executor;
- token authentication stays on (Ray 2.6x's default, ``RAY_AUTH_MODE=token``), but a bare
  ``ray.init()`` would write a token to ``~/.ray/auth_token``. The session passes a fresh
  random token through ``RAY_AUTH_TOKEN`` instead, which Ray reads before any file, so nothing
  is written under ``$HOME``; the variable is removed again at shutdown. A token the user set
  (``RAY_AUTH_TOKEN``, ``RAY_AUTH_TOKEN_PATH``) or ``RAY_AUTH_MODE=disabled`` is respected.

Joining a cluster (``address=`` or ``RAY_ADDRESS``) changes nothing on the cluster; its token
comes from wherever Ray looks for it (``~/.ray/auth_token``, ``RAY_AUTH_TOKEN(_PATH)``).
"""

from __future__ import annotations

import contextlib
import logging
import os
import secrets
import shutil
import signal
import socket
import tempfile
import time
import traceback
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import FrameType, TracebackType
from typing import Any

from collabmarl.errors import CollabError
from collabmarl.sweep.executors import Executor, crash_result
from collabmarl.sweep.grid import RunSpec
from collabmarl.sweep.status import RunFiles
from collabmarl.sweep.worker import Job, execute_run, is_locked

__all__ = [
    "RaySession",
    "RayExecutor",
    "EnvPatch",
    "fresh_temp_dir",
    "token_auth",
    "token_env",
    "LOOPBACK",
    "LOOPBACK_SWITCH",
    "OBJECT_STORE_BYTES",
    "TEMP_PREFIX",
]

OBJECT_STORE_BYTES = 100 * 1024 * 1024
LOOPBACK = "127.0.0.1"
LOOPBACK_SWITCH = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
"""On Linux, Ray binds the machine's network address and rewrites ``127.0.0.1`` into it; with
its multi-node switch off (``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``, as on macOS and Windows) it
keeps ``127.0.0.1``. Every instance this package starts itself listens on loopback only."""
TEMP_PREFIX = "collab-ray-"
_TOKEN = secrets.token_hex(32)  # one per driver process: Ray's C++ loader caches the token


class EnvPatch:
    """Environment variables set for a while, then put back as they were."""

    def __init__(self) -> None:
        self._saved: dict[str, str | None] = {}

    def set(self, key: str, value: str) -> None:
        self._saved.setdefault(key, os.environ.get(key))
        os.environ[key] = value

    def restore(self) -> None:
        for key, value in self._saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        self._saved.clear()


class RaySession:
    """A Ray connection for one sweep: a fresh local instance, or a join of a running cluster.

    Args:
        address: a cluster to join (``auto``, ``HOST:PORT`` or ``ray://...``); None reads
            ``RAY_ADDRESS`` and, when that is unset too, starts a local instance.
        num_cpus: CPUs of the local instance; None lets Ray count them.
        num_gpus: GPUs of the local instance; None lets Ray detect them.
        temp_root: where the local instance's short temp folder goes.
        worker_niceness: nice value of the local instance's workers (Ray's default is 15).
    """

    def __init__(
        self,
        address: str | None = None,
        *,
        num_cpus: int | None = None,
        num_gpus: int | None = None,
        temp_root: str = "/tmp",
        worker_niceness: int = 0,
    ):
        self.address = address or os.environ.get("RAY_ADDRESS") or None
        self.num_cpus = num_cpus
        self.num_gpus = num_gpus
        self.temp_root = temp_root
        self.worker_niceness = worker_niceness
        self.temp_dir: Path | None = None
        self.owned = False
        self._env = EnvPatch()

    @property
    def local(self) -> bool:
        """Whether this session started (and will stop) its own Ray instance."""
        return self.address is None

    def start(self) -> RaySession:
        import ray

        if ray.is_initialized():  # an instance this process already holds: use it, leave it
            return self
        self._env.set("RAY_USAGE_STATS_ENABLED", "0")
        if self.address is not None:
            try:
                ray.init(address=self.address, log_to_driver=False, logging_level=logging.WARNING)
            except BaseException:
                self._stop_half_started()
                raise
            self.owned = True
            return self
        if self.num_cpus is not None and self.num_cpus < 1:
            raise CollabError(f"--num-cpus={self.num_cpus} must be at least 1.")
        self.temp_dir = fresh_temp_dir(self.temp_root)
        for key, value in token_env().items():
            self._env.set(key, value)
        self._env.set("RAY_worker_niceness", str(self.worker_niceness))
        self._env.set(LOOPBACK_SWITCH, "0")  # for the processes Ray starts
        import ray._private.ray_constants as constants

        switch, constants.ENABLE_RAY_CLUSTER = constants.ENABLE_RAY_CLUSTER, False
        try:
            ray.init(
                num_cpus=self.num_cpus,
                num_gpus=self.num_gpus,
                include_dashboard=False,
                object_store_memory=OBJECT_STORE_BYTES,
                log_to_driver=False,
                logging_level=logging.WARNING,
                _temp_dir=str(self.temp_dir),
                _node_ip_address=LOOPBACK,
            )
        except BaseException:
            self._stop_half_started()
            raise
        finally:
            constants.ENABLE_RAY_CLUSTER = switch
        self.owned = True
        return self

    def shutdown(self) -> None:
        """Stop what :meth:`start` started; a no-op for an instance it found running."""
        import ray

        if self.owned:
            ray.shutdown()
            self.owned = False
        self._cleanup()

    def _stop_half_started(self) -> None:
        """After ``ray.init`` raised (a SIGTERM met Ray's own handler, a node that did not
        come up): stop what it had started, whatever that was."""
        import ray

        with contextlib.suppress(Exception):
            ray.shutdown()
        self._cleanup()

    def _cleanup(self) -> None:
        if self.temp_dir is not None:
            shutil.rmtree(self.temp_dir, ignore_errors=True)
            self.temp_dir = None
        self._env.restore()

    def __enter__(self) -> RaySession:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.shutdown()


class RayExecutor(Executor):
    """Each run is one ``ray.remote`` task asking for the run's ``num_cpus`` and ``num_gpus``.

    A task whose worker process or node dies is retried up to ``max_retries`` times by Ray, on
    any node that fits; the retry resumes from the run's newest checkpoint (see
    :func:`~collabmarl.sweep.worker.execute_run`; node loss: ``tests/sweep/test_cluster.py``).
    An exception inside a run is not retried: the run is recorded as failed.
    """

    name = "ray"

    def __init__(
        self,
        session: RaySession | None = None,
        *,
        max_retries: int = 3,
        poll_s: float = 1.0,
        grace_s: float = 300.0,
    ):
        if max_retries < 0:
            raise CollabError(f"--max-retries={max_retries} must be >= 0.")
        self.session = session if session is not None else RaySession()
        self.max_retries = max_retries
        self.poll_s = poll_s
        self.grace_s = grace_s
        """After a SIGTERM, how long runs in progress get to checkpoint their iteration."""
        self._pending: dict[Any, RunSpec] = {}
        self._job: Job | None = None
        self._previous_sigterm: Any = None

    def __enter__(self) -> RayExecutor:
        before = signal.getsignal(signal.SIGTERM)
        try:
            self.session.start()  # ray.init installs a SIGTERM handler that exits with 15
            if before is signal.SIG_DFL:
                try:
                    self._previous_sigterm = signal.signal(signal.SIGTERM, self._on_sigterm)
                except ValueError:  # not the main thread: leave signals alone
                    self._previous_sigterm = None
        except SystemExit as stop:
            if stop.code != signal.SIGTERM or before is not signal.SIG_DFL:
                raise
            # A SIGTERM while Ray started met Ray's handler, which exits without a word: stop
            # as after any SIGTERM (exit 143, rerun to resume), with no run started yet.
            self.session.shutdown()
            with contextlib.suppress(ValueError):
                signal.signal(signal.SIGTERM, before)
            self.terminated = True
            raise KeyboardInterrupt(f"signal {signal.SIGTERM}") from None
        return self

    def check(self, runs: Sequence[RunSpec], sweep_dir: Path) -> None:
        import ray

        if not self.session.local:
            return  # a cluster may autoscale; Ray queues what does not fit yet
        resources = ray.cluster_resources()
        for run in runs:
            for key, asked in (("CPU", run.num_cpus), ("GPU", run.num_gpus)):
                if asked > resources.get(key, 0.0):
                    raise CollabError(
                        f"run {run.run_id} asks for {asked:g} {key}s but the local Ray "
                        f"instance has {resources.get(key, 0.0):g}; lower the grid's "
                        f"num_{key.lower()}s or use --num-cpus/--address."
                    )

    def run(self, runs: Sequence[RunSpec], job: Job) -> Iterator[tuple[RunSpec, dict[str, Any]]]:
        import ray

        task = ray.remote(execute_run)
        self._job = job
        refs = {}
        for run in runs:
            options: dict[str, Any] = {
                "num_cpus": run.num_cpus,
                "max_retries": self.max_retries,
                "retry_exceptions": False,
                "name": run.run_id,
            }
            if run.num_gpus:
                options["num_gpus"] = run.num_gpus
            refs[task.options(**options).remote(run, job)] = run
        self._pending = dict(refs)
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1, timeout=self.poll_s)
            for ref in ready:
                run = refs.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception:
                    result = _own_record(run, job) or crash_result(traceback.format_exc())
                yield run, result
            self._pending = dict(refs)

    def close(self) -> None:
        import ray

        if self._pending and ray.is_initialized():
            if self.terminated:
                self._checkpoint_running()
            for ref in self._pending:
                ray.cancel(ref, force=True)
            self._pending = {}
        if self._previous_sigterm is not None:
            signal.signal(signal.SIGTERM, self._previous_sigterm)
            self._previous_sigterm = None
        self.session.shutdown()

    def _on_sigterm(self, signum: int, frame: FrameType | None) -> None:
        self.terminated = True  # close() then lets the runs in progress checkpoint
        raise KeyboardInterrupt(f"signal {signum}")

    def _checkpoint_running(self) -> None:
        """Pass the driver's SIGTERM on to the runs in progress on this host, and wait (at most
        ``grace_s``) until each has checkpointed its iteration and let go of its lock. Runs on
        other nodes get their SIGTERM from their own node's scheduler, or lose what their last
        checkpoint does not hold."""
        assert self._job is not None
        host, waiting = socket.gethostname(), []
        for run in self._pending.values():
            files = RunFiles.of(self._job.sweep_dir, run.run_id)
            attempts = files.read_attempts()
            if not attempts or attempts[-1].get("session") != self._job.session:
                continue  # not started in this sitting
            if attempts[-1].get("host") != host:
                continue
            try:
                os.kill(int(attempts[-1]["pid"]), signal.SIGTERM)
            except ProcessLookupError:
                continue
            waiting.append(files.lock)
        deadline = time.monotonic() + self.grace_s
        while waiting and time.monotonic() < deadline:
            waiting = [lock for lock in waiting if is_locked(lock)]
            time.sleep(0.2)


def _own_record(run: RunSpec, job: Job) -> dict[str, Any] | None:
    """The run's own ``result.json`` when its latest attempt wrote one before its task ended
    in an error (a run stopped by SIGTERM records itself as pending, then re-raises)."""
    files = RunFiles.of(job.sweep_dir, run.run_id)
    attempts = files.read_attempts()
    return files.current_result(attempts) if attempts else None


def token_auth() -> bool:
    """Whether Ray instances started here use token authentication (off only with
    ``RAY_AUTH_MODE=disabled``)."""
    return os.environ.get("RAY_AUTH_MODE", "token") != "disabled"


def token_env() -> dict[str, str]:
    """``RAY_AUTH_TOKEN`` for an instance this process starts: this process's token, unless
    authentication is off or the user set a token (``RAY_AUTH_TOKEN``, ``RAY_AUTH_TOKEN_PATH``);
    then nothing."""
    token_set = {"RAY_AUTH_TOKEN", "RAY_AUTH_TOKEN_PATH"} & set(os.environ)
    return {"RAY_AUTH_TOKEN": _TOKEN} if token_auth() and not token_set else {}


def fresh_temp_dir(root: str) -> Path:
    """A new ``ROOT/collab-ray-XXXXXXXX`` for a Ray instance, marked with this process's pid;
    the folders of earlier instances whose process is gone are removed first."""
    _remove_stale_temp_dirs(root)
    folder = Path(tempfile.mkdtemp(prefix=TEMP_PREFIX, dir=root))
    (folder / "owner.pid").write_text(str(os.getpid()))
    return folder


def _remove_stale_temp_dirs(root: str) -> None:
    """Remove temp folders of earlier sessions whose driver process is gone."""
    for folder in Path(root).glob(f"{TEMP_PREFIX}*"):
        owner = folder / "owner.pid"
        try:
            pid = int(owner.read_text())
        except (OSError, ValueError):
            if time.time() - folder.stat().st_mtime < 60:  # being created right now
                continue
            pid = -1
        if pid > 0 and Path(f"/proc/{pid}").exists():
            continue
        shutil.rmtree(folder, ignore_errors=True)
