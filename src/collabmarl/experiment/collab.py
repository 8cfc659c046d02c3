"""A BenchMARL :class:`~benchmarl.experiment.Experiment` whose outputs carry the variant name."""

from __future__ import annotations

import contextlib
import functools
import os
import tempfile
from collections import deque
from pathlib import Path
from typing import Any

import torch
from benchmarl.experiment import Experiment
from benchmarl.experiment.callback import Callback
from benchmarl.experiment.logger import JsonWriter, Logger
from torchrl.record.loggers.csv import CSVExperiment, CSVLogger
from torchrl.record.loggers.mlflow import MLFlowLogger
from torchrl.record.loggers.tensorboard import TensorboardLogger
from torchrl.record.loggers.wandb import WandbLogger

from collabmarl.atomic import append_line, disk_full
from collabmarl.errors import CollabError
from collabmarl.experiment.preemption import Preempted
from collabmarl.experiment.relabel import Relabel
from collabmarl.experiment.resume import load_checkpoint
from collabmarl.experiment.task import CollabTask
from collabmarl.runs import (
    PARTIAL_SUFFIX,
    checkpoint_frames,
    checkpoints,
    record_checkpoint,
    remove_checkpoint,
)
from collabmarl.scenarios.registry import extras_for
from collabmarl.video import gif_bytes, write_mp4

__all__ = ["CollabExperiment", "Diverged"]


class Diverged(RuntimeError):
    """Training stopped because a loss was NaN or infinite (see
    :meth:`CollabExperiment._on_train_end`)."""


