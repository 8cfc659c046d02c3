import numpy as np
import pytest

from collabmarl.errors import CollabError
from collabmarl.labeling import CoalitionConfig, parse_layout, resolve_labels


@pytest.mark.parametrize(
    ("layout", "n", "expected"),
    [
        ("contiguous:2", 4, [0, 0, 1, 1]),
        ("contiguous:3", 5, [0, 0, 1, 1, 2]),
        ("contiguous:1", 3, [0, 0, 0]),
        ("roundrobin:2", 5, [0, 1, 0, 1, 0]),
        ("roundrobin:3", 4, [0, 1, 2, 0]),
        ("single", 3, [0, 0, 0]),
        ("individual", 4, [0, 1, 2, 3]),
        ([1, 0, 1, 0], 4, [1, 0, 1, 0]),
        ("[0, 0, 2]", 3, [0, 0, 2]),
    ],
)
def test_layouts(layout, n, expected):
    assert resolve_labels(parse_layout(layout), n).tolist() == expected


def test_none_gives_no_labels():
    assert resolve_labels(parse_layout("none"), 4) is None


@pytest.mark.parametrize("k", [1, 2, 3, 4, 5, 7])
def test_contiguous_blocks_are_consecutive_and_balanced(k):
    labels = resolve_labels(("contiguous", k), 7)
    assert np.all(np.diff(labels) >= 0)
    sizes = np.bincount(labels)
    assert len(sizes) == k and sizes.max() - sizes.min() <= 1


@pytest.mark.parametrize(
    ("layout", "n", "match"),
    [
        ([0, 0, 1], 4, r"has 3 labels but group 'agents' has 4 agents"),
        ([0, -1, 1, 1], 4, r"negative label -1"),
        ([0, 0.5, 1, 1], 4, r"label 0.5, which is not an integer"),
        (["a", 0], 2, r"label 'a', which is not an integer"),
        ("contiguous:0", 4, r"K=0 coalitions; K must be at least 1"),
        ("roundrobin:-2", 4, r"K=-2 coalitions"),
        ("contiguous:5", 4, r"asks for 5 coalitions but group 'agents' has only 4 agents"),
        ("roundrobin:9", 4, r"asks for 9 coalitions"),
        ("contiguous:two", 4, r"'two' is not an integer"),
        ("blocks:2", 4, r"'blocks:2' is not a known layout; use .*contiguous:K"),
        ("", 4, r"is not a known layout"),
        ([], 4, r"empty list"),
        (3, 4, r"has type int"),
    ],
)
def test_bad_layouts_name_the_value(layout, n, match):
    with pytest.raises(CollabError, match=match):
        resolve_labels(parse_layout(layout), n)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"layout": "none"}, "mappo"),
        ({"layout": "contiguous:2"}, "c-mappo"),
        ({"layout": "contiguous:2", "label": False, "aggregate": True}, "a-mappo"),
        ({"layout": "contiguous:2", "aggregate": True}, "ca-mappo"),
        ({"layout": "individual", "encoding": "onehot"}, "id-mappo"),
        ({"layout": "individual", "encoding": "scalar"}, "c-mappo"),
        ({"layout": "contiguous:2", "label": False}, "mappo"),
        ({"layout": "contiguous:2", "name": "mine"}, "mine"),
        ({"layout": {"agent": "individual", "adversary": "single"}, "encoding": "onehot"},
         "c-mappo"),
    ],
)  # fmt: skip
def test_variant_names(kwargs, name):
    assert CoalitionConfig(**kwargs).algorithm_name("mappo") == name


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"encoding": "binary"}, r"coalition.encoding='binary' is unknown"),
        ({"label": "yes"}, r"coalition.label='yes' is not a boolean"),
        ({"aggregate": 1}, r"coalition.aggregate=1 is not a boolean"),
    ],
)
def test_bad_config_values(kwargs, match):
    with pytest.raises(CollabError, match=match):
        CoalitionConfig(**kwargs)


PER_GROUP = {"agent": "contiguous:2", "adversary": [0], "eve": "single"}


@pytest.mark.parametrize(
    ("group", "n", "expected"),
    [("agent", 4, [0, 0, 1, 1]), ("adversary", 1, [0]), ("eve", 2, [0, 0])],
)
def test_a_layout_per_group(group, n, expected):
    layout = parse_layout(PER_GROUP)
    assert layout[0] == "groups"
    assert resolve_labels(layout, n, group=group).tolist() == expected
    config = CoalitionConfig(layout=PER_GROUP)
    assert config.initial_labels(n, group=group).tolist() == expected
    assert config.enabled and not config.is_dynamic


@pytest.mark.parametrize(
    ("layout", "group", "n", "match"),
    [
        ({"agent": "single"}, "adversary", 1,
         r"layout=\{agent:single\} gives no layout for group 'adversary' \(it names agent\)"),
        ({"agent": "contiguous:3"}, "agent", 2,
         r"asks for 3 coalitions but group 'agent' has only 2 agents"),
        ({"agent": [0, 1]}, "agent", 3, r"has 2 labels but group 'agent' has 3 agents"),
        ({"agent": "se"}, "agent", 2, r"gives group 'agent' the layout se; a group's layout must"),
        ({"agent": "none"}, "agent", 2, r"gives group 'agent' the layout none"),
        ({"agent": {"x": "single"}}, "agent", 2, r"the layout \{x:single\}"),
        ({"agent": "blocks"}, "agent", 2, r"'blocks' is not a known layout"),
        ({}, "agent", 2, r"is an empty mapping; give a layout for each agent group"),
    ],
)  # fmt: skip
def test_bad_per_group_layouts_name_the_group(layout, group, n, match):
    with pytest.raises(CollabError, match=match):
        resolve_labels(parse_layout(layout), n, group=group)


def test_a_per_group_layout_composes_through_hydra():
    from collabmarl.experiment.build import coalition_config, compose_config

    spec = compose_config(
        ["algorithm=mappo", "task=pettingzoo/simple_tag",
         'coalition.layout={adversary:"contiguous:2",agent:single}']
    )  # fmt: skip
    config = coalition_config(spec.cfg)
    assert config.initial_labels(3, group="adversary").tolist() == [0, 0, 1]
    assert config.initial_labels(2, group="agent").tolist() == [0, 0]
