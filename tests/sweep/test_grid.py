"""Grid specs: expansion, stable ids, shipped grids, and every error message."""

from __future__ import annotations

import pytest

from collabmarl.errors import CollabError
from collabmarl.sweep.grid import GridSpec, Variant, expand, load_grid, named_grids


def small(**changes) -> GridSpec:
    values = dict(
        tasks=["vmas/balance", "vmas/wheel"],
        algorithms=["mappo", "qmix"],
        variants=["none", "c"],
        seeds=[0, 1],
        experiment="smoke",
    )
    values.update(changes)
    return GridSpec(**values)


def test_expansion_is_the_full_product_in_a_fixed_order():
    runs = expand(small())
    assert len(runs) == 2 * 2 * 2 * 2
    cells = [(r.task, r.algorithm, r.seed, r.variant) for r in runs]
    assert len(set(cells)) == len(cells)
    assert cells[:3] == [
        ("vmas/balance", "mappo", 0, "mappo"),
        ("vmas/balance", "mappo", 0, "c-mappo"),
        ("vmas/balance", "mappo", 1, "mappo"),
    ]
    assert len({r.run_id for r in runs}) == len(runs)


def test_run_ids_are_stable_and_follow_results_not_execution():
    ids = [r.run_id for r in expand(small())]
    assert ids == [r.run_id for r in expand(small())]
    # checkpoints, evaluation, CPUs and GPUs do not change what a run computes: same ids
    same = expand(
        small(
            checkpoint_interval=400,
            num_cpus=2,
            num_gpus=0.5,
            evaluate_episodes=100,
            keep_checkpoints="none",
        )  # fmt: skip
    )
    assert [r.run_id for r in same] == ids
    assert same[0].threads == 2 and "experiment.train_device=cuda" in same[0].execution
    # an override that changes results changes every id, and keeps the readable part
    other = expand(small(overrides=["experiment.lr=0.001"]))
    assert all(a.run_id != b for a, b in zip(other, ids, strict=True))
    assert [r.name for r in other] == [i.rsplit("_", 1)[0] for i in ids]


def test_task_overrides_reach_only_their_task():
    runs = expand(small(task_overrides={"vmas/wheel": ["task.max_steps=25"]}))
    for run in runs:
        assert ("task.max_steps=25" in run.overrides) == (run.task == "vmas/wheel")


def test_a_preset_per_algorithm_changes_only_that_algorithms_runs():
    base = expand(small())
    mixed = expand(small(algorithm_experiments={"mappo": "cpu-offpolicy"}))
    for before, after in zip(base, mixed, strict=True):
        mine = before.algorithm == "mappo"
        assert ("experiment=cpu-offpolicy" in after.overrides) == mine
        assert (after.run_id == before.run_id) == (not mine)  # the others keep their ids


def test_variant_mapping_gives_coalition_overrides_and_name():
    variant = Variant.parse({"coalition": "c", "layout": [0, 0, 1, 1], "label": False})
    assert variant.overrides("mappo") == (
        "coalition=c",
        "coalition.label=false",
        "coalition.layout=[0,0,1,1]",
    )
    assert variant.algorithm_name("mappo") == "mappo"  # no label, no aggregate: plain MAPPO
    named = Variant.parse({"coalition": "id", "name": "id1-{algorithm}"})
    assert named.algorithm_name("qmix") == "id1-qmix"
    assert named.overrides("qmix") == ("coalition=id", "coalition.name=id1-qmix")
    with pytest.raises(CollabError, match=r"variant name='id1' must contain \{algorithm\}"):
        Variant.parse({"coalition": "id", "name": "id1"})


def test_train_overrides_add_threads_and_folder():
    run = expand(small(num_cpus=1, checkpoint_interval=200))[0]
    overrides = run.train_overrides("/x/runs/id")
    assert overrides[: len(run.overrides)] == list(run.overrides)
    assert overrides[-3:] == [
        "experiment.checkpoint_interval=200",
        "threads=1",
        "experiment.save_folder=/x/runs/id",
    ]


@pytest.mark.parametrize(
    ("name", "size", "experiment"),
    [("smoke", 4, "smoke"), ("paper-cpu", 56, "cpu"), ("paper", 168, "paper")],
)
def test_shipped_grids(name, size, experiment):
    assert name in named_grids()
    grid = load_grid(name)
    assert len(expand(grid)) == size and grid.experiment == experiment


