"""``collab evaluate`` and ``collab report``: parse, call one library function, print."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from collabmarl.errors import CollabError
from collabmarl.runs import add_trust_run

__all__ = ["evaluate_main", "parse_pairs", "parse_versus", "report_main"]


class _Parser(argparse.ArgumentParser):
    """argparse that raises CollabError instead of exiting, so bad input returns 2 cleanly."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise CollabError(f"{self.prog}: {message}")


def evaluate_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="collab evaluate",
        description="Re-evaluate a run's final checkpoint, and with --frames the checkpoints at "
        "those frames, with many deterministic episodes. Stores them in RUN/collab_eval.json, "
        "which collab report then prefers over BenchMARL's best-episode-ever absolute_metrics, "
        "and reuses a stored result of the same checkpoint, episodes and seed.",
    )
    p.add_argument(
        "run", type=Path, help="a run folder (holding collab_config.yaml and checkpoints/)"
    )
    p.add_argument("--episodes", type=int, default=100, help="episodes to run (default 100)")
    p.add_argument(
        "--frames",
        type=_frames_list,
        default=None,
        metavar="F[,F...]",
        help="evaluate the checkpoints at these frames too (e.g. 180000,480000), each stored "
        "under checkpoints in collab_eval.json beside the final one, for scores against budget",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the evaluation env (default 0)")
    p.add_argument("--force", action="store_true", help="recompute even if a result is stored")
    add_trust_run(p)
    return p


def report_parser() -> argparse.ArgumentParser:
    from collabmarl.stats.normalise import DEFAULT_MODE, MODES

    p = _Parser(
        prog="collab report",
        description="Tables 1-2, Figures 4 and 6, performance profiles, probability of "
        "improvement, index.html and metrics.json (rliable statistics) from many runs: run "
        "folders, sweeps, or marl-eval json files of any framework.",
    )
    p.add_argument("folders", nargs="*", type=Path,
                   help="run folders, sweep folders, or marl-eval json files (Mava, BenchMARL, "
                   "marl-eval) or folders of them")  # fmt: skip
    p.add_argument("--out", type=Path, help="output folder")
    p.add_argument("--redraw", type=Path, default=None, metavar="REPORT_DIR",
                   help="draw the report in REPORT_DIR again from the arguments its "
                   "metrics.json records (no folders, no other option)")  # fmt: skip
    p.add_argument("--budget", type=_frames_list, action="append", default=[],
                   metavar="F[,F...]",
                   help="also score every run at these frames, from its collab_eval.json "
                   "evaluation of the checkpoint there (collab evaluate RUN --frames F): "
                   "aggregates and P(C-X > X) per budget, a table and a figure "
                   "(repeatable)")  # fmt: skip
    p.add_argument("--normalise", choices=MODES, default=DEFAULT_MODE,
                   help="marl-eval (default): min-max per task over every episode of every "
                   "run in the report, as marl-eval normalises; minmax: per task over the "
                   "runs' final scores and evaluation means (the reports drawn before "
                   "marl-eval was the default); fixed: bounds from --bounds")  # fmt: skip
    p.add_argument("--bounds", type=Path, default=None,
                   help="YAML: task: {low: L, high: H} (with --normalise fixed)")  # fmt: skip
    p.add_argument("--reps", type=int, default=2000, help="bootstrap replications (2000)")
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed (0)")
    p.add_argument("--confidence", type=float, default=0.95, help="CI coverage (0.95)")
    p.add_argument("--fallback", choices=["last", "absolute"], default="last",
                   help="score of runs without collab_eval.json: the mean of the last "
                   "evaluation step's returns (default) or of the absolute_metrics returns, "
                   "as marl-eval scores a run")  # fmt: skip
    p.add_argument("--pair", action="append", default=[], metavar="C=BASE",
                   help="compare algorithm C with BASE as a labeled variant of it, for names "
                   "without the c-/a-/ca-/id- prefixes (repeatable)")  # fmt: skip
    p.add_argument("--versus", action="append", default=[], metavar="A:B",
                   help="also compare two algorithms of any names, e.g. c1h-mappo:c-mappo: "
                   "P(A > B) beside each variant's P(C-X > X), and at each --budget "
                   "(repeatable)")  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    return p


def parse_pairs(values: list[str]) -> dict[str, str]:
    """``--pair C=BASE`` options as ``{C: BASE}``.

    >>> parse_pairs(["ours=mappo", "theirs=qmix"])
    {'ours': 'mappo', 'theirs': 'qmix'}
    """
    pairs: dict[str, str] = {}
    for value in values:
        variant, sep, base = value.partition("=")
        if not sep or not variant or not base:
            raise CollabError(f"--pair {value!r} must be C=BASE, e.g. --pair ours=mappo")
        if variant in pairs:
            raise CollabError(f"--pair {value!r}: {variant} is paired twice")
        pairs[variant] = base
    return pairs


def parse_versus(values: list[str]) -> list[tuple[str, str]]:
    """``--versus A:B`` options as ``[(A, B)]``.

    >>> parse_versus(["c1h-mappo:c-mappo"])
    [('c1h-mappo', 'c-mappo')]
    """
    pairs = []
    for value in values:
        first, sep, second = value.partition(":")
        if not sep or not first or not second or ":" in second:
            raise CollabError(
                f"--versus {value!r} must be A:B, two algorithm names without ':', e.g. "
                "--versus c1h-mappo:c-mappo"
            )
        pairs.append((first, second))
    return pairs


def evaluate_main(argv: list[str]) -> int:
    """``collab evaluate RUN [--episodes N] [--seed S] [--force] [--frames F,...]``; returns the
    exit status."""
    if any(a in ("-h", "--help") for a in argv):
        evaluate_parser().print_help()
        return 0
    from collabmarl.experiment.evaluate import evaluate_run
    from collabmarl.runs import EVAL_FILE

    try:
        args = evaluate_parser().parse_args(argv)
        done = [
            evaluate_run(
                args.run,
                episodes=args.episodes,
                seed=args.seed,
                force=args.force,
                trust_run=args.trust_run,
                frames=frames,
            )
            for frames in [None, *(args.frames or [])]
        ]
    except CollabError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    for result, computed in done:
        verb = "evaluated" if computed else "reused the stored evaluation of"
        returns = result["returns"]
        print(
            f"{verb} {result['algorithm']} on {result['task']} (seed {result['run_seed']}), "
            f"{result['checkpoint']}: {len(returns)} deterministic episodes, env seed "
            f"{result['seed']}, mean return {result['mean_return']:.4f} "
            f"(min {min(returns):.4f}, max {max(returns):.4f})"
        )
    print(
        f"wrote {Path(args.run) / EVAL_FILE}"
        if any(computed for _, computed in done)
        else "nothing recomputed; pass --force to recompute"
    )
    return 0


def _frames_list(text: str) -> list[int]:
    """``--frames 180000,480000`` as whole numbers of frames."""
    try:
        frames = [int(part) for part in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a comma-separated list of frames, e.g. 180000,480000"
        ) from None
    if any(f <= 0 for f in frames):
        raise argparse.ArgumentTypeError(f"{text!r}: frames must be positive, e.g. 180000")
    return frames


def report_main(argv: list[str]) -> int:
    """``collab report RUN_DIR... --out OUT [options]``; returns the exit status."""
    if any(a in ("-h", "--help") for a in argv):
        report_parser().print_help()
        return 0
    from collabmarl.report.pipeline import make_report, redraw

    try:
        args = report_parser().parse_args(argv)
        if args.redraw is not None:
            others = [
                a for a in argv if a.startswith("--") and a not in ("--redraw", "--no-progress")
            ]
            if args.folders or others:
                raise CollabError(
                    "--redraw REPORT_DIR takes no folders and no option but --no-progress: "
                    "the report's metrics.json records them."
                )
            print(redraw(args.redraw, progress=not args.no_progress).summary)
            return 0
        if not args.folders or args.out is None:
            raise CollabError("collab report needs FOLDERS and --out OUT (or --redraw REPORT_DIR).")
        report = make_report(
            args.folders,
            args.out,
            normalisation=args.normalise,
            bounds=args.bounds,
            reps=args.reps,
            seed=args.seed,
            confidence=args.confidence,
            fallback=args.fallback,
            pairs=parse_pairs(args.pair),
            progress=not args.no_progress,
            budgets=[f for frames in args.budget for f in frames],
            versus=parse_versus(args.versus),
        )
    except CollabError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(report.summary)
    return 0
