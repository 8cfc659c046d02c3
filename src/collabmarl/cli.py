"""The ``collab`` command. Each subcommand parses its arguments and calls one library function."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from collabmarl.errors import CollabError

COMMANDS: dict[str, tuple[str, str, str]] = {
    "demo": ("collabmarl.demo", "build_parser", "main"),
    "entropy": ("collabmarl.analysis.cli", "build_parser", "main"),
    "evaluate": ("collabmarl.report.cli", "evaluate_parser", "evaluate_main"),
    "report": ("collabmarl.report.cli", "report_parser", "report_main"),
    "benchmark": ("collabmarl.sweep.cli", "build_parser", "main"),
    "render": ("collabmarl.render.cli", "build_parser", "main"),
}
"""Each command but ``train`` (whose help is :data:`TRAIN_HELP`): the module that holds it, the
function there that builds its argument parser, and its entry point, in the order ``collab``
lists them."""

TRAIN_DESCRIPTION = (
    "Train one BenchMARL experiment with a coalition label, another COLLAB variant or none. "
    "Overrides use BenchMARL's Hydra syntax and config groups."
)

TRAIN_HELP = """usage: collab train algorithm=ALGO task={families} [override ...]

{description}

BenchMARL groups and keys:
  algorithm=   {algorithms}
{tasks}
  experiment=  a preset (below), then experiment.<key>=... e.g. experiment.max_n_frames=60000
  model=, model.<key>=, critic_model=, seed=
  experiment.save_folder=DIR      write the run folder under DIR
  experiment.restore_file=CKPT    resume RUN/checkpoints/checkpoint_<frames>.pt; iterations
                                  logged after CKPT are dropped and trained again

experiment presets:
{presets}
  on vmas/wheel, add algorithm.use_tanh_normal=false for mappo (and ippo, which samples the
  same way): with BenchMARL's tanh-normal policy, mappo under cpu diverged there in 8 of 10
  runs, between 522k and 2.19M frames (docs/stack.md, "MAPPO diverges on wheel")