def test_paper_grids_are_the_same_cells():
    paper, cpu = load_grid("paper"), load_grid("paper-cpu")
    assert (paper.tasks, paper.algorithms, paper.variants) == (
        cpu.tasks,
        cpu.algorithms,
        cpu.variants,
    )
    assert len(paper.algorithms) == 7 and len(paper.tasks) == 4


def test_yaml_round_trip_keeps_ids(tmp_path):
    import yaml

    grid = small(variants=["none", {"coalition": "c", "layout": "contiguous:2"}])
    path = tmp_path / "g.yaml"
    path.write_text(yaml.safe_dump(grid.to_dict()))
    assert [r.run_id for r in expand(load_grid(path))] == [r.run_id for r in expand(grid)]


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"tasks": []}, r"grid tasks=\[\] must be a non-empty list"),
        ({"seeds": 3}, r"grid seeds=3 must be a non-empty list"),
        ({"tasks": ["balance"]}, r"grid task 'balance' needs its environment, e\.g\. vmas/"),
        ({"seeds": [0, "1"]}, r"grid seed '1' must be an integer"),
        ({"variants": ["cc"]}, r"variant coalition='cc' is not a coalition group"),
        ({"variants": [3]}, r"variant 3 must be a coalition group name or a mapping"),
        ({"task_overrides": {"vmas/x": []}}, r"task_overrides names 'vmas/x', which is not"),
        ({"checkpoint_interval": -1}, r"checkpoint_interval=-1 must be >= 0"),
        ({"algorithm_experiments": {"vdn": "cpu"}}, r"names 'vdn', which is not in algorithms"),
        ({"algorithm_experiments": {"mappo": "a b"}}, r"\['mappo'\]='a b' must be a preset"),
        ({"algorithm_experiments": ["cpu"]}, r"algorithm_experiments=\['cpu'\] must be a map"),
        ({"num_cpus": 0}, r"num_cpus=0, num_gpus=0.0: num_cpus must be > 0"),
        ({"seeds": [0, 0]}, r"grid gives run '.*' more than once"),
        ({"evaluate_episodes": 0}, r"evaluate_episodes=0 must be a positive number of episodes"),
        ({"evaluate_episodes": True}, r"evaluate_episodes=True must be a positive number"),
        ({"keep_checkpoints": "last"}, r"keep_checkpoints='last' must be one of all, final, none"),
        ({"keep_checkpoints": "none"}, r"keep_checkpoints=none would delete the final policy"),
        ({"keep_checkpoints": []}, r"keep_checkpoints=\[\]: a list must hold positive whole"),
        ({"keep_checkpoints": [0]}, r"keep_checkpoints=\[0\]: a list must hold positive whole"),
        ({"keep_checkpoints": ["6e4"]}, r"a list must hold positive whole numbers of frames"),
        ({"keep_checkpoints": [60000]}, r"needs checkpoint_interval, so that a checkpoint is"),
        (
            {"keep_checkpoints": [50000], "checkpoint_interval": 60000},
            r"50000 frames is not a multiple of checkpoint_interval 60000",
        ),
    ],
)
def test_bad_grids_name_the_value(changes, match):
    with pytest.raises(CollabError, match=match):
        expand(small(**changes))


def test_load_grid_errors(tmp_path):
    with pytest.raises(CollabError, match=r"grid file '.*nope\.yaml' does not exist"):
        load_grid(tmp_path / "nope.yaml")
    with pytest.raises(CollabError, match=r"grid 'nope' is neither a YAML file nor a shipped"):
        load_grid("nope")
    bad = tmp_path / "bad.yaml"
    bad.write_text("tasks: [vmas/balance\n")
    with pytest.raises(CollabError, match="is not valid YAML"):
        load_grid(bad)
    bad.write_text("tasks: [vmas/balance]\nalgorithms: [mappo]\nseed: [0]\n")
    with pytest.raises(CollabError, match=r"grid key 'seed' is unknown; valid keys: "):
        load_grid(bad)
    bad.write_text("- vmas/balance\n")
    with pytest.raises(CollabError, match="a grid must be a YAML mapping, got list"):
        load_grid(bad)


