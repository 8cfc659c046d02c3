"""From ``collab train`` overrides to a :class:`CollabExperiment`, through Hydra's compose API."""

from __future__ import annotations

import datetime as dt
import pickle
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
import yaml
from benchmarl.hydra_config import (
    load_algorithm_config_from_hydra,
    load_experiment_config_from_hydra,
    load_model_config_from_hydra,
)
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from omegaconf import DictConfig, OmegaConf, open_dict

from collabmarl.atomic import DiskFull, atomic_write_text, find_disk_full
from collabmarl.errors import CollabError
from collabmarl.experiment.collab import CollabExperiment
from collabmarl.experiment.preemption import preemptible
from collabmarl.experiment.resume import (
    load_checkpoint,
    read_json_history,
    restore_json_history,
    truncate_coalitions,
    truncate_scalars,
)
from collabmarl.experiment.task import make_task
from collabmarl.experiment.trust import check_stored_config
from collabmarl.labeling import CoalitionConfig
from collabmarl.runs import RUN_CONFIG, TRUST_FLAG, check_writable, read_marl_eval
from collabmarl.versions import record_versions

__all__ = [
    "TrainSpec",
    "build_experiment",
    "check_run_config",
    "compose_config",
    "load_run",
    "stored_spec",
    "train",
]


@dataclass
class TrainSpec:
    """A composed ``collab train`` config and what Hydra chose for it."""

    cfg: DictConfig
    task_name: str
    algorithm: str
    overrides: tuple[str, ...]


def compose_config(overrides: Sequence[str]) -> TrainSpec:
    """Compose BenchMARL's config tree plus ours with Hydra override strings.

    >>> spec = compose_config(["algorithm=mappo", "task=vmas/balance", "experiment=smoke"])
    >>> spec.task_name, spec.algorithm, spec.cfg.coalition.layout
    ('vmas/balance', 'mappo', 'auto')
    """
    overrides = tuple(overrides)
    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    with initialize_config_module(config_module="collabmarl.conf", version_base=None):
        try:
            cfg = compose(config_name="config", overrides=list(overrides), return_hydra_config=True)
        except Exception as err:  # Hydra's own errors name the override; keep them whole.
            message = str(err).split("\nConfig search path")[0].strip()
            raise CollabError(f"collab train: {message}") from err
    choices = cfg.hydra.runtime.choices
    task_name, algorithm = str(choices["task"]), str(choices["algorithm"])
    with open_dict(cfg):
        del cfg["hydra"]
    return TrainSpec(cfg=cfg, task_name=task_name, algorithm=algorithm, overrides=overrides)


def coalition_config(cfg: DictConfig) -> CoalitionConfig:
    """The ``coalition`` group as a checked :class:`CoalitionConfig`."""
    values = OmegaConf.to_container(cfg.coalition, resolve=True)
    assert isinstance(values, dict)
    unknown = {str(k) for k in values} - set(CoalitionConfig.__dataclass_fields__) - {"_parsed"}
    if unknown:
        raise CollabError(f"coalition.{sorted(unknown)[0]} is not a coalition option.")
    return CoalitionConfig(**{str(k): v for k, v in values.items()})


def build_experiment(spec: TrainSpec, *, trust_run: bool = False) -> CollabExperiment:
    """Check every setting, then create the run folder and the BenchMARL experiment.

    Nothing is written before the coalition spec, the task and the algorithm have been checked.
    With ``experiment.restore_file=`` the run is rebuilt from its own folder (:func:`load_run`);
    ``trust_run`` is passed on to it.
    """
    cfg = spec.cfg
    set_threads(cfg.threads)
    restore_file = cfg.experiment.restore_file
    if restore_file is not None:
        return _restore(restore_file, spec, trust_run=trust_run)

    check_writable(cfg.experiment.save_folder or "outputs", "experiment.save_folder")
    parts = _components(spec)
    experiment_config = parts["config"]
    if experiment_config.save_folder is None:
        stamp = dt.datetime.now().strftime("%Y-%m-%d/%H-%M-%S")
        experiment_config.save_folder = str(Path("outputs") / stamp)
    Path(experiment_config.save_folder).mkdir(parents=True, exist_ok=True)
    experiment_config.save_folder = str(Path(experiment_config.save_folder).resolve())
    experiment = CollabExperiment(**parts)
    _write_run_config(spec, Path(experiment.folder_name))
    record_versions(experiment.folder_name, iteration=0, threads=cfg.threads)
    return experiment


