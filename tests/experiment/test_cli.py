import re

import pytest

from collabmarl.cli import main

SMOKE = ["algorithm=mappo", "task=vmas/balance", "experiment=smoke"]


def test_train_help_lists_coalition_options_and_presets(capsys):
    assert main(["train", "--help"]) == 0
    text = capsys.readouterr().out
    for word in [
        "coalition.layout=",
        "coalition.encoding=",
        "coalition.label=",
        "coalition.aggregate=",
        "contiguous:K",
        "roundrobin:K",
        "paper",
        "cpu",
        "smoke",
        "threads=",
    ]:
        assert word in text


@pytest.mark.parametrize(
    ("override", "task", "match"),
    [
        ("coalition.layout=[0,0,1]", "vmas/balance", "has 3 labels but group 'agents' has 4"),
        ("coalition.layout=[0,0,1]", "vmas/passage", "has 3 labels but group 'agents' has 5"),
        ("coalition.layout=[0,0,1,1]", "vmas/football", "group 'agent_blue' has 3 agents"),
        ("coalition.layout=[0,-1,1,1]", "vmas/balance", "negative label -1"),
        ("coalition.layout=[0,1.5,1,1]", "vmas/balance", "label 1.5, which is not an integer"),
        ("coalition.layout=contiguous:0", "vmas/balance", "K must be at least 1"),
        ("coalition.layout=contiguous:5", "vmas/balance", "asks for 5 coalitions"),
        ("coalition.layout=roundrobin:6", "vmas/discovery", "has only 5 agents"),
        ("coalition.layout=clusters:2", "vmas/balance", "'clusters:2' is not a known layout"),
        ("coalition.encoding=binary", "vmas/balance", "coalition.encoding='binary' is unknown"),
        ("coalition.colour=red", "vmas/balance", "Could not override 'coalition.colour'"),
        ("threads=0", "vmas/balance", "threads=0 must be a positive integer"),
    ],
)
def test_bad_specs_fail_clearly_and_write_nothing(tmp_path, capsys, override, task, match):
    out = tmp_path / "out"
    args = [
        "train",
        "algorithm=mappo",
        f"task={task}",
        "experiment=smoke",
        override,
        f"experiment.save_folder={out}",
    ]
    assert main(args) == 2
    assert match in capsys.readouterr().err
    assert not out.exists()


def test_train_help_lists_every_preset_family_algorithm_and_variant_the_package_has(capsys):
    from importlib import resources

    from benchmarl.algorithms import algorithm_config_registry

    from collabmarl.experiment.task import FAMILIES
    from collabmarl.labeling.config import coalition_groups

    assert main(["train", "--help"]) == 0
    text = capsys.readouterr().out
    folder = resources.files("collabmarl.conf") / "experiment"
    presets = [p.name.removesuffix(".yaml") for p in folder.iterdir() if p.name.endswith(".yaml")]
    assert "cpu-offpolicy" in presets
    for preset in [*presets, "base_experiment"]:
        assert f"\n  {preset} " in text, preset
    for family in FAMILIES:
        assert f"{family.env_name()}/TASK" in text.splitlines()[0], family
    for algorithm in algorithm_config_registry:
        assert f" {algorithm}" in text, algorithm
    listed = " ".join(line for line in text.splitlines() if line.startswith("  coalition="))
    for group in coalition_groups():
        assert group in listed.replace("|", " ").split("=")[-1].split() or (
            f"|{group}" in listed or f"={group}|" in listed
        ), group


def test_evaluate_help_names_what_a_run_folder_holds_now(capsys):
    assert main(["evaluate", "--help"]) == 0
    text = capsys.readouterr().out
    assert "holding config.pkl" not in text and "holding collab_config.yaml" in text
    assert "--frames" in text


def test_missing_algorithm_is_explained(capsys):
    assert main(["train", "task=vmas/balance"]) == 2
    assert "You must specify 'algorithm'" in capsys.readouterr().err


def test_unknown_algorithm_lists_options(capsys):
    assert main(["train", "algorithm=mapo", "task=vmas/balance"]) == 2
    err = capsys.readouterr().err
    assert "Could not find 'algorithm/mapo'" in err and "mappo" in err


def test_unknown_command(capsys):
    assert main(["fly"]) == 2
    assert "unknown command 'fly'" in capsys.readouterr().err


def _help(command: str) -> int | str | None:
    """The exit status of ``collab COMMAND --help`` (argparse's help exits)."""
    try:
        return main([command, "--help"])
    except SystemExit as stop:
        return stop.code


def test_collab_alone_lists_every_command_with_what_its_help_says(capsys):
    """The list is drawn from each command's parser (train's from its help text), so it cannot
    fall behind a command's --help, as a hand-written table once did (benchmark said "locally or
    on Ray" with Slurm there; evaluate said "final checkpoint" though --frames scores others)."""
    from collabmarl.cli import COMMANDS, TRAIN_DESCRIPTION, command_parser, first_sentence

    assert main([]) == 2
    listing = capsys.readouterr().out
    rows = " ".join(listing.split("commands:")[1].split())
    names = ["train", *COMMANDS]
    firsts = [line.split()[0] for line in listing.splitlines() if re.match(r"  \S", line)]
    assert firsts == names
    for name in names:
        text = TRAIN_DESCRIPTION if name == "train" else command_parser(name).description
        assert f"{name} {first_sentence(text)}" in rows, name
        assert _help(name) in (0, None)  # each listed command dispatches
        assert first_sentence(text) in " ".join(capsys.readouterr().out.split()), name
    assert "Slurm" in rows and "with --frames the checkpoints at those frames" in rows
    assert main(["--help"]) == 0 and capsys.readouterr().out == listing


def test_an_unknown_command_is_named_beside_the_list(capsys):
    assert main(["trian"]) == 2
    err = capsys.readouterr().err
    assert "unknown command 'trian'" in err and "  benchmark " in err