class CollabExperiment(Experiment):
    """BenchMARL's Experiment. Training, checkpoints and evaluation are BenchMARL's own; what
    differs:

    - ``algorithm_name`` comes from the task's coalition config (``c-mappo``, ``id-qmix``...),
      so that every output of a variant (folder, csv and json, logger metadata) has its own name;
    - each checkpoint is written with its record (its size and sha256,
      :func:`~collabmarl.runs.record_checkpoint`), and is restored only once it matches it,
      weights-only (``trust_run`` lifts that, for runs the user trusts), see
      :func:`~collabmarl.experiment.resume.load_checkpoint`;
    - :meth:`stop_after_iteration` checkpoints and stops at the end of the current iteration
      (what SIGTERM asks for, see :mod:`collabmarl.experiment.preemption`);
    - the loggers' hyper-parameters hold the coalition settings, MLflow's store is
      ``RUN/mlruns`` and videos are written through PyAV (:meth:`_setup_logger`);
    - a task's own callbacks (football's goals, see
      :func:`~collabmarl.scenarios.registry.extras_for`) are added;
    - a dynamic coalition layout (``se``, ``shuffle``) adds the
      :class:`~collabmarl.experiment.relabel.Relabel` callback, which relabels during training
      and saves the current labels with each checkpoint;
    - ``read_only`` (a run restored to run its policy, not to train it): BenchMARL rewrites the
      run's ``config.pkl`` each time it builds an experiment; a read-only one writes nothing
      into the run folder;
    - every file BenchMARL writes during training is written whole or not at all, and a full
      disk stops training with :class:`~collabmarl.atomic.DiskFull`: the checkpoint and the
      marl-eval json through a temporary file renamed into place, each csv row as one whole
      appended line (:func:`~collabmarl.atomic.append_line`), and ``config.pkl`` put back as
      it was when its rewrite fails (:meth:`_setup_name`);
    - a loss that is NaN or infinite stops training with :class:`Diverged`, before its weights
      reach a checkpoint (:meth:`_on_train_end`);
    - with :attr:`keep_frames` set, each checkpoint that is neither at one of those frames nor
      the newest is deleted once a newer one is written (:meth:`_save_experiment`).
    """

    keep_frames: frozenset[int] | None = None
    """Frames whose checkpoints are kept as training goes (a sweep's ``keep_checkpoints: [F,
    ...]``), with the newest, which a resume needs, in place of BenchMARL's rotation
    (``keep_checkpoints_num``, whose own deletes would miss the files this one removed); None
    keeps what that rotation keeps.
    An off-policy checkpoint holds the replay buffer, so a long run's would otherwise pile up
    one per ``checkpoint_interval`` until the sweep prunes them at its end."""

    def __init__(
        self,
        *args: Any,
        callbacks: list[Callback] | None = None,
        trust_run: bool = False,
        read_only: bool = False,
        restored: dict[str, Any] | None = None,
        **kwargs: Any,
    ):
        """BenchMARL's arguments, and: ``trust_run`` (see above); ``read_only`` (see above);
        ``restored``: the checkpoint at ``config.restore_file``, already loaded
        (:func:`~collabmarl.experiment.build.load_run` loads it before anything is built)."""
        self._trust_run = trust_run  # read by _load_experiment, inside BenchMARL's init
        self._restored = restored  # idem
        self._read_only = read_only  # read by _setup_name, inside BenchMARL's init
        self._stop_requested = False
        callbacks = list(callbacks or [])
        task = kwargs["task"] if "task" in kwargs else args[0]
        extras = list(extras_for(f"{task.env_name()}/{task.name.lower()}").callbacks)
        coalition = getattr(task, "coalition", None)
        if coalition is not None and coalition.enabled and coalition.is_dynamic:
            extras.append(Relabel)
        for extra in extras:
            if not any(isinstance(c, extra) for c in callbacks):
                callbacks.append(extra())
        super().__init__(*args, callbacks=callbacks, **kwargs)

    def _setup_name(self) -> None:
        """BenchMARL's names and run folder; read-only, those of the restored run, without
        BenchMARL's rewrite of its ``config.pkl``.

        BenchMARL writes ``config.pkl`` in place, so a full disk leaves it torn: a restored
        run's old file is then written back (in the space its truncation freed), and a new
        run's torn one is removed, so that the folder is not taken for a run."""
        if not self._read_only:
            restore = self.config.restore_file
            pkl = None if restore is None else Path(restore).resolve().parents[1] / "config.pkl"
            old = pkl.read_bytes() if pkl is not None and pkl.is_file() else None
            try:
                super()._setup_name()
            except OSError as err:
                folder = getattr(self, "folder_name", None)
                written = pkl or Path(folder or ".") / "config.pkl"
                if old is not None:
                    with contextlib.suppress(OSError):
                        written.write_bytes(old)
                elif folder is not None:
                    written.unlink(missing_ok=True)
                raise disk_full(written, "BenchMARL's config.pkl", err) or err from None
            return
        if self.config.restore_file is None:
            raise CollabError("a read-only experiment restores a run: set its restore_file")
        self.algorithm_name = self.algorithm_config.associated_class().__name__.lower()
        self.model_name = self.model_config.associated_class().__name__.lower()
        self.critic_model_name = self.critic_model_config.associated_class().__name__.lower()
        self.environment_name = self.task.env_name().lower()
        self.task_name = self.task.name.lower()
        self._checkpointed_files: deque[Path] = deque()
        self.folder_name = Path(self.config.restore_file).parent.parent.resolve()
        self.name = self.folder_name.name

    def _setup_logger(self) -> None:
        """BenchMARL's loggers, with these changes (docs/loggers.md):

        - each logger's hyper-parameters hold the coalition settings too
          (:meth:`~collabmarl.labeling.CoalitionConfig.hparams`), beside BenchMARL's own, and
          TensorBoard gets each one whole (:func:`_log_hparams`);
        - MLflow's file store is ``RUN/mlruns``: TorchRL puts it in the run folder itself,
          where MLflow takes every other folder (checkpoints, the csv and TensorBoard logs) for
          a broken experiment and warns about it. MLflow 3.18 refuses a file store unless
          ``MLFLOW_ALLOW_FILE_STORE`` is set, which this sets when it is unset;
        - videos are written through PyAV (:class:`_PyAVVideo`).
        """
        loggers = list(self.config.loggers)
        self._mlflow = "mlflow" in loggers  # read by the logger setter
        if self._mlflow:
            os.environ.setdefault("MLFLOW_ALLOW_FILE_STORE", "true")
        self.config.loggers = [name for name in loggers if name != "mlflow"]
        try:
            super()._setup_logger()
        finally:
            self.config.loggers = loggers
        self._mlflow = False

    @property
    def logger(self) -> Logger:
        return self._logger

    @logger.setter
    def logger(self, logger: Logger) -> None:
        """BenchMARL's ``_setup_logger`` sets its :class:`Logger` here, then logs the
        hyper-parameters through it (and wandb's config at its init is the same dict, which
        ``log_hparams`` updates): the MLflow logger is added and the coalition settings are
        bound to ``log_hparams`` before that call."""
        if getattr(self, "_mlflow", False):
            self.config.loggers = [*self.config.loggers, "mlflow"]  # as asked, in the hparams
            uri = (Path(self.folder_name) / "mlruns").resolve().as_uri()
            logger.loggers.append(_MLFlowLogger(exp_name=self.name, tracking_uri=uri))
        for each in logger.loggers:
            each.log_video = _PyAVVideo(each)  # type: ignore[method-assign]
            if isinstance(each, CSVLogger):
                csv = each.experiment
                csv.add_scalar = functools.partial(_add_csv_row, csv)  # type: ignore[method-assign]
        if logger.json_writer is not None:
            writer = logger.json_writer
            writer.write = functools.partial(_write_marl_eval, writer)  # type: ignore[method-assign]
        coalition: dict[str, Any] = {}
        if isinstance(self.task, CollabTask):
            groups = {group: len(agents) for group, agents in self.group_map.items()}
            coalition = self.task.coalition.hparams(groups)
        logger.log_hparams = functools.partial(_log_hparams, logger.loggers, coalition)  # type: ignore[method-assign]
        self._logger = logger

    def close(self) -> None:
        """BenchMARL's close, which finishes a wandb run, and ends the MLflow run too (else the
        next run in this process could not start one)."""
        super().close()
        for logger in self.logger.loggers:
            if isinstance(logger, _MLFlowLogger):
                logger.end()

    def _on_train_end(self, training_td: Any, group: str) -> None:
        """BenchMARL's hook after a group's updates of an iteration, once every loss of them is
        known to be finite.

        A NaN or infinite loss has already made the weights NaN (the clipped gradient is NaN
        too), so the next collection would hand NaN actions to the simulator (VMAS fails with
        a bare ``assert not action.isnan().any()``). Training stops here instead, before those
        weights reach a checkpoint, naming the iteration, the losses and the last checkpoint.

        Raises:
            Diverged: when a ``loss_*`` of this iteration is not finite.
        """
        bad = [
            str(key)
            for key in training_td.keys()  # noqa: SIM118 (iterating a TensorDict gives its rows)
            if str(key).startswith("loss_") and not torch.isfinite(training_td.get(key)).all()
        ]
        if bad:
            saved = checkpoints(self.folder_name)
            last = f"its last checkpoint is {saved[0].name}" if saved else "it has no checkpoint"
            raise Diverged(
                f"training diverged in the iteration that reached {self.total_frames:,} frames "
                f"(step {self.n_iters_performed} of the run's scalars): "
                f"{', '.join(sorted(bad))} of group {group!r} "
                f"{'is' if len(bad) == 1 else 'are'} NaN or infinite, so the weights are too. "
                f"The run stops before they reach a checkpoint; {last}. The run's "
                "train_*_entropy, kl_approx and grad_norm scalars show what led to it."
            )
        super()._on_train_end(training_td, group)

    def stop_after_iteration(self) -> None:
        """Checkpoint at the end of the iteration in progress, then raise
        :class:`~collabmarl.experiment.preemption.Preempted` (what SIGTERM asks for)."""
        self._stop_requested = True
        # BenchMARL checkpoints when total_frames is a multiple of the interval: every batch is.
        self.config.checkpoint_interval = self.config.collected_frames_per_batch(self.on_policy)

    def late_stop(self) -> Preempted | None:
        """After :meth:`run` ended normally: the :class:`~collabmarl.experiment.preemption.
        Preempted` that a stop asked for during the last iteration (or while the run closed)
        still owes, naming the newest checkpoint; None when no stop was asked for, or no
        checkpoint was written (the caller then acts on the signal as if no one had caught it).

        Training could not be cut short any more, but the process was asked to stop: a sweep
        driver that trains its runs itself must not go on to the next run."""
        if not self._stop_requested or not self._checkpointed_files:
            return None
        newest = self._checkpointed_files[-1]
        return Preempted(newest, checkpoint_frames(newest))

    def _save_experiment(self) -> None:
        """BenchMARL's checkpoint, but written to a temporary file, recorded, and renamed into
        place.

        BenchMARL's ``torch.save`` writes ``checkpoint_<frames>.pt`` in place, so a process
        killed mid-write leaves a truncated file under the final name, which a resume then
        takes for the newest checkpoint. The whole file's size and sha256 are recorded
        (:func:`~collabmarl.runs.record_checkpoint`) before the rename, so that every
        checkpoint in place has its record, and a pruned checkpoint's record goes with it
        (:func:`~collabmarl.runs.remove_checkpoint`). Keeping ``keep_checkpoints_num`` is
        BenchMARL's rule.
        :attr:`keep_frames` is the other rule, in its place: the older checkpoints at other
        frames go once the new one is in place, so that a run holds those, its newest and,
        while it writes, one more; a write that fails deletes nothing.
        """
        if self.keep_frames is None and self.config.keep_checkpoints_num is not None:
            while len(self._checkpointed_files) >= self.config.keep_checkpoints_num:
                remove_checkpoint(self._checkpointed_files.popleft(), missing_ok=False)
        folder = Path(self.folder_name) / "checkpoints"
        folder.mkdir(parents=False, exist_ok=True)
        path = folder / f"checkpoint_{self.total_frames}.pt"
        partial = folder / f".{path.name}{PARTIAL_SUFFIX}"  # not matched by checkpoint_*.pt
        try:
            torch.save(self.state_dict(), partial)
            record_checkpoint(partial, path)
            os.replace(partial, path)
        except (OSError, RuntimeError) as err:
            raise disk_full(path, "a checkpoint", err) or err from None
        finally:
            partial.unlink(missing_ok=True)  # gone once renamed
        self._checkpointed_files.append(path)
        if self.keep_frames is not None:
            for old in checkpoints(folder.parent):
                if old != path and checkpoint_frames(old) not in self.keep_frames:
                    remove_checkpoint(old)
        done = self.n_iters_performed >= self.config.get_max_n_iters(self.on_policy)
        if self._stop_requested and not done:
            raise Preempted(self._checkpointed_files[-1], self.total_frames)

    def _load_experiment(self) -> CollabExperiment:
        """BenchMARL's restore, from the checkpoint given as ``restored``, or else loaded here:
        checked against its record, weights-only (see
        :func:`~collabmarl.experiment.resume.load_checkpoint`)."""
        state, self._restored = self._restored, None
        if state is None:
            state = load_checkpoint(
                self.config.restore_file,
                map_location=self.config.restore_map_location,
                trust_run=self._trust_run,
            )
        self.load_state_dict(state)
        return self

    @property
    def algorithm_name(self) -> str:
        task = getattr(self, "task", None)
        if isinstance(task, CollabTask):
            return task.coalition.algorithm_name(self._base_algorithm_name)
        return self._base_algorithm_name

    @algorithm_name.setter
    def algorithm_name(self, value: str) -> None:
        self._base_algorithm_name = value