def _components(spec: TrainSpec) -> dict[str, Any]:
    """The keyword arguments of :class:`CollabExperiment` for ``spec``, every setting checked."""
    cfg = spec.cfg
    coalition = coalition_config(cfg)
    task_cfg = OmegaConf.to_container(cfg.task, resolve=True)
    assert isinstance(task_cfg, dict)
    task = make_task(spec.task_name, {str(k): v for k, v in task_cfg.items()}, coalition)
    experiment_config = load_experiment_config_from_hydra(cfg.experiment)
    algorithm_config = load_algorithm_config_from_hydra(cfg.algorithm)
    experiment_config.validate(algorithm_config.on_policy())
    return {
        "task": task,
        "algorithm_config": algorithm_config,
        "model_config": load_model_config_from_hydra(cfg.model),
        "critic_model_config": load_model_config_from_hydra(cfg.critic_model),
        "seed": cfg.seed,
        "config": experiment_config,
    }


def _write_run_config(spec: TrainSpec, folder: Path) -> None:
    """``RUN/collab_config.yaml``: the composed config, plus the task and algorithm that Hydra
    chose (under ``choices``), which is all :func:`stored_spec` needs to rebuild the run."""
    data = OmegaConf.to_container(spec.cfg, resolve=True)
    assert isinstance(data, dict)
    data["choices"] = {"task": spec.task_name, "algorithm": spec.algorithm}
    atomic_write_text(folder / RUN_CONFIG, OmegaConf.to_yaml(OmegaConf.create(data)), RUN_CONFIG)


SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
"""``yaml.safe_load``'s loader with libyaml's parser where PyYAML has it: the same safe
constructor (no tags that build objects, no code runs), six times faster (1.2 ms against 7 ms
for a run's config), which counts when a sweep's driver checks the config of every run it is
to resume before it starts one (``benchmarks/sweep_scale.py``)."""

_STORED_GROUPS = ("experiment", "algorithm", "task", "model", "critic_model", "coalition")


def stored_spec(run_folder: str | Path, *, trust_run: bool = False) -> TrainSpec:
    """The config a run was trained with, rebuilt from its ``collab_config.yaml`` alone.

    As BenchMARL's own Hydra reload does, the task's and algorithm's config schemas are
    composed afresh and the stored values are merged into them, so every stored value is
    type-checked. The file is read with ``yaml.safe_load``, and every value that would select
    code (a model's classes, an interpolation, the task, the algorithm, the loggers) is
    checked against what the package ships before anything is composed or imported
    (:mod:`collabmarl.experiment.trust`); ``trust_run`` skips that check. Runs written before
    ``choices`` was stored take the task and algorithm from their marl-eval json.

    Raises:
        CollabError: if the file is missing, is not valid YAML, selects code the package does
            not ship (and ``trust_run`` is False), or does not fit the schemas.
    """
    run = Path(run_folder)
    path = run / RUN_CONFIG
    data, task_name, algorithm = _read_run_config(run, trust_run=trust_run)
    spec = compose_config([f"algorithm={algorithm}", f"task={task_name}"])
    cfg = spec.cfg
    try:
        with open_dict(cfg):
            for group in ("experiment", "algorithm", "task", "coalition"):
                cfg[group] = OmegaConf.merge(cfg[group], data[group])
            for group in ("model", "critic_model"):  # any model; BenchMARL reads them as dicts
                cfg[group] = OmegaConf.create(data[group])
            cfg.seed = data.get("seed", cfg.seed)
    except Exception as err:  # OmegaConf's validation errors name the key and the value
        raise CollabError(
            f"{path} does not fit the {algorithm}/{task_name} config: {err}"
        ) from None
    return TrainSpec(cfg=cfg, task_name=task_name, algorithm=algorithm, overrides=())


def check_run_config(run_folder: str | Path, *, trust_run: bool = False) -> None:
    """The checks that :func:`stored_spec` makes of ``RUN/collab_config.yaml`` before it
    composes anything, alone: for a driver that resumes runs it did not write.

    Raises:
        CollabError: as :func:`stored_spec`, before composing.
    """
    _read_run_config(Path(run_folder), trust_run=trust_run)


