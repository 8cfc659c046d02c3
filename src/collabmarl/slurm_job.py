"""What each Slurm job of ``collab benchmark run --executor slurm`` runs:
``python -m collabmarl.slurm_job [--trust-run] RUN_FOLDER`` (the job's script, ``slurm.sh``,
which sbatch copies when it submits: the opt-in to trust stored configs lives there, not in the
run folder's ``slurm.json``).

It takes Slurm's USR1, the time-limit warning, before anything else is imported. Importing torch
and BenchMARL takes seconds, Slurm may send USR1 up to a minute early, and USR1's default action
ends the process, which would lose the job without a checkpoint or a record. This module
imports nothing of the package until the handler is in place; the warning is kept, and
:func:`~collabmarl.sweep.slurm_executor.run_job` acts on it once training runs.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Sequence
from types import FrameType

__all__ = ["main"]

WARNED = threading.Event()
"""Set when USR1 came before :func:`~collabmarl.sweep.slurm_executor.run_job` took it over."""


def _warned(signum: int, frame: FrameType | None) -> None:
    WARNED.set()


def main(argv: Sequence[str] | None = None) -> int:
    """Run the run in the folder ``argv[-1]``, trusting its stored config only after
    ``--trust-run``; returns the job's exit status."""
    signal.signal(signal.SIGUSR1, _warned)
    from collabmarl.sweep.slurm import TRUST_FLAG
    from collabmarl.sweep.slurm_executor import run_job

    args = list(sys.argv[1:] if argv is None else argv)
    trust_run = args[:1] == [TRUST_FLAG]
    (folder,) = args[1:] if trust_run else args
    return run_job(folder, WARNED, trust_run=trust_run)


if __name__ == "__main__":
    sys.exit(main())
