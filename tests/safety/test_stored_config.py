"""No command runs code that a run folder's ``collab_config.yaml`` names.

Each command runs as the command line runs it, through ``collabmarl.cli.main``, in this process
(torch and BenchMARL load once for all of them), with the planted module importable.

BenchMARL imports the class of every model key that ends in ``class`` and calls it with the
matching ``*_kwargs``; OmegaConf resolves ``${...}``; Hydra instantiates ``_target_``. The
payloads below go through every class key of the model and the critic model, a ``_target_``,
an interpolation, and a module whose import alone leaves a marker. Every command that loads a
run from its folder (evaluate, render, entropy, train from a checkpoint, and a sweep resumed
from a copy) must refuse them all before anything is imported, exit non-zero without a
traceback, and name each key. ``--trust-run`` loads them, which shows the payloads are real.
"""

from __future__ import annotations

import contextlib
import shutil
import sys
from pathlib import Path

import pytest
import torch
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from collabmarl.cli import main
from collabmarl.errors import CollabError
from collabmarl.experiment.build import _components, stored_spec
from collabmarl.experiment.trust import ALLOWED_CLASSES, stored_config_problems
from collabmarl.runs import RUN_CONFIG, checkpoints
from collabmarl.sweep.executors import LocalExecutor
from collabmarl.sweep.grid import GridSpec, expand
from collabmarl.sweep.runner import run_sweep
from collabmarl.sweep.status import RunFiles

pytestmark = pytest.mark.timeout(600)

MODULE = "collab_planted_payload"
"""A module planted on PYTHONPATH whose import creates ``$COLLAB_MARKER_DIR/imported``."""
# Every key that selects a class, in the model and the critic model, and a nested sequence
# layer; each names the planted module, so that any import of any of them leaves the marker.
CLASS_KEYS = ["activation_class", "norm_class", "layer_class"]


def _plant(config: Path, *, extra: dict | None = None) -> list[str]:
    """Plant the payloads into ``config``; returns the keys the refusal must name."""
    data = yaml.safe_load(config.read_text())
    keys = []
    for group in ("model", "critic_model"):
        for key in CLASS_KEYS:
            data[group][key] = f"{MODULE}.Planted"
            keys.append(f"{group}.{key}")
        data[group]["activation_kwargs"] = {"marker": "activation"}
    data["model"]["_target_"] = "subprocess.Popen"
    data["experiment"]["project_name"] = "${oc.env:HOME}"
    keys += ["model._target_", "experiment.project_name"]
    data.update(extra or {})
    config.write_text(yaml.safe_dump(data))
    return keys


@pytest.fixture
def payload(tmp_path, monkeypatch) -> Path:
    """The planted module on PYTHONPATH (for subprocesses and this process); its marker dir."""
    modules = tmp_path / "modules"
    modules.mkdir()
    (modules / f"{MODULE}.py").write_text(
        "import os, pathlib\n"
        "pathlib.Path(os.environ['COLLAB_MARKER_DIR'], 'imported').touch()\n"
        "class Planted:\n"
        "    def __init__(self, *args, **kwargs):\n"
        "        pathlib.Path(os.environ['COLLAB_MARKER_DIR'], 'called').touch()\n"
    )
    markers = tmp_path / "markers"
    markers.mkdir()
    monkeypatch.setenv("COLLAB_MARKER_DIR", str(markers))
    monkeypatch.syspath_prepend(str(modules))
    yield markers
    sys.modules.pop(MODULE, None)


@pytest.fixture
def planted(trained, tmp_path) -> tuple[Path, list[str]]:
    run = tmp_path / "shared" / trained.name
    shutil.copytree(trained, run)
    return run, _plant(run / RUN_CONFIG)


def _collab(capsys: pytest.CaptureFixture[str], *args: str | Path) -> tuple[int, str]:
    """``collab ARGS`` as the command line runs it (``collabmarl.cli.main``, which turns a
    CollabError into a message and exit status 2; any other exception escapes and fails the
    test): its status and what it printed on stderr."""
    code = main([str(a) for a in args])
    return code, capsys.readouterr().err


def _assert_refused(done: tuple[int, str], keys: list[str], markers: Path) -> None:
    code, err = done
    assert list(markers.iterdir()) == [], "a planted class was imported"
    assert code == 2, err[-2000:]
    assert "selects code that collab-marl does not ship" in err, err[-3000:]
    assert "--trust-run" in err
    for key in keys[:8]:  # the refusal lists the first 8 and counts the rest
        assert f"{key}:" in err, (key, err[-3000:])


@pytest.mark.parametrize("command", ["evaluate", "render", "entropy", "train"])
def test_no_command_imports_a_class_a_stored_config_names(
    command, planted, payload, tmp_path, capsys
):
    run, keys = planted
    out = tmp_path / "out"
    out.mkdir()
    args = {
        "evaluate": ["evaluate", run, "--episodes", "2"],
        "render": ["render", run, "--out", out / "v.gif", "--steps", "3"],
        "entropy": ["entropy", run, "--out", out, "--steps", "3", "--no-progress"],
        "train": ["train", f"experiment.restore_file={checkpoints(run)[0]}"],
    }[command]
    before = sorted(p.relative_to(run) for p in run.rglob("*"))
    _assert_refused(_collab(capsys, *args), keys, payload)
    assert sorted(p.relative_to(run) for p in run.rglob("*")) == before, "something was written"
    assert list(out.iterdir()) == []