coalition (COLLAB) group:
  coalition=c|a|ca|id|none        variant: label (default), aggregate, both, one-hot agent ID, off
  coalition=se|shuffle            labels from structural entropy, relabeled during training;
                                  shuffle: random coalitions of the same sizes (the control)
  coalition.layout=               [0,0,1,1] | contiguous:K | roundrobin:K | single | individual
                                  | none | auto (the task's default, conf/task_coalitions.yaml)
                                  | se | shuffle
  coalition.encoding=             scalar (the paper's raw label) | onehot
  coalition.label=                true | false   append the label
  coalition.aggregate=            true | false   append the coalition's mean observation
  coalition.name=                 algorithm name in outputs (default: c-mappo, a-mappo, ...)
  coalition.dynamic.<key>=        se/shuffle only: start (a static layout), interval (iterations),
                                  episodes, steps, deterministic, max_coalitions (K),
                                  graph.{{kernel,alpha,beta,gamma,eps,tau,window,reduce}}

other:
  threads=N                       torch threads for this run (default 1: runs share cores)
  --trust-run                     restore a run as its author wrote it: the classes its
                                  collab_config.yaml names, or plain BenchMARL's config.pkl
                                  (both can run code: only runs you trust; alias
                                  --trust-pickles)

example:
  collab train algorithm=mappo task=vmas/balance coalition.layout=contiguous:2 experiment=cpu
"""


def first_sentence(text: str) -> str:
    """The first sentence of ``text``, without its full stop, on one line.

    >>> first_sentence("Sweeps of runs, resumable. One driver at a time.")
    'Sweeps of runs, resumable'
    """
    return " ".join(text.split()).split(". ")[0].rstrip(".")


def command_parser(command: str) -> argparse.ArgumentParser:
    """The argument parser of a command of :data:`COMMANDS`, as its ``--help`` prints it."""
    module, builder, _ = COMMANDS[command]
    parser: argparse.ArgumentParser = getattr(importlib.import_module(module), builder)()
    return parser


def usage() -> str:
    """What ``collab`` alone prints: each command with the first sentence of its description,
    which is drawn from its parser (``train``'s from :data:`TRAIN_DESCRIPTION`), so the list
    says what each command's ``--help`` says."""
    import textwrap

    descriptions = {"train": TRAIN_DESCRIPTION}
    descriptions |= {name: command_parser(name).description or "" for name in COMMANDS}
    width = max(map(len, descriptions)) + 2
    rows = [
        textwrap.fill(first_sentence(text), 98, initial_indent=f"  {name:<{width}}",
                      subsequent_indent=" " * (width + 2))
        for name, text in descriptions.items()
    ]  # fmt: skip
    return "\n".join(
        ["usage: collab <command> [args]", "", "commands:", *rows, "",
         "collab <command> --help prints a command's options."]
    )  # fmt: skip


def train_help() -> str:
    """:data:`TRAIN_HELP` filled from what the package has: the algorithms BenchMARL
    registers, the environment families collab-marl builds and their tasks, and the experiment
    presets it ships (each with the first line of its YAML's comment)."""
    import textwrap
    from importlib import resources

    from benchmarl.algorithms import algorithm_config_registry

    from collabmarl.experiment.task import FAMILIES
    from collabmarl.scenarios.registry import task_configs

    families = [cls.env_name() for cls in FAMILIES]
    tasks = [name for name in task_configs() if name.split("/")[0] in families]
    examples = [next(t for t in tasks if t.startswith(f"{f}/")) for f in families]
    vmas = sorted(t for t in tasks if t.startswith("vmas/"))
    task_text = ", ".join([*examples, f"any of the {len(vmas)} vmas/* tasks"])
    presets = []
    folder = resources.files("collabmarl.conf") / "experiment"
    for path in sorted(folder.iterdir(), key=lambda p: p.name):
        if path.name.endswith(".yaml"):
            lines = path.read_text().splitlines()
            comment = " ".join(line.lstrip("# ") for line in lines if line.startswith("#"))
            presets.append((path.name.removesuffix(".yaml"), first_sentence(comment)))
    presets.append(("base_experiment", "BenchMARL's own defaults"))
    width = max(len(name) for name, _ in presets) + 2
    rows = [
        textwrap.fill(text, 98, initial_indent=f"  {name:<{width}}",
                      subsequent_indent=" " * (width + 2))
        for name, text in presets
    ]  # fmt: skip
    return TRAIN_HELP.format(
        description=textwrap.fill(TRAIN_DESCRIPTION, 98),
        families="|".join(f"{f}/TASK" for f in families),
        algorithms=" ".join(algorithm_config_registry),
        tasks=textwrap.fill(f"  task=        {task_text}", 98, subsequent_indent=" " * 15),
        presets="\n".join(rows),
    )


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(usage())
        return 0 if args else 2
    command, rest = args[0], args[1:]
    try:
        if command == "train":
            if any(a in ("-h", "--help") for a in rest):
                print(train_help())
                return 0
            from collabmarl.experiment.build import train
            from collabmarl.experiment.preemption import PREEMPTED_EXIT_CODE, Preempted
            from collabmarl.runs import TRUST_ALIASES, TRUST_FLAG

            flags = (TRUST_FLAG, *TRUST_ALIASES)
            trust = any(a in flags for a in rest)
            try:
                experiment = train([a for a in rest if a not in flags], trust_run=trust)
            except Preempted as stop:
                print(
                    f"stopped by SIGTERM at {stop.frames} frames; checkpoint: {stop.checkpoint}\n"
                    f"resume with: collab train experiment.restore_file={stop.checkpoint}",
                    file=sys.stderr,
                )
                return PREEMPTED_EXIT_CODE
            print(f"run folder: {experiment.folder_name}")
            return 0
        if command in COMMANDS:
            module, _, entry = COMMANDS[command]
            code: int = getattr(importlib.import_module(module), entry)(rest)
            return code
    except CollabError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"error: unknown command {command!r}\n\n{usage()}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
