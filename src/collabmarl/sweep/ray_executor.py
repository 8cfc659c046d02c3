"""Runs as plain Ray tasks, on a local Ray instance started for the sweep or on a cluster.

Hygiene of the local instance (:class:`RaySession`):

- no dashboard (``include_dashboard=False``) and usage stats off (``RAY_USAGE_STATS_ENABLED=0``,
  set before ``ray.init``);
- Ray's temp, socket and log folders under a short fresh folder ``/tmp/collab-ray-XXXXXXXX``
  (Unix socket paths must stay under 108 characters, so not under the sweep folder), removed at
  shutdown; folders left by a driver that was killed are removed by the next session;
- a 100 MiB object store (Ray's minimum is 75 MiB); results are small dicts;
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

import logging
import os
import secrets
import shutil
import signal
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
from collabmarl.sweep.worker import Job, execute_run

__all__ = ["RaySession", "RayExecutor", "OBJECT_STORE_BYTES", "TEMP_PREFIX"]

OBJECT_STORE_BYTES = 100 * 1024 * 1024
TEMP_PREFIX = "collab-ray-"
_TOKEN = secrets.token_hex(32)  # one per driver process: Ray's C++ loader caches the token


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
        self._env: dict[str, str | None] = {}

    @property
    def local(self) -> bool:
        """Whether this session started (and will stop) its own Ray instance."""
        return self.address is None

    def start(self) -> RaySession:
        import ray

        if ray.is_initialized():  # an instance this process already holds: use it, leave it
            return self
        self._setenv("RAY_USAGE_STATS_ENABLED", "0")
        if self.address is not None:
            ray.init(address=self.address, log_to_driver=False, logging_level=logging.WARNING)
            self.owned = True
            return self
        if self.num_cpus is not None and self.num_cpus < 1:
            raise CollabError(f"--num-cpus={self.num_cpus} must be at least 1.")
        _remove_stale_temp_dirs(self.temp_root)
        self.temp_dir = Path(tempfile.mkdtemp(prefix=TEMP_PREFIX, dir=self.temp_root))
        (self.temp_dir / "owner.pid").write_text(str(os.getpid()))
        token_set = {"RAY_AUTH_TOKEN", "RAY_AUTH_TOKEN_PATH"} & set(os.environ)
        if os.environ.get("RAY_AUTH_MODE", "token") != "disabled" and not token_set:
            self._setenv("RAY_AUTH_TOKEN", _TOKEN)
        self._setenv("RAY_worker_niceness", str(self.worker_niceness))
        try:
            ray.init(
                num_cpus=self.num_cpus,
                num_gpus=self.num_gpus,
                include_dashboard=False,
                object_store_memory=OBJECT_STORE_BYTES,
                log_to_driver=False,
                logging_level=logging.WARNING,
                _temp_dir=str(self.temp_dir),
            )
        except BaseException:
            self._cleanup()
            raise
        self.owned = True
        return self

    def shutdown(self) -> None:
        """Stop what :meth:`start` started; a no-op for an instance it found running."""
        import ray

        if self.owned:
            ray.shutdown()
            self.owned = False
        self._cleanup()

    def _cleanup(self) -> None:
        if self.temp_dir is not None:
            shutil.rmtree(self.temp_dir, ignore_errors=True)
            self.temp_dir = None
        for key, value in self._env.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        self._env.clear()

    def _setenv(self, key: str, value: str) -> None:
        self._env.setdefault(key, os.environ.get(key))
        os.environ[key] = value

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

    A task whose worker process dies is retried up to ``max_retries`` times by Ray; the retry
    resumes from the run's newest checkpoint (see :func:`~collabmarl.sweep.worker.execute_run`).
    An exception inside a run is not retried: the run is recorded as failed.
    """

    name = "ray"

    def __init__(
        self,
        session: RaySession | None = None,
        *,
        max_retries: int = 3,
        poll_s: float = 1.0,
    ):
        if max_retries < 0:
            raise CollabError(f"--max-retries={max_retries} must be >= 0.")
        self.session = session if session is not None else RaySession()
        self.max_retries = max_retries
        self.poll_s = poll_s
        self._pending: list[Any] = []
        self._previous_sigterm: Any = None

    def __enter__(self) -> RayExecutor:
        self.session.start()
        if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
            try:
                self._previous_sigterm = signal.signal(signal.SIGTERM, _sigterm_to_interrupt)
            except ValueError:  # not the main thread: leave signals alone
                self._previous_sigterm = None
        return self

    def check(self, runs: Sequence[RunSpec]) -> None:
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
        self._pending = list(refs)
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1, timeout=self.poll_s)
            for ref in ready:
                run = refs.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception:
                    result = crash_result(traceback.format_exc())
                yield run, result
            self._pending = list(refs)

    def close(self) -> None:
        import ray

        if self._pending and ray.is_initialized():
            for ref in self._pending:
                ray.cancel(ref, force=True)
            self._pending = []
        if self._previous_sigterm is not None:
            signal.signal(signal.SIGTERM, self._previous_sigterm)
            self._previous_sigterm = None
        self.session.shutdown()


def _sigterm_to_interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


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