def _read_run_config(run: Path, *, trust_run: bool) -> tuple[dict[str, Any], str, str]:
    """``RUN/collab_config.yaml`` as data, with the run's task and algorithm names, checked
    (unless ``trust_run``) to select only code the package ships."""
    path = run / RUN_CONFIG
    try:
        data = yaml.load(path.read_text(), Loader=SAFE_LOADER)
    except FileNotFoundError:
        raise CollabError(
            f"run {run} has no {RUN_CONFIG}; it was not made by collab train."
        ) from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise CollabError(f"{path} is not readable YAML ({type(err).__name__}: {err}).") from None
    missing = [g for g in _STORED_GROUPS if not isinstance(data, dict) or g not in data]
    if missing:
        raise CollabError(f"{path} lacks the {missing[0]!r} section; train the run again.")
    check_stored_config(data, path, trust=trust_run)
    choices = data.get("choices") or _choices_from_marl_eval(run)
    try:
        task_name, algorithm = str(choices["task"]), str(choices["algorithm"])
    except (KeyError, TypeError):
        raise CollabError(f"{path}: choices must give the task and the algorithm.") from None
    return data, task_name, algorithm


def _choices_from_marl_eval(run: Path) -> dict[str, str]:
    found = read_marl_eval(run)
    if found is None:
        raise CollabError(
            f"run {run} names neither its task nor its algorithm ({RUN_CONFIG} has no choices "
            "and the marl-eval json is missing); train it again."
        )
    choices = {
        "task": f"{found.environment}/{found.task}",
        "algorithm": found.algorithm.rpartition("-")[2],
    }
    check_stored_config({"choices": choices}, found.path, trust=False)
    return choices


def load_run(
    restore_file: str | Path,
    patch: dict[str, Any] | None = None,
    *,
    trust_run: bool = False,
    read_only: bool = False,
) -> CollabExperiment:
    """Rebuild a run from a checkpoint of it, to go on training it or to run its policy.

    The config comes from ``RUN/collab_config.yaml`` (:func:`stored_spec`), never from
    BenchMARL's ``config.pkl``, and the checkpoint, checked against its record first, is
    loaded with ``weights_only=True`` (:func:`~collabmarl.experiment.resume.load_checkpoint`),
    before anything is built: a run folder someone hands you cannot run code. BenchMARL's own
    ``Experiment.reload_from_file`` does the same job by unpickling ``config.pkl``, which is
    why it is not used here.

    Args:
        restore_file: a ``RUN/checkpoints/checkpoint_*.pt`` file.
        patch: experiment config fields to change, e.g. ``{"max_n_frames": 120_000}``.
        trust_run: load the run as its author wrote it: the classes its config names, and
            for runs made by plain BenchMARL, which have only ``config.pkl``, that pickle and
            the checkpoint with ``weights_only=False``, as BenchMARL would.
        read_only: to run the policy only: nothing is written into the run folder (see
            :class:`~collabmarl.experiment.collab.CollabExperiment`).

    Raises:
        DamagedCheckpoint: if the checkpoint fails its check, or does not load
            (:class:`~collabmarl.runs.DamagedCheckpoint`); nothing is written then.
        CollabError: if the checkpoint or the run's config is missing or unreadable, the run
            has only pickles or its config selects code the package does not ship (and
            ``trust_run`` is False), or a patch key is unknown.
    """
    restore = Path(restore_file).resolve()
    if not restore.is_file():
        raise CollabError(
            f"experiment.restore_file={str(restore_file)!r} does not exist; point it at a "
            "RUN/checkpoints/checkpoint_<frames>.pt file."
        )
    run = restore.parent.parent
    if (run / RUN_CONFIG).is_file():
        parts = _components(stored_spec(run, trust_run=trust_run))
        trusted = trust_run
    elif not (run / "config.pkl").is_file():
        raise CollabError(
            f"experiment.restore_file={str(restore_file)!r} is not inside a run folder: "
            f"{run} has neither {RUN_CONFIG} nor config.pkl."
        )
    elif not trust_run:
        raise CollabError(
            f"run {run} has no {RUN_CONFIG}, only BenchMARL's config.pkl, a pickle: loading it "
            "can run any code its author put in it. If you trust whoever made this run, pass "
            f"{TRUST_FLAG} to load it as BenchMARL would."
        )
    else:
        parts = _unpickle_components(run / "config.pkl")
        trusted = True
    experiment_config = parts["config"]
    experiment_config.restore_file = str(restore)
    experiment_config.save_folder = str(run.parent)  # the run goes on in its own folder
    for key, value in (patch or {}).items():
        if not hasattr(experiment_config, key):
            raise CollabError(f"experiment.{key} is not a BenchMARL experiment setting.")
        setattr(experiment_config, key, value)
    # Checked and loaded before anything is built, so that a damaged checkpoint writes nothing.
    restored = load_checkpoint(
        restore, map_location=experiment_config.restore_map_location, trust_run=trusted
    )
    return CollabExperiment(**parts, trust_run=trusted, read_only=read_only, restored=restored)


