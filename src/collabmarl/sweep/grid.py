"""A sweep is data: a grid spec (YAML) expanded into a list of runs, each with a stable id.

A grid is the product tasks x algorithms x variants x seeds on one experiment preset (or one per
algorithm family), plus overrides for every run and per task. Each run is a plain list of
``collab train`` overrides. Its id is derived from the overrides that change its results, so a
rerun of the same grid finds the same folders. Execution settings (checkpoint interval, CPUs,
GPUs) are not part of the id.

>>> grid = GridSpec(tasks=["vmas/balance"], algorithms=["mappo"], variants=["none", "c"],
...                 seeds=[0], experiment="smoke")
>>> [run.name for run in expand(grid)]
['mappo_balance_s0', 'c-mappo_balance_s0']
>>> expand(grid)[1].overrides
('algorithm=mappo', 'task=vmas/balance', 'experiment=smoke', 'seed=0', 'coalition=c')
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections import Counter
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from collabmarl.errors import CollabError, brief
from collabmarl.labeling.config import CoalitionConfig, coalition_groups

__all__ = ["GridSpec", "Variant", "RunSpec", "expand", "load_grid", "named_grids"]

_SETTINGS = ("layout", "encoding", "label", "aggregate")
_NESTED = ("dynamic",)
"""Settings that are blocks: a variant sets their fields as ``dynamic.interval`` (or nested,
``dynamic: {interval: 5}``)."""
# Names become folder names and Hydra overrides: no "/", "..", spaces, "=" or quotes.
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+-]{0,99}")
_TASK = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+-]{0,99}(/[A-Za-z0-9_][A-Za-z0-9_.+-]{0,99})+")
MAX_RESOURCES = 1024
"""Most CPUs or GPUs one run may ask for."""
KEEP_CHECKPOINTS = ("all", "final", "none")
"""The named values of a grid's ``keep_checkpoints``; a list of frames is the other kind."""
MAX_GRID_BYTES = 1_000_000
"""Largest grid file read; a grid is a short YAML file."""
MAX_DEPTH = 32
"""Deepest nesting of ``[`` and ``{`` in a grid file (PyYAML takes seconds on thousands)."""