def _log_hparams(loggers: list[Any], extra: dict[str, Any], **hparams: Any) -> None:
    """BenchMARL's ``Logger.log_hparams``, with ``extra`` (the coalition settings) added, and
    TensorBoard given each value whole: BenchMARL's flattening takes a string for a sequence,
    so it logs ``algorithm_name=c-mappo`` as ``algorithm_name_0=c``, ``algorithm_name_1=-``...
    As in BenchMARL, TensorBoard gets what is not a number or a string as text."""
    hparams = {**extra, **hparams}
    for logger in loggers:
        if isinstance(logger, TensorboardLogger):
            scalars = (int, float, str, torch.Tensor)
            logger.log_hparams(
                {k: v if isinstance(v, scalars) else str(v) for k, v in hparams.items()}
            )
        else:
            logger.log_hparams(hparams)


def _add_csv_row(csv: CSVExperiment, name: str, value: float, global_step: int | None = None):
    """TorchRL's ``CSVExperiment.add_scalar``, but each row appended as one whole line
    (:func:`~collabmarl.atomic.append_line`): TorchRL's buffered file leaves a torn row on a
    full disk, and writes the rest of it later, when space is back."""
    if global_step is None:
        global_step = len(csv.scalars[name])
    value = float(value)
    csv.scalars[name].append((global_step, value))
    path = Path(csv.log_dir) / "scalars" / f"{name}.csv"
    append_line(path, f"{global_step},{value}\n", "a csv row")


