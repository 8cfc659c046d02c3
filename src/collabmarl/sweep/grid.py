"""A sweep is data: a grid spec (YAML) expanded into a list of runs, each with a stable id.

A grid is the product tasks x algorithms x variants x seeds on one experiment preset, plus
overrides for every run and per task. Each run is a plain list of ``collab train`` overrides.
Its id is derived from the overrides that change its results, so a rerun of the same grid finds
the same folders. Execution settings (checkpoint interval, CPUs, GPUs) are not part of the id.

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
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from collabmarl.errors import CollabError

__all__ = ["GridSpec", "Variant", "RunSpec", "expand", "load_grid", "named_grids"]

COALITION_GROUPS = ("none", "c", "a", "ca", "id")
_PREFIX = {"none": "", "c": "c-", "a": "a-", "ca": "ca-", "id": "id-"}


@dataclass(frozen=True)
class Variant:
    """One coalition variant: a ``coalition=`` group and optional ``coalition.*`` settings."""

    group: str = "c"
    """The coalition config group: ``none``, ``c``, ``a``, ``ca`` or ``id``."""
    settings: tuple[tuple[str, Any], ...] = ()
    """``coalition.KEY=VALUE`` pairs, e.g. ``(("layout", "contiguous:2"),)``."""
    name: str | None = None
    """The algorithm name in the run id and in every output (``coalition.name``), with
    ``{algorithm}`` standing for the algorithm, e.g. ``c3-{algorithm}``; None derives it from the
    group (``c-mappo``)."""

    def __post_init__(self) -> None:
        if self.name is not None and "{algorithm}" not in self.name:
            raise CollabError(
                f"variant name={self.name!r} must contain {{algorithm}}, e.g. "
                f"{self.name}-{{algorithm}}, so that each algorithm's outputs get their own name."
            )
        if self.group not in COALITION_GROUPS:
            raise CollabError(
                f"variant coalition={self.group!r} is not a coalition group; "
                f"use one of {', '.join(COALITION_GROUPS)}."
            )

    @classmethod
    def parse(cls, value: str | Mapping[str, Any]) -> Variant:
        """A variant from YAML: ``"ca"``, or a mapping such as
        ``{coalition: c, layout: contiguous:3, name: "c3-{algorithm}"}``."""
        if isinstance(value, str):
            return cls(group=value)
        if not isinstance(value, Mapping):
            raise CollabError(
                f"variant {value!r} must be a coalition group name or a mapping such as "
                "{coalition: c, layout: contiguous:3}."
            )
        values = dict(value)
        group = str(values.pop("coalition", "c"))
        name = values.pop("name", None)
        return cls(group=group, settings=tuple(sorted(values.items())), name=name)

    def overrides(self, algorithm: str) -> tuple[str, ...]:
        """The Hydra overrides that select this variant for ``algorithm``."""
        named = () if self.name is None else (f"coalition.name={self.algorithm_name(algorithm)}",)
        settings = tuple(f"coalition.{k}={_hydra_value(v)}" for k, v in self.settings)
        return (f"coalition={self.group}", *settings, *named)

    def algorithm_name(self, algorithm: str) -> str:
        """The name the run's outputs carry, e.g. ``c-mappo``."""
        if self.name is not None:
            return self.name.format(algorithm=algorithm)
        return f"{_PREFIX[self.group]}{algorithm}"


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
    overrides: list[str] = field(default_factory=list)
    """Hydra overrides for every run, e.g. ``experiment.max_n_frames=60000``."""
    task_overrides: dict[str, list[str]] = field(default_factory=dict)
    """Extra overrides per task, e.g. ``{"vmas/passage": ["task.max_steps=100"]}``."""
    checkpoint_interval: int | None = None
    """Frames between checkpoints (a multiple of the frames per batch); None keeps the preset's."""
    num_cpus: float = 1.0
    """CPUs each run asks Ray for; torch threads follow it."""
    num_gpus: float = 0.0
    """GPUs each run asks Ray for; above zero, training and sampling go to ``cuda``."""
    name: str = "grid"
    """A name for display."""

    def __post_init__(self) -> None:
        for key in ("tasks", "algorithms", "variants", "seeds"):
            values = getattr(self, key)
            if isinstance(values, str | int) or not values:
                raise CollabError(
                    f"grid {key}={values!r} must be a non-empty list, e.g. {key}: [...]."
                )
        for task in self.tasks:
            if "/" not in task:
                raise CollabError(f"grid task {task!r} needs its environment, e.g. vmas/{task}.")
        for seed in self.seeds:
            if isinstance(seed, bool) or not isinstance(seed, int):
                raise CollabError(f"grid seed {seed!r} must be an integer.")
        unknown = set(self.task_overrides) - set(self.tasks)
        if unknown:
            raise CollabError(
                f"grid task_overrides names {sorted(unknown)[0]!r}, which is not in tasks "
                f"{self.tasks}."
            )
        if self.checkpoint_interval is not None and self.checkpoint_interval < 0:
            raise CollabError(
                f"grid checkpoint_interval={self.checkpoint_interval} must be >= 0 frames."
            )
        if self.num_cpus <= 0 or self.num_gpus < 0:
            raise CollabError(
                f"grid num_cpus={self.num_cpus}, num_gpus={self.num_gpus}: num_cpus must be "
                "> 0 and num_gpus >= 0."
            )
        self.variants = [
            Variant.parse(v) if not isinstance(v, Variant) else v for v in self.variants
        ]

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> GridSpec:
        """A grid from a parsed YAML mapping; unknown keys are an error."""
        if not isinstance(data, Mapping):
            raise CollabError(f"a grid must be a YAML mapping, got {type(data).__name__}.")
        known = set(cls.__dataclass_fields__) | {"resources"}
        unknown = set(data) - known
        if unknown:
            raise CollabError(
                f"grid key {sorted(unknown)[0]!r} is unknown; valid keys: "
                f"{', '.join(sorted(known))}."
            )
        values = dict(data)
        resources_ = values.pop("resources", None)
        if resources_ is not None:
            values.update(resources_)
        return cls(**values)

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
    if grid.num_gpus > 0:
        execution += ["experiment.sampling_device=cuda", "experiment.train_device=cuda"]
    for task in grid.tasks:
        for algorithm in grid.algorithms:
            for seed in grid.seeds:
                for variant in grid.variants:
                    overrides = (
                        f"algorithm={algorithm}",
                        f"task={task}",
                        f"experiment={grid.experiment}",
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
    ids = [r.run_id for r in runs]
    duplicates = sorted({i for i in ids if ids.count(i) > 1})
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
        text = path.read_text()
    else:
        if str(source) not in named_grids():
            raise CollabError(
                f"grid {str(source)!r} is neither a YAML file nor a shipped grid "
                f"({', '.join(named_grids())})."
            )
        text = (resources.files("collabmarl.conf") / "grid" / f"{source}.yaml").read_text()
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise CollabError(f"grid {str(source)!r} is not valid YAML: {err}") from err
    return GridSpec.from_dict(data)


def _hydra_value(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, list | tuple):
        return "[" + ",".join(_hydra_value(v) for v in value) + "]"
    if value is None:
        return "null"
    return str(value)