@dataclass(frozen=True)
class Variant:
    """One coalition variant: a ``coalition=`` group and optional ``coalition.*`` settings."""

    group: str = "c"
    """The coalition config group: ``none``, ``c``, ``a``, ``ca``, ``id``, ``se`` or
    ``shuffle``."""
    settings: tuple[tuple[str, Any], ...] = ()
    """``coalition.KEY=VALUE`` pairs, e.g. ``(("layout", "contiguous:2"),)`` or
    ``(("dynamic.interval", 5),)``."""
    name: str | None = None
    """The algorithm name in the run id and in every output (``coalition.name``), with
    ``{algorithm}`` standing for the algorithm, e.g. ``c3-{algorithm}``; None derives it from the
    group (``c-mappo``)."""

    def __post_init__(self) -> None:
        if self.name is not None and (
            not isinstance(self.name, str) or "{algorithm}" not in self.name
        ):
            raise CollabError(
                f"variant name={brief(self.name)} must contain {{algorithm}}, e.g. "
                f"{self.name}-{{algorithm}}, so that each algorithm's outputs get their own name."
            )
        if self.name is not None:
            try:
                example = self.name.format(algorithm="mappo")
            except (IndexError, KeyError, ValueError) as err:
                raise CollabError(
                    f"variant name={brief(self.name)} is not a template with only "
                    f"{{algorithm}} in braces ({err!r}), e.g. c3-{{algorithm}}."
                ) from None
            if not _NAME.fullmatch(example):
                raise CollabError(
                    f"variant name={brief(self.name)} gives {brief(example)} for mappo; names "
                    "use letters, digits and _ . + - only, e.g. c3-{algorithm}."
                )
        if self.group not in coalition_groups():
            raise CollabError(
                f"variant coalition={brief(self.group)} is not a coalition group; "
                f"use one of {', '.join(coalition_groups())}."
            )
        keys = [k for k, _ in self.settings]
        unknown = [
            k
            for k in keys
            if k not in _SETTINGS and not (isinstance(k, str) and k.split(".")[0] in _NESTED)
        ]
        if unknown:
            raise CollabError(
                f"variant setting {unknown[0]!r} is not a coalition option; use "
                f"{', '.join(_SETTINGS)}, dynamic.<field> (and name)."
            )
        if self.settings:
            self.coalition()  # the same checks as collab train

    @classmethod
    def parse(cls, value: str | Mapping[str, Any]) -> Variant:
        """A variant from YAML: ``"ca"``, or a mapping such as
        ``{coalition: c, layout: contiguous:3, name: "c3-{algorithm}"}`` or
        ``{coalition: se, dynamic: {interval: 5}}``.

        >>> Variant.parse({"coalition": "se", "dynamic": {"graph": {"tau": 0.1}}}).settings
        (('dynamic.graph.tau', 0.1),)
        """
        if isinstance(value, str):
            return cls(group=value)
        if not isinstance(value, Mapping):
            raise CollabError(
                f"variant {value!r} must be a coalition group name or a mapping such as "
                "{coalition: c, layout: contiguous:3}."
            )
        values = dict(value)
        bad = [k for k in values if not isinstance(k, str)]
        if bad:
            raise CollabError(f"variant key {bad[0]!r} must be a name such as layout.")
        group = str(values.pop("coalition", "c"))
        name = values.pop("name", None)
        return cls(group=group, settings=tuple(sorted(_flat(values).items())), name=name)

    def overrides(self, algorithm: str) -> tuple[str, ...]:
        """The Hydra overrides that select this variant for ``algorithm``."""
        named = () if self.name is None else (f"coalition.name={self.algorithm_name(algorithm)}",)
        settings = tuple(f"coalition.{k}={_hydra_value(v)}" for k, v in self.settings)
        return (f"coalition={self.group}", *settings, *named)

    def algorithm_name(self, algorithm: str) -> str:
        """The name the run's outputs carry, e.g. ``c-mappo``."""
        if self.name is not None:
            return self.name.format(algorithm=algorithm)
        return self.coalition().algorithm_name(algorithm)

    def coalition(self) -> CoalitionConfig:
        """The coalition config that ``collab train`` composes for this variant, whose
        :meth:`~CoalitionConfig.algorithm_name` every output of the run carries."""
        return CoalitionConfig.from_group(self.group, **dict(self.settings))


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: its coordinates, its overrides and the resources it asks for."""

    task: str
    algorithm: str
    variant: str
    seed: int
    overrides: tuple[str, ...]
    """Overrides that define the run's results; the run id hashes exactly these."""
    execution: tuple[str, ...] = ()
    """Overrides that do not change results: checkpoint interval, devices, threads."""
    num_cpus: float = 1.0
    num_gpus: float = 0.0

    @property
    def name(self) -> str:
        """Readable part of the id: ``<variant-algorithm>_<task>_s<seed>``."""
        return f"{self.variant}_{self.task.rsplit('/', 1)[-1]}_s{self.seed}"

    @property
    def config_hash(self) -> str:
        """First 8 hex digits of the SHA-256 of the result-defining overrides."""
        return hashlib.sha256(json.dumps(list(self.overrides)).encode()).hexdigest()[:8]

    @property
    def run_id(self) -> str:
        """Stable id and folder name, e.g. ``c-mappo_balance_s0_1a2b3c4d``."""
        return f"{self.name}_{self.config_hash}"

    @property
    def threads(self) -> int:
        """Torch threads: the CPUs the run asks for, at least one."""
        return max(1, int(self.num_cpus))

    def train_overrides(self, save_folder: str | Path) -> list[str]:
        """Everything ``collab train`` needs to run this run into ``save_folder``."""
        return [
            *self.overrides,
            *self.execution,
            f"threads={self.threads}",
            f"experiment.save_folder={save_folder}",
        ]


