"""A SIGTERM that comes too late to cut a run short: in its last iteration, or once it has
ended but before training hands back. The run cannot stop sooner than it ends, but the process
was asked to stop: :func:`~collabmarl.experiment.preemption.preemptible` must say so once the
run ends (:class:`Preempted`, naming the checkpoint of the end), not swallow it. (The chaos
storm found a local sweep driver, SIGTERMed so, going on through every other run of its sweep.)
In the process itself, on a real smoke run: a subprocess could not aim the signal this well."""

from __future__ import annotations

import os
import signal

import pytest
from benchmarl.experiment.callback import Callback

from collabmarl.experiment.build import build_experiment, compose_config
from collabmarl.experiment.preemption import Preempted, preemptible
from collabmarl.runs import checkpoint_frames, checkpoints

pytestmark = pytest.mark.timeout(300)


class _SigtermInIteration(Callback):
    """SIGTERM to this process once the batch of iteration ``at`` is collected."""

    def __init__(self, at: int):
        super().__init__()
        self.at = at

    def on_batch_collected(self, batch) -> None:
        if self.experiment.n_iters_performed == self.at:
            os.kill(os.getpid(), signal.SIGTERM)


def _smoke(tmp_path, *extra, callback=None):
    overrides = ["algorithm=mappo", "task=vmas/balance", "experiment=smoke"]
    overrides += ["experiment.max_n_iters=2", f"experiment.save_folder={tmp_path}", *extra]
    experiment = build_experiment(compose_config(overrides))
    if callback is not None:  # as the sweep's worker adds its progress callback
        callback.experiment = experiment
        experiment.callbacks.append(callback)
    return experiment


def test_a_sigterm_in_the_last_iteration_stops_the_process_once_the_run_ends(tmp_path):
    experiment = _smoke(tmp_path, callback=_SigtermInIteration(at=1))
    before = signal.getsignal(signal.SIGTERM)  # not always the default: ray.init leaves its own
    with pytest.raises(Preempted) as stop, preemptible(experiment):
        experiment.run()
    assert experiment.n_iters_performed == 2  # the run ended: nothing was left to cut short
    (saved,) = checkpoints(experiment.folder_name)
    assert stop.value.checkpoint == saved and stop.value.frames == 400 == checkpoint_frames(saved)
    assert signal.getsignal(signal.SIGTERM) is before


def test_a_late_sigterm_with_no_checkpoint_goes_to_the_handler_there_was(tmp_path):
    experiment = _smoke(tmp_path, "experiment.checkpoint_at_end=false")
    got = []
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: got.append(signum))
    try:
        with preemptible(experiment):
            experiment.run()
            os.kill(os.getpid(), signal.SIGTERM)  # the run is over: too late for any iteration
        assert checkpoints(experiment.folder_name) == []
        assert got == [signal.SIGTERM]  # delivered again, once, to the handler before
    finally:
        signal.signal(signal.SIGTERM, previous)