def test_a_resumed_copy_of_a_sweep_is_refused_before_any_run(payload, tmp_path, capsys):
    grid = GridSpec(
        tasks=["vmas/balance"], algorithms=["mappo"], variants=["none"], seeds=[0],
        experiment="smoke", checkpoint_interval=200,
    )  # fmt: skip
    sweep = tmp_path / "theirs"
    run_sweep(grid, sweep, LocalExecutor(), progress=False)
    (run,) = expand(grid)
    files = RunFiles.of(sweep, run.run_id)
    files.result.unlink()  # as if stopped before the end: the next driver resumes it
    (config,) = files.folder.glob(f"*/{RUN_CONFIG}")
    keys = _plant(config)
    grid_file = tmp_path / "grid.yaml"
    grid_file.write_text(yaml.safe_dump(grid.to_dict()))
    attempts = files.read_attempts()
    done = _collab(capsys, "benchmark", "run", grid_file, "--out", sweep, "--executor", "local")
    _assert_refused(done, keys, payload)
    assert files.read_attempts() == attempts, "the run was started"


def test_trust_run_loads_the_stored_classes_so_the_payload_is_real(planted, payload):
    run, _ = planted
    with pytest.raises(CollabError, match="model.activation_class: 'collab_planted_payload"):
        stored_spec(run)
    assert list(payload.iterdir()) == []
    config = run / RUN_CONFIG
    data = yaml.safe_load(config.read_text())
    del data["model"]["_target_"], data["experiment"]["project_name"]
    config.write_text(yaml.safe_dump(data))
    with contextlib.suppress(Exception):  # Planted is no torch module: building may fail
        _components(stored_spec(run, trust_run=True))
    assert (payload / "imported").exists()


def test_an_ordinary_run_config_passes(trained):
    data = yaml.safe_load((trained / RUN_CONFIG).read_text())
    assert stored_config_problems(data) == []
    assert stored_spec(trained).algorithm == "mappo"


def test_every_allowed_class_is_a_torch_module_or_named_on_purpose():
    for path in ALLOWED_CLASSES:
        module, _, name = path.rpartition(".")
        if module.startswith("torch.nn"):
            cls = getattr(sys.modules.get(module, torch.nn), name)
            assert isinstance(cls, type) and issubclass(cls, torch.nn.Module), path
        else:
            assert path == "torch_geometric.nn.conv.GraphConv", path


def test_benchmarls_own_model_yamls_pass():
    import benchmarl

    layers = Path(benchmarl.__file__).parent / "conf" / "model" / "layers"
    found = 0
    for path in sorted(layers.glob("*.yaml")):
        data = yaml.safe_load(path.read_text())
        data = {k: v for k, v in data.items() if k != "defaults"}
        data.setdefault("name", path.stem)
        if path.stem == "sequence":
            continue  # its layers are the other files
        assert stored_config_problems({"model": data}) == [], path.name
        found += sum(1 for k, v in data.items() if k.endswith("class") and v)
    assert found >= 10


def test_each_kind_of_stored_value_that_selects_code_is_named():
    data = {
        "model": {
            "name": "mlp",
            "layers": None,
            "activation_kwargs": {"_target_": "os.system"},
            "norm_class": ["torch.nn.LayerNorm"],
        },
        "critic_model": {
            "layers": {
                "l1": {"name": "mlp", "norm_class": "builtins.eval"},
                "l2": {"name": "evil_model"},
            },
        },
        "choices": {"algorithm": "${oc.env:ALG}", "task": "vmas/../../etc"},
        "experiment": {
            "loggers": ["csv", "my.logger.Class"],
            "wandb_extra_kwargs": {"entity": "me", "settings": {"base_url": "http://x"}},
        },
    }
    problems = stored_config_problems(data)
    named = [p.split(":")[0] for p in problems]
    assert named == [
        "model.activation_kwargs._target_",
        "model.norm_class",
        "critic_model.layers.l1.norm_class",
        "choices.algorithm",
        "critic_model.layers.l2.name",
        "choices.algorithm",
        "choices.task",
        "experiment.loggers[1]",
        "experiment.wandb_extra_kwargs.settings",
    ]


_segment = st.from_regex(r"[a-z_][a-z0-9_]{0,8}", fullmatch=True)
_dotted = st.lists(_segment, min_size=1, max_size=4).map(".".join)


@settings(max_examples=200, deadline=None)
@given(
    path=st.one_of(_dotted, st.sampled_from(sorted(ALLOWED_CLASSES))),
    depth=st.integers(0, 3),
    key=st.sampled_from(["activation_class", "norm_class", "layer_class", "gnn_class", "xclass"]),
    group=st.sampled_from(["model", "critic_model", "task", "experiment"]),
)
def test_any_dotted_path_at_any_depth_is_refused_unless_allowed(path, depth, key, group):
    leaf: dict = {key: path}
    for i in range(depth):
        leaf = {"layers": {f"l{i + 1}": {"name": "mlp", **leaf}}}
    problems = stored_config_problems({group: leaf})
    refused = any(p.endswith("(not a class collab-marl allows)") for p in problems)
    assert refused == (path not in ALLOWED_CLASSES)