@dataclass
class GridSpec:
    """A grid of runs: tasks x algorithms x variants x seeds on one experiment preset."""

    tasks: list[str]
    """BenchMARL task names, e.g. ``vmas/balance``."""
    algorithms: list[str]
    """BenchMARL algorithm names, e.g. ``mappo``."""
    variants: list[Any] = field(default_factory=lambda: ["none", "c"])
    """Coalition variants: group names or mappings (see :meth:`Variant.parse`)."""
    seeds: list[int] = field(default_factory=lambda: [0])
    """Seeds; every cell of the grid runs once per seed."""
    experiment: str = "cpu"
    """The experiment preset: ``paper``, ``cpu``, ``smoke`` or a BenchMARL one."""
    algorithm_experiments: dict[str, str] = field(default_factory=dict)
    """A preset per algorithm, in place of ``experiment`` for that algorithm's runs, e.g.
    ``{maddpg: cpu-offpolicy}`` for a family that needs other optimiser settings."""
    overrides: list[str] = field(default_factory=list)
    """Hydra overrides for every run, e.g. ``experiment.max_n_frames=60000``."""
    task_overrides: dict[str, list[str]] = field(default_factory=dict)
    """Extra overrides per task, e.g. ``{"vmas/passage": ["task.max_steps=100"]}``."""
    checkpoint_interval: int | None = None
    """Frames between checkpoints (a multiple of the frames per batch); None keeps the preset's."""
    evaluate_episodes: int | None = None
    """Once a run is trained, evaluate its final policy on this many deterministic episodes
    into ``collab_eval.json``, as ``collab evaluate --episodes N`` does; None leaves it to you."""
    keep_checkpoints: str | list[int] = "all"
    """What a finished run keeps of its checkpoints: ``all`` (what BenchMARL kept), ``final``
    (the newest), ``none`` (after the evaluation, so it needs ``evaluate_episodes``), or a list
    of frames, e.g. ``[180000, 480000, 960000]``: those and the final one, each evaluated
    with ``evaluate_episodes``, for a study of scores against budget (``collab report
    --budget``). A list takes the place of BenchMARL's rotation of checkpoints during the run
    (``keep_checkpoints_num``): a run deletes the others as it trains, keeping those frames and
    its newest. Each of its frames must be a multiple of ``checkpoint_interval``. A checkpoint
    of an off-policy algorithm holds its replay buffer (about 550 MB for QMIX on discovery
    under the cpu preset), so a large off-policy sweep needs ``final`` or ``none``."""
    num_cpus: float = 1.0
    """CPUs each run asks Ray for; torch threads follow it."""
    num_gpus: float = 0.0
    """GPUs each run asks Ray for; above zero, training and sampling go to ``cuda``."""
    name: str = "grid"
    """A name for display."""

    def __post_init__(self) -> None:
        for key in ("tasks", "algorithms", "variants", "seeds"):
            values = getattr(self, key)
            if not isinstance(values, list | tuple) or not values:
                raise CollabError(
                    f"grid {key}={brief(values)} must be a non-empty list, e.g. {key}: [...]."
                )
        for task in self.tasks:
            if isinstance(task, str) and "/" not in task:
                raise CollabError(f"grid task {task!r} needs its environment, e.g. vmas/{task}.")
            if not isinstance(task, str) or not _TASK.fullmatch(task):
                raise CollabError(
                    f"grid task {brief(task)} must be a name such as vmas/balance (letters, "
                    "digits and _ . + - around the /)."
                )
        for algorithm in self.algorithms:
            if not isinstance(algorithm, str) or not _NAME.fullmatch(algorithm):
                raise CollabError(
                    f"grid algorithm {brief(algorithm)} must be a name such as mappo (letters, "
                    "digits and _ . + -)."
                )
        for seed in self.seeds:
            if isinstance(seed, bool) or not isinstance(seed, int):
                raise CollabError(f"grid seed {brief(seed)} must be an integer.")
            if not 0 <= seed < 2**32:
                raise CollabError(f"grid seed {brief(seed)} must be between 0 and 2**32 - 1.")
        for key in ("experiment", "name"):
            value = getattr(self, key)
            if not isinstance(value, str) or not _NAME.fullmatch(value):
                raise CollabError(
                    f"grid {key}={brief(value)} must be a name such as cpu (letters, digits "
                    "and _ . + -)."
                )
        if not isinstance(self.algorithm_experiments, Mapping):
            raise CollabError(
                f"grid algorithm_experiments={brief(self.algorithm_experiments)} must be a "
                "mapping from algorithm to preset, e.g. {maddpg: cpu-offpolicy}."
            )
        for algorithm, preset in self.algorithm_experiments.items():
            if algorithm not in self.algorithms:
                raise CollabError(
                    f"grid algorithm_experiments names {brief(algorithm)}, which is not in "
                    f"algorithms {self.algorithms}."
                )
            if not isinstance(preset, str) or not _NAME.fullmatch(preset):
                raise CollabError(
                    f"grid algorithm_experiments[{algorithm!r}]={brief(preset)} must be a "
                    "preset name such as cpu-offpolicy."
                )
        _check_overrides(self.overrides, "overrides")
        if not isinstance(self.task_overrides, Mapping):
            raise CollabError(
                f"grid task_overrides={brief(self.task_overrides)} must be a mapping from task "
                'to overrides, e.g. {"vmas/passage": ["task.max_steps=100"]}.'
            )
        unknown = [t for t in self.task_overrides if t not in self.tasks]
        if unknown:
            raise CollabError(
                f"grid task_overrides names {brief(unknown[0])}, which is not in tasks "
                f"{self.tasks}."
            )
        for task, overrides in self.task_overrides.items():
            _check_overrides(overrides, f"task_overrides[{task!r}]")
        interval = self.checkpoint_interval
        if interval is not None and (isinstance(interval, bool) or not isinstance(interval, int)):
            raise CollabError(
                f"grid checkpoint_interval={brief(interval)} must be a whole number of frames, "
                "or null for the preset's."
            )
        if interval is not None and interval < 0:
            raise CollabError(f"grid checkpoint_interval={interval} must be >= 0 frames.")
        episodes = self.evaluate_episodes
        if episodes is not None and (
            isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1
        ):
            raise CollabError(
                f"grid evaluate_episodes={brief(episodes)} must be a positive number of "
                "episodes, e.g. 100, or null to evaluate yourself."
            )
        if isinstance(self.keep_checkpoints, list | tuple):
            self._check_kept_frames()
        elif self.keep_checkpoints not in KEEP_CHECKPOINTS:
            raise CollabError(
                f"grid keep_checkpoints={brief(self.keep_checkpoints)} must be one of "
                f"{', '.join(KEEP_CHECKPOINTS)}, or a list of frames such as [180000, 480000]."
            )
        if self.keep_checkpoints == "none" and episodes is None:
            raise CollabError(
                "grid keep_checkpoints=none would delete the final policy unevaluated; set "
                "evaluate_episodes (e.g. 100) or keep the final checkpoint (keep_checkpoints: "
                "final)."
            )
        for key in ("num_cpus", "num_gpus"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise CollabError(f"grid {key}={brief(value)} must be a number.")
            if not math.isfinite(value) or value > MAX_RESOURCES:
                raise CollabError(
                    f"grid {key}={value} must be a finite number up to {MAX_RESOURCES}."
                )
        if self.num_cpus <= 0 or self.num_gpus < 0:
            raise CollabError(
                f"grid num_cpus={self.num_cpus}, num_gpus={self.num_gpus}: num_cpus must be "
                "> 0 and num_gpus >= 0."
            )
        self.variants = [
            Variant.parse(v) if not isinstance(v, Variant) else v for v in self.variants
        ]

    def _check_kept_frames(self) -> None:
        given: list[Any] = list(self.keep_checkpoints)
        interval = self.checkpoint_interval
        bad = [f for f in given if isinstance(f, bool) or not isinstance(f, int) or f <= 0]
        frames: list[int] = given
        if not frames or bad:
            raise CollabError(
                f"grid keep_checkpoints={brief(self.keep_checkpoints)}: a list must hold "
                "positive whole numbers of frames, e.g. [180000, 480000, 960000]."
            )
        if not interval:
            raise CollabError(
                f"grid keep_checkpoints={brief(frames)} needs checkpoint_interval, so that a "
                "checkpoint is written at each of those frames (e.g. checkpoint_interval: 60000)."
            )
        off = [f for f in frames if f % interval]
        if off:
            raise CollabError(
                f"grid keep_checkpoints: {off[0]} frames is not a multiple of checkpoint_interval "
                f"{interval}, so no checkpoint is written there; use multiples of {interval}."
            )
        self.keep_checkpoints = sorted(set(frames))

    @property
    def kept_frames(self) -> tuple[int, ...]:
        """The frames of ``keep_checkpoints`` when it is a list, else ()."""
        return tuple(self.keep_checkpoints) if isinstance(self.keep_checkpoints, list) else ()

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> GridSpec:
        """A grid from a parsed YAML mapping; unknown keys are an error."""
        if not isinstance(data, Mapping):
            raise CollabError(f"a grid must be a YAML mapping, got {type(data).__name__}.")
        known = set(cls.__dataclass_fields__) | {"resources"}
        unknown = sorted(brief(k) for k in data if k not in known)
        if unknown:
            raise CollabError(
                f"grid key {unknown[0]} is unknown; valid keys: {', '.join(sorted(known))}."
            )
        missing = [k for k in ("tasks", "algorithms") if k not in data]
        if missing:
            raise CollabError(f"grid needs {missing[0]}: [...]; it has {sorted(data)}.")
        values = dict(data)
        resources_ = values.pop("resources", None)
        if resources_ is not None:
            if not isinstance(resources_, Mapping) or set(resources_) - {"num_cpus", "num_gpus"}:
                raise CollabError(
                    f"grid resources={brief(resources_)} must be a mapping with num_cpus "
                    "and/or num_gpus, e.g. {num_cpus: 1, num_gpus: 0}."
                )
            values.update(resources_)
        return cls(**values)

    def preset(self, algorithm: str) -> str:
        """The experiment preset of ``algorithm``'s runs."""
        return self.algorithm_experiments.get(algorithm, self.experiment)

    def to_dict(self) -> dict[str, Any]:
        """Plain data, the inverse of :meth:`from_dict` (variants as mappings)."""
        data = asdict(self)
        data["variants"] = [
            {"coalition": v.group, **dict(v.settings), **({"name": v.name} if v.name else {})}
            for v in self.variants
        ]
        return data


def expand(grid: GridSpec) -> list[RunSpec]:
    """All runs of a grid, ordered task, algorithm, seed, variant, so that the variants of one
    cell finish close together. Duplicate run ids are an error."""
    runs = []
    execution = []
    if grid.checkpoint_interval is not None:
        execution.append(f"experiment.checkpoint_interval={grid.checkpoint_interval}")
    if grid.kept_frames:  # BenchMARL keeps the newest 3; the worker prunes to the list
        execution.append("experiment.keep_checkpoints_num=null")
    if grid.num_gpus > 0:
        execution += ["experiment.sampling_device=cuda", "experiment.train_device=cuda"]
    for task in grid.tasks:
        for algorithm in grid.algorithms:
            for seed in grid.seeds:
                for variant in grid.variants:
                    overrides = (
                        f"algorithm={algorithm}",
                        f"task={task}",
                        f"experiment={grid.preset(algorithm)}",
                        f"seed={seed}",
                        *variant.overrides(algorithm),
                        *grid.overrides,
                        *grid.task_overrides.get(task, []),
                    )
                    runs.append(
                        RunSpec(
                            task=task,
                            algorithm=algorithm,
                            variant=variant.algorithm_name(algorithm),
                            seed=seed,
                            overrides=overrides,
                            execution=tuple(execution),
                            num_cpus=grid.num_cpus,
                            num_gpus=grid.num_gpus,
                        )
                    )
    # A count per id, not ids.count(i) per id: that was quadratic, a second at 10,000 runs.
    duplicates = sorted(i for i, n in Counter(r.run_id for r in runs).items() if n > 1)
    if duplicates:
        raise CollabError(
            f"grid gives run {duplicates[0]!r} more than once; make tasks, algorithms, variants "
            "and seeds unique."
        )
    return runs


def named_grids() -> list[str]:
    """Grids shipped with the package (``collabmarl/conf/grid/*.yaml``)."""
    folder = resources.files("collabmarl.conf") / "grid"
    return sorted(
        p.name.removesuffix(".yaml") for p in folder.iterdir() if p.name.endswith(".yaml")
    )


def load_grid(source: str | Path) -> GridSpec:
    """A grid from a YAML file, or by name from the shipped grids (``paper``, ``paper-cpu``,
    ``smoke``).

    >>> load_grid("smoke").experiment
    'smoke'
    """
    path = Path(source)
    if path.suffix in (".yaml", ".yml") or path.is_file():
        if not path.is_file():
            raise CollabError(f"grid file {str(source)!r} does not exist.")
        if path.stat().st_size > MAX_GRID_BYTES:
            raise CollabError(
                f"grid file {str(source)!r} has {path.stat().st_size:,} bytes; a grid is a short "
                f"YAML file (at most {MAX_GRID_BYTES:,} bytes)."
            )
        try:
            text = path.read_bytes().decode("utf-8")
        except UnicodeDecodeError as err:
            raise CollabError(f"grid {str(source)!r} is not UTF-8 text ({err}).") from None
    else:
        if str(source) not in named_grids():
            raise CollabError(
                f"grid {str(source)!r} is neither a YAML file nor a shipped grid "
                f"({', '.join(named_grids())})."
            )
        text = (resources.files("collabmarl.conf") / "grid" / f"{source}.yaml").read_text()
    depth = _bracket_depth(text)
    if depth > MAX_DEPTH:
        raise CollabError(
            f"grid {str(source)!r} is not valid YAML for a grid: brackets nest {depth} deep "
            f"(at most {MAX_DEPTH})."
        )
    try:
        data = yaml.safe_load(text)  # safe: no !!python/... tags, no code runs
    except yaml.YAMLError as err:
        raise CollabError(f"grid {str(source)!r} is not valid YAML: {err}") from err
    except RecursionError:
        raise CollabError(f"grid {str(source)!r} is not valid YAML: nested too deeply.") from None
    if data is None:
        raise CollabError(
            f"grid {str(source)!r} is empty; a grid needs at least tasks: [...] and "
            "algorithms: [...]."
        )
    return GridSpec.from_dict(data)


def _bracket_depth(text: str) -> int:
    """Deepest nesting of ``[``/``{`` over ``]``/``}`` (quotes are not parsed: an upper bound)."""
    depth = deepest = 0
    for char in text:
        if char in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif char in "]}":
            depth = max(depth - 1, 0)
    return deepest


def _check_overrides(overrides: Any, where: str) -> None:
    """Hydra overrides: a list of ``KEY=VALUE`` (or ``~KEY``) strings."""
    if not isinstance(overrides, list | tuple):
        raise CollabError(
            f"grid {where}={brief(overrides)} must be a list of KEY=VALUE strings, e.g. "
            "[experiment.max_n_frames=60000]."
        )
    for override in overrides:
        if not isinstance(override, str) or not ("=" in override or override.startswith("~")):
            raise CollabError(
                f"grid {where} entry {brief(override)} must be a KEY=VALUE string such as "
                "experiment.max_n_frames=60000."
            )


def _flat(values: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mappings as dotted keys: ``{dynamic: {interval: 5}}`` -> ``{dynamic.interval: 5}``."""
    flat: dict[str, Any] = {}
    for key, value in values.items():
        if isinstance(value, Mapping):
            flat.update(_flat(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def _hydra_value(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, list | tuple):
        return "[" + ",".join(_hydra_value(v) for v in value) + "]"
    if value is None:
        return "null"
    return str(value)