def _unpickle_components(config_file: Path) -> dict[str, Any]:
    """What BenchMARL's ``config.pkl`` holds, in the order ``Experiment`` pickles it. Only for
    runs whose author the user trusts (``--trust-run``)."""
    try:
        with open(config_file, "rb") as f:
            task, task_config, algorithm_config, model_config, seed, experiment_config = (
                pickle.load(f) for _ in range(6)
            )
            critic_model_config, callbacks = pickle.load(f), pickle.load(f)
    except (pickle.UnpicklingError, EOFError, AttributeError, ImportError, ValueError) as err:
        raise CollabError(
            f"{config_file} is unreadable ({type(err).__name__}: {err}); the run folder is "
            "damaged or was written by another version: train it again."
        ) from err
    task.config = task_config
    return {
        "task": task,
        "algorithm_config": algorithm_config,
        "model_config": model_config,
        "critic_model_config": critic_model_config,
        "seed": seed,
        "config": experiment_config,
        "callbacks": callbacks,
    }


def _restore(restore_file: str, spec: TrainSpec, *, trust_run: bool) -> CollabExperiment:
    """Rebuild the run of ``restore_file`` to go on training it.

    The run's own config comes from its folder (:func:`load_run`); ``experiment.*`` overrides
    patch it. Its csv rows and coalition updates after the checkpoint are dropped and its
    marl-eval json evaluations up to the checkpoint are kept (see
    :mod:`collabmarl.experiment.resume`), so that the resumed run logs every iteration once.
    """
    keys = [o.split("=", 1)[0] for o in spec.overrides if o.startswith("experiment.")]
    names = [k.removeprefix("experiment.") for k in keys]
    patch = {k: spec.cfg.experiment[k] for k in names if k != "restore_file"}
    experiment = load_run(restore_file, patch=patch, trust_run=trust_run)
    run_folder = Path(experiment.folder_name)
    truncate_scalars(run_folder, experiment.n_iters_performed)  # restored from the checkpoint
    truncate_coalitions(run_folder, experiment.n_iters_performed)
    record_versions(run_folder, iteration=experiment.n_iters_performed, threads=spec.cfg.threads)
    history = read_json_history(run_folder)
    if history is not None:
        restore_json_history(experiment, history)
    return experiment


def _with_run_choices(overrides: Sequence[str], *, trust_run: bool) -> list[str]:
    """``experiment.restore_file=CKPT`` alone is enough: a restored run's config is its own, so
    its task and algorithm are taken from its ``collab_config.yaml`` when not given."""
    restore = [o.split("=", 1)[1] for o in overrides if o.startswith("experiment.restore_file=")]
    given = any(o.startswith(("algorithm=", "task=")) for o in overrides)
    folder = Path(restore[-1]).resolve().parent.parent if restore and restore[-1] else None
    if folder is None or given or not (folder / RUN_CONFIG).is_file():
        return list(overrides)
    _, task_name, algorithm = _read_run_config(folder, trust_run=trust_run)
    return [f"algorithm={algorithm}", f"task={task_name}", *overrides]


def set_threads(threads: Any) -> None:
    """Set torch's intra-op threads, checking the value first."""
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise CollabError(f"threads={threads!r} must be a positive integer, e.g. threads=1.")
    torch.set_num_threads(threads)


def train(overrides: Sequence[str], *, trust_run: bool = False) -> CollabExperiment:
    """``collab train``: compose, build and run one experiment; returns it after the run.

    Raises:
        Preempted: after a SIGTERM, once the iteration in progress is checkpointed.
        DiskFull: when the disk fills, also under a writer that is not ours (its ``ENOSPC``
            OSError, :func:`~collabmarl.atomic.find_disk_full`); the run resumes from its last
            whole checkpoint.
    """
    overrides = _with_run_choices(overrides, trust_run=trust_run)
    spec = compose_config(overrides)
    try:
        experiment = build_experiment(spec, trust_run=trust_run)
        with preemptible(experiment):
            experiment.run()
    except Exception as err:
        full = find_disk_full(err, spec.cfg.experiment.save_folder or "outputs")
        if full is None:
            raise
        raise DiskFull(f"{full} The run resumes from its last whole checkpoint.") from None
    return experiment
