import dataclasses

import pytest
from omegaconf import OmegaConf

from collabmarl.experiment.build import coalition_config, compose_config
from collabmarl.experiment.task import default_layout
from collabmarl.labeling import CoalitionConfig, DynamicConfig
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
    [
        ("none", "mappo"), ("c", "c-mappo"), ("a", "a-mappo"), ("ca", "ca-mappo"),
        ("id", "id-mappo"), ("se", "se-mappo"), ("shuffle", "shuffle-mappo"),
    ],
)  # fmt: skip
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


@pytest.mark.parametrize("preset", ["paper", "cpu", "cpu-offpolicy", "smoke"])
def test_presets_compose(preset):
    cfg = base(f"experiment={preset}").cfg
    assert cfg.experiment.loggers == ["csv"]
    if preset == "paper":
        assert cfg.experiment.max_n_frames == 3_000_000


def test_cpu_offpolicy_is_cpu_with_the_tuned_optimiser_settings():
    """The frozen preset composes to exactly the stage-3 candidate it was chosen from."""
    frozen = base("algorithm=maddpg", "experiment=cpu-offpolicy").cfg.experiment
    tuned = base("algorithm=maddpg", "experiment=cpu", "experiment.lr=0.001",
                 "experiment.off_policy_n_optimizer_steps=500").cfg.experiment  # fmt: skip
    assert OmegaConf.to_container(frozen) == OmegaConf.to_container(tuned)
    assert (
        frozen.off_policy_n_optimizer_steps
        != base("experiment=cpu").cfg.experiment.off_policy_n_optimizer_steps
    )


def test_hydra_overrides_reach_benchmarl_groups():
    spec = base("experiment=smoke", "experiment.lr=0.001", "model.num_cells=[8]", "seed=3")
    assert spec.cfg.experiment.lr == 0.001
    assert list(spec.cfg.model.num_cells) == [8]
    assert spec.cfg.seed == 3


def test_dynamic_groups_mirror_dynamic_config():
    se = OmegaConf.to_container(base("coalition=se").cfg.coalition)
    shuffle = OmegaConf.to_container(base("coalition=shuffle").cfg.coalition)
    assert se["layout"] == "se" and shuffle["layout"] == "shuffle"
    assert se["dynamic"] == shuffle["dynamic"] == dataclasses.asdict(DynamicConfig())
    assert coalition_config(base("coalition.layout=se").cfg).dynamic == DynamicConfig()


def test_dynamic_settings_compose_through_hydra():
    spec = base("coalition=se", "coalition.dynamic.interval=5", "coalition.dynamic.graph.tau=0.1")
    dynamic = coalition_config(spec.cfg).dynamic_config
    assert (dynamic.interval, dynamic.graph.tau, dynamic.graph.window) == (5, 0.1, 25)


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        (
            ["coalition.dynamic.max_coalitions=0"],
            r"max_coalitions=0 must be an integer of at least",
        ),
        (["coalition.dynamic.interval=0"], r"coalition.dynamic.interval=0 must be an integer"),
        (["coalition.dynamic.graph.tau=-0.5"], r"coalition.dynamic.graph.tau=-0.5 must be finite"),
        (["coalition.dynamic.steps=10"], r"window=25 is longer than the rollout's 10 steps \(coal"),
        (["task.max_steps=20"], r"window=25 is longer than the rollout's 20 steps \(the task's"),
        (
            ["coalition.dynamic.start=contiguous:3", "coalition.dynamic.max_coalitions=2"],
            r"start='contiguous:3' gives label 2 for group 'agents', but .*allows labels 0..1",
        ),
        (["coalition.dynamic.start=se"], r"start='se' is not a static layout"),
        (
            ["task=pettingzoo/simple_spread"],
            r"layout=se relabels during training from the VMAS state, and "
            r"task='pettingzoo/simple_spread' is not a VMAS task",
        ),
    ],
)
def test_bad_dynamic_settings_stop_before_any_env(tmp_path, monkeypatch, overrides, match):
    from torchrl.envs.libs.vmas import VmasEnv

    from collabmarl.errors import CollabError
    from collabmarl.experiment.build import build_experiment

    def no_env(*args, **kwargs):
        raise AssertionError("an env was built")

    monkeypatch.setattr(VmasEnv, "__init__", no_env)
    task = [o for o in overrides if o.startswith("task=")] or ["task=vmas/balance"]
    rest = [o for o in overrides if not o.startswith("task=")]
    spec = compose_config(
        ["algorithm=mappo", *task, "coalition=se", *rest, f"experiment.save_folder={tmp_path}"]
    )
    with pytest.raises(CollabError, match=match):
        build_experiment(spec)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("settings", "match"),
    [
        ({"layout": "contiguous:2", "dynamic": {"interval": 5}}, r"dynamic is set but .*static"),
        ({"layout": "se", "dynamic": {"every": 3}}, r"coalition.dynamic.every is not a dynamic"),
        ({"layout": "se", "dynamic": {"graph": {"taus": 1}}}, r"graph.taus is not a graph opt"),
    ],
)
def test_bad_dynamic_blocks_name_the_key(settings, match):
    from collabmarl.errors import CollabError

    with pytest.raises(CollabError, match=match):
        CoalitionConfig(**settings)
