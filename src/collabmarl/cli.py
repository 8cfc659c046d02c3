"""The ``collab`` command. Each subcommand parses its arguments and calls one library function."""

from __future__ import annotations

import sys
from collections.abc import Sequence

from collabmarl.errors import CollabError

USAGE = """usage: collab <command> [args]

commands:
  train     train one BenchMARL experiment with COLLAB (Hydra overrides; --help for options)
  demo      train MAPPO and C-MAPPO on balance with the cpu preset and plot both
  entropy   structural entropy of a run, a random policy or a trajectory file
  evaluate  re-evaluate a run's final checkpoint with many deterministic episodes
  report    tables, figures and statistics (rliable) from many runs
  benchmark sweep tasks x algorithms x variants x seeds, locally or on Ray (resumable)
  render    GIF/MP4 of a run's policy or a random one; --compare for side-by-side panels
"""

TRAIN_HELP = """usage: collab train algorithm=ALGO task={families} [override ...]

Trains one BenchMARL experiment. Overrides use BenchMARL's Hydra syntax and config groups.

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
            first = comment.split(". ")[0].rstrip(".")  # the comment's first sentence
            presets.append((path.name.removesuffix(".yaml"), first))
    presets.append(("base_experiment", "BenchMARL's own defaults"))
    width = max(len(name) for name, _ in presets) + 2
    rows = [
        textwrap.fill(text, 98, initial_indent=f"  {name:<{width}}",
                      subsequent_indent=" " * (width + 2))
        for name, text in presets
    ]  # fmt: skip
    return TRAIN_HELP.format(
        families="|".join(f"{f}/TASK" for f in families),
        algorithms=" ".join(algorithm_config_registry),
        tasks=textwrap.fill(f"  task=        {task_text}", 98, subsequent_indent=" " * 15),
        presets="\n".join(rows),
    )


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(USAGE)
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
        if command == "demo":
            from collabmarl.demo import main as demo_main

            return demo_main(rest)
        if command == "entropy":
            from collabmarl.analysis.cli import main as entropy_main

            return entropy_main(rest)
        if command == "evaluate":
            from collabmarl.report.cli import evaluate_main

            return evaluate_main(rest)
        if command == "report":
            from collabmarl.report.cli import report_main

            return report_main(rest)
        if command == "render":
            from collabmarl.render.cli import main as render_main

            return render_main(rest)
        if command == "benchmark":
            from collabmarl.sweep.cli import main as benchmark_main

            return benchmark_main(rest)
    except CollabError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"error: unknown command {command!r}\n\n{USAGE}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