def _write_marl_eval(
    writer: JsonWriter, total_frames: int, metrics: dict[str, Any], evaluation_step: int
) -> None:
    """BenchMARL's ``JsonWriter.write`` (which rewrites the whole marl-eval json in place, so a
    full disk leaves it torn), pointed at a temporary sibling that is then renamed over the
    file: a reader sees the old evaluations or the new ones, whole."""
    final = Path(writer.path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{final.name}.", dir=final.parent)
    except OSError as err:
        raise disk_full(final, "the marl-eval json", err) or err from None
    os.close(fd)
    writer.path = Path(tmp)
    try:
        JsonWriter.write(writer, total_frames, metrics, evaluation_step)
        os.replace(tmp, final)
    except OSError as err:
        raise disk_full(final, "the marl-eval json", err) or err from None
    finally:
        writer.path = final
        Path(tmp).unlink(missing_ok=True)


class _MLFlowLogger(MLFlowLogger):
    """TorchRL's MLflow logger, with MLflow's own artifact location (inside each run's folder):
    TorchRL's is the store's root, where each run's artifacts would make a folder that MLflow
    reads as a broken experiment."""

    def _create_experiment(self) -> Any:
        self._mlflow_kwargs.pop("artifact_location", None)
        return super()._create_experiment()

    def end(self) -> None:
        """End this logger's run, if it is MLflow's active run."""
        import mlflow

        active = mlflow.active_run()
        if active is not None and active.info.run_id == self.experiment.info.run_id:
            mlflow.end_run()


class _PyAVVideo:
    """``log_video(name, video [1, T, C, H, W] uint8, step)`` for a TorchRL logger, via PyAV.

    TorchRL's loggers encode videos with torchvision (CSV, MLflow) or moviepy (TensorBoard,
    wandb), neither of which can be imported here (``docs/stack.md``). The mp4 goes where the
    logger keeps its files: ``videos/<name>_<step>.mp4`` in the CSV or TensorBoard log folder
    (and TensorBoard's event file gets it as a GIF, which its Images tab plays), the MLflow
    run's ``videos`` artifacts, the wandb run's files (logged as a ``wandb.Video``).
    """

    def __init__(self, logger: Any):
        self.logger = logger
        self.counter = 0

    def __call__(self, name: str, video: torch.Tensor, step: int | None = None, **kwargs: Any):
        if video.dim() != 5 or video.shape[2] not in (1, 3):
            raise CollabError(f"video of shape {tuple(video.shape)} is not [N, T, C, H, W]")
        if step is None:
            step, self.counter = self.counter, self.counter + 1
        rgb = video.flatten(0, 1).permute(0, 2, 3, 1).expand(-1, -1, -1, 3)
        frames = rgb.to(torch.uint8).cpu().numpy()
        fps = kwargs.get("fps", getattr(self.logger, "video_fps", 20))
        file = f"{name.replace('/', '_')}_{step}.mp4"
        if isinstance(self.logger, MLFlowLogger):
            import mlflow

            with tempfile.TemporaryDirectory() as tmp:
                path = write_mp4(frames, Path(tmp) / file, fps=fps)
                run_id = self.logger.experiment.info.run_id
                mlflow.MlflowClient().log_artifact(run_id, str(path), "videos")
            return
        if isinstance(self.logger, WandbLogger):
            import wandb

            run = self.logger.experiment
            path = write_mp4(frames, Path(run.dir) / "videos" / file, fps=fps)
            run.log({name: wandb.Video(str(path), format="mp4")}, commit=kwargs.get("commit"))
            return
        # Where TorchRL would have put it: the CSV logger's experiment folder, else log_dir.
        folder = getattr(getattr(self.logger, "experiment", None), "log_dir", self.logger.log_dir)
        write_mp4(frames, Path(folder) / "videos" / file, fps=fps)
        if isinstance(self.logger, TensorboardLogger):
            from tensorboard.compat.proto.summary_pb2 import Summary

            image = Summary.Image(
                height=frames.shape[1],
                width=frames.shape[2],
                colorspace=3,
                encoded_image_string=gif_bytes(frames, fps=fps),
            )
            summary = Summary(value=[Summary.Value(tag=name, image=image)])
            self.logger.experiment._get_file_writer().add_summary(summary, step)