VARIANT_KINDS = [
    ("none", "mappo"),
    ("c", "c-mappo"),
    ("a", "a-mappo"),
    ("ca", "ca-mappo"),
    ("id", "id-mappo"),
    ({"coalition": "c", "label": False}, "mappo"),
    ({"coalition": "c", "aggregate": True}, "ca-mappo"),
    ({"coalition": "c", "layout": "none"}, "mappo"),
    ({"coalition": "c", "encoding": "onehot", "layout": "individual"}, "id-mappo"),
    ({"coalition": "id", "aggregate": True}, "ida-mappo"),
    ({"coalition": "c", "layout": "roundrobin:2", "name": "cshuf-{algorithm}"}, "cshuf-mappo"),
    ("se", "se-mappo"),
    ("shuffle", "shuffle-mappo"),
    ({"coalition": "c", "layout": "se"}, "se-mappo"),
    ({"coalition": "se", "aggregate": True}, "sea-mappo"),
    ({"coalition": "shuffle", "label": False, "aggregate": True}, "ashuffle-mappo"),
    ({"coalition": "se", "dynamic": {"interval": 5, "graph": {"tau": 0.1}}}, "se-mappo"),
]


@pytest.mark.parametrize(("variant", "expected"), VARIANT_KINDS)
def test_run_id_training_name_and_report_row_agree(variant, expected):
    """The sweep's run id, the algorithm name the run trains under (what every BenchMARL output
    and so the report's row carries) and the report's split of it agree for every kind."""
    from collabmarl.experiment.build import coalition_config, compose_config
    from collabmarl.experiment.task import make_task
    from collabmarl.report.loading import split_algorithm

    grid = GridSpec(tasks=["vmas/balance"], algorithms=["mappo"], variants=[variant], seeds=[0])
    (run,) = expand(grid)
    spec = compose_config(run.overrides)
    task_config = {str(k): v for k, v in spec.cfg.task.items()}
    task = make_task(spec.task_name, task_config, coalition_config(spec.cfg))
    trained_as = task.coalition.algorithm_name("mappo")
    assert (run.variant, trained_as) == (expected, expected)
    assert run.run_id.startswith(f"{expected}_balance_s0_")
    assert split_algorithm(trained_as)[0] == "mappo"


def test_dynamic_variants_set_their_block_field_by_field():
    variants = ["none", "c", "se", "shuffle", {"coalition": "se", "dynamic": {"interval": 5}}]
    grid = small(tasks=["vmas/balance"], algorithms=["mappo"], seeds=[0], variants=variants)
    runs = expand(grid)
    assert [r.variant for r in runs] == [
        "mappo",
        "c-mappo",
        "se-mappo",
        "shuffle-mappo",
        "se-mappo",
    ]
    assert runs[-1].overrides[-2:] == ("coalition=se", "coalition.dynamic.interval=5")
    assert runs[2].run_id != runs[-1].run_id  # the interval is part of the id
    again = GridSpec.from_dict(grid.to_dict())
    assert [r.run_id for r in expand(again)] == [r.run_id for r in runs]
    with pytest.raises(CollabError, match=r"coalition.dynamic.every is not a dynamic-layout"):
        Variant.parse({"coalition": "se", "dynamic": {"every": 5}})
    with pytest.raises(CollabError, match=r"coalition.dynamic is set but coalition.layout="):
        Variant.parse({"coalition": "c", "dynamic": {"interval": 5}})


def test_task_default_layouts_are_never_none_or_individual():
    """What lets a variant be named before its task is known (CoalitionConfig._kind)."""
    from collabmarl.experiment.task import _task_coalitions

    layouts = [entry["layout"] for entry in _task_coalitions().values()]
    per_group = [v for layout in layouts if isinstance(layout, dict) for v in layout.values()]
    assert per_group  # the mappings are looked into
    kinds = {layout.split(":")[0] for layout in layouts + per_group if isinstance(layout, str)}
    assert kinds and not kinds & {"none", "individual", "auto"}


def test_paper_cpu_trains_the_off_policy_actor_critics_under_their_preset():
    grid = load_grid("paper-cpu")
    presets = {algorithm: grid.preset(algorithm) for algorithm in grid.algorithms}
    assert {a: p for a, p in presets.items() if p != "cpu"} == dict.fromkeys(
        ("maddpg", "iddpg", "masac"), "cpu-offpolicy"
    )
    offpolicy = [run for run in expand(grid) if run.algorithm == "masac"]
    assert all("experiment=cpu-offpolicy" in run.overrides for run in offpolicy)
