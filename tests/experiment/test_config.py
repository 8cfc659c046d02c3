import dataclasses

import pytest
from omegaconf import OmegaConf

from collabmarl.experiment.build import coalition_config, compose_config
from collabmarl.experiment.task import default_layout
from collabmarl.labeling import CoalitionConfig
from collabmarl.scenarios.registry import task_configs

PAPER_TASKS = ["vmas/balance", "vmas/discovery", "vmas/passage", "vmas/wheel", "vmas/football"]


def base(*extra):
    return compose_config(["algorithm=mappo", "task=vmas/balance", *extra])


def test_yaml_twin_matches_dataclass_defaults():
    yaml_values = OmegaConf.to_container(base().cfg.coalition)
    defaults = {
        f.name: f.default for f in dataclasses.fields(CoalitionConfig) if not f.name.startswith("_")
    }
    assert yaml_values == defaults


@pytest.mark.parametrize(
    ("group", "name"),
    [("none", "mappo"), ("c", "c-mappo"), ("a", "a-mappo"), ("ca", "ca-mappo"), ("id", "id-mappo")],
)
def test_coalition_groups_give_variant_names(group, name):
    coalition = coalition_config(base(f"coalition={group}").cfg)
    if coalition.layout == "auto":
        coalition = dataclasses.replace(coalition, layout=default_layout("vmas/balance")[0])
    assert coalition.algorithm_name("mappo") == name


@pytest.mark.parametrize("task", PAPER_TASKS)
def test_every_paper_task_has_a_reasoned_default(task):
    from collabmarl.experiment.task import n_agents_per_group
    from collabmarl.labeling import resolve_labels
    from collabmarl.labeling.spec import parse_layout

    layout, reason = default_layout(task)
    config = dict(task_configs()[task].get_from_yaml().config)
    ((group, n),) = n_agents_per_group(task, config).items()
    labels = resolve_labels(parse_layout(layout), n, group=group)
    # a structure the label can express: more than one coalition, fewer than one per agent
    assert 2 <= len(set(labels.tolist())) < n, (task, layout, labels)
    assert reason.strip() and not reason.lower().startswith(("todo", "tbd"))


@pytest.mark.parametrize("preset", ["paper", "cpu", "smoke"])
def test_presets_compose(preset):
    cfg = base(f"experiment={preset}").cfg
    assert cfg.experiment.loggers == ["csv"]
    if preset == "paper":
        assert cfg.experiment.max_n_frames == 3_000_000


def test_hydra_overrides_reach_benchmarl_groups():
    spec = base("experiment=smoke", "experiment.lr=0.001", "model.num_cells=[8]", "seed=3")
    assert spec.cfg.experiment.lr == 0.001
    assert list(spec.cfg.model.num_cells) == [8]
    assert spec.cfg.seed == 3
