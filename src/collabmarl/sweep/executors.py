"""Executors: where the runs of a sweep run. One small interface, three implementations.

An :class:`Executor` takes a list of runs and yields each run's result as it ends, in any
order. :class:`LocalExecutor` runs them one after another in this process (for debugging);
:class:`~collabmarl.sweep.ray_executor.RayExecutor` sends each to a Ray task;
:class:`~collabmarl.sweep.slurm_executor.SlurmExecutor` submits each as a Slurm batch job.
"""

from __future__ import annotations

import abc
import traceback
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

from collabmarl.sweep.grid import RunSpec
from collabmarl.sweep.worker import Job, execute_run

__all__ = ["Executor", "LocalExecutor", "crash_result"]


class Executor(abc.ABC):
    """Runs runs. Use as a context manager: ``__exit__`` releases whatever it started."""

    name: str = "executor"
    terminated: bool = False
    """Whether SIGTERM stopped it; the runs in progress then checkpointed their iteration."""

    @abc.abstractmethod
    def run(self, runs: Sequence[RunSpec], job: Job) -> Iterator[tuple[RunSpec, dict[str, Any]]]:
        """Run every run and yield ``(run, result)`` as each ends (see :func:`execute_run`).

        A run that raises yields a ``failed`` result; the others go on.
        """

    def check(self, runs: Sequence[RunSpec], sweep_dir: Path) -> None:  # noqa: B027
        """Raise :class:`~collabmarl.errors.CollabError` when a run can never be scheduled
        (``sweep_dir`` holds what earlier sittings measured)."""

    def adopted_sessions(self) -> set[str]:
        """Earlier sittings whose runs this executor watches as its own (Slurm adopts queued and
        running jobs): their attempts count as running, as the current sitting's do."""
        return set()

    def close(self) -> None:  # noqa: B027
        """Release what the executor started."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class LocalExecutor(Executor):
    """Every run in this process, one after another. Ctrl-C stops the current run; its last
    checkpoint is kept for the next sitting."""

    name = "local"

    def run(self, runs: Sequence[RunSpec], job: Job) -> Iterator[tuple[RunSpec, dict[str, Any]]]:
        for run in runs:
            try:
                result = execute_run(run, job)
            except Exception:
                result = crash_result(traceback.format_exc())
            yield run, result


def crash_result(error: str) -> dict[str, Any]:
    """The result of a run whose worker died or could not record its own result."""
    return {"state": "failed", "error": error}
