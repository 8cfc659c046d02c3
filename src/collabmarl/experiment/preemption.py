"""SIGTERM, as Slurm and Kubernetes send it before they kill a job: finish the current
iteration, checkpoint it, then stop with :class:`Preempted`.

BenchMARL checkpoints at the end of an iteration, after its counters are updated; that is the
only point where a checkpoint restores exactly. So a SIGTERM does not interrupt anything: it asks
the experiment to checkpoint at the end of the iteration in progress (at most one iteration of
waiting), and no frame collected before the signal is lost. A SIGTERM that comes once the last
iteration is under way (or while the run closes) can no longer cut the run short, but still
stops the process: the run ends, and then :class:`Preempted` names its newest checkpoint (the
next command finds nothing left to train). A second SIGTERM acts as it would have without this
handler (by default it kills the process).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

__all__ = ["PREEMPTED_EXIT_CODE", "Preempted", "preemptible"]

PREEMPTED_EXIT_CODE = 128 + signal.SIGTERM
"""Exit status of a command stopped by SIGTERM after checkpointing, as a shell reports it."""


class Preempted(BaseException):
    """A run stopped by SIGTERM, after writing ``checkpoint`` at ``frames``.

    A ``BaseException``, like ``KeyboardInterrupt``: code that records failed runs
    (``except Exception``) lets it through, since the run did not fail.
    """

    def __init__(self, checkpoint: Path, frames: int):
        super().__init__(f"stopped by SIGTERM after checkpointing {checkpoint} at {frames} frames")
        self.checkpoint = checkpoint
        self.frames = frames


@contextlib.contextmanager
def preemptible(experiment: Any) -> Iterator[None]:
    """While inside, SIGTERM makes ``experiment`` (a
    :class:`~collabmarl.experiment.collab.CollabExperiment`) checkpoint at the end of its
    current iteration and raise :class:`Preempted`; a SIGTERM too late for that (the last
    iteration) raises it once the block ends (:meth:`~collabmarl.experiment.collab.
    CollabExperiment.late_stop`), or, where the run wrote no checkpoint, is delivered again
    to the handler there was before.

    Python runs signal handlers in the main thread only; elsewhere this does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    came = threading.Event()

    def on_sigterm(signum: int, frame: Any) -> None:
        signal.signal(signal.SIGTERM, previous)
        came.set()
        experiment.stop_after_iteration()

    previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
    if came.is_set():  # the run ended all the same: the stop is still owed
        stop = experiment.late_stop()
        if stop is None:
            signal.raise_signal(signal.SIGTERM)
        else:
            raise stop
