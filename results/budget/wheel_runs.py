"""Issue 26: what each wheel run of the budget study did, run by run.

Wheel's runs mostly stopped short of their 3M frames (their losses turned NaN), so the report's
aggregates at the later budgets rest on one or two runs. This prints one row per run, from the
committed files alone: its state, the frames of its last logged iteration, its score on the 100
evaluation episodes at each budget it reached (``collab_eval.json``) and its policy's entropy in
the first iteration and at its lowest (``train_agents_entropy``). It draws ``wheel_runs.png``
beside this script, or into the path given second: each run's evaluation return during training
(BenchMARL's own evaluations, every 30k frames) and its policy's entropy, against frames, with a
cross where a run stopped short. Usage::

    .venv/bin/python results/budget/wheel_runs.py results/budget/sweep \
        > results/budget/wheel_runs.md
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from collabmarl.runs import evaluated_returns, find_runs, read_scalar  # noqa: E402
from collabmarl.sweep.grid import expand, load_grid  # noqa: E402
from collabmarl.sweep.status import RunFiles, read_json  # noqa: E402

HERE = Path(__file__).parent
GRID = load_grid(HERE / "grid-wheel.yaml")
BUDGETS = sorted(GRID.keep_checkpoints)  # the frames the study scores
RANDOM = -4.97  # a uniform random policy's mean return on wheel (learnability/README.md)
STYLES = {"mappo": "tab:blue", "c-mappo": "tab:orange", "c1h-mappo": "tab:green"}
SEEDS = ("-", "--", ":")


def _runs(sweep: Path) -> list[dict]:
    runs = []
    for spec in expand(GRID):
        files = RunFiles.of(sweep, spec.run_id)
        result = read_json(files.result)
        (run,) = find_runs(files.folder)
        scores = evaluated_returns(run)
        steps, frames = read_scalar(run, "counters_total_frames")
        at = dict(zip(steps.tolist(), frames.tolist(), strict=True))
        # the iteration whose loss turned NaN logged its training scalars, not its counters
        eval_steps, returns = read_scalar(run, "eval_reward_episode_reward_mean")
        entropy_steps, entropy = read_scalar(run, "train_agents_entropy")
        logged = [(at[s], e) for s, e in zip(entropy_steps.tolist(), entropy.tolist(), strict=True)
                  if s in at]  # fmt: skip
        runs.append({
            "algorithm": spec.variant, "seed": spec.seed, "state": result["state"],
            "frames": int(frames[-1]), "scores": scores,
            "eval": ([at[s] for s in eval_steps.tolist()], returns.tolist()),
            "entropy": ([f for f, _ in logged], [e for _, e in logged]),
        })  # fmt: skip
    return sorted(runs, key=lambda r: (list(STYLES).index(r["algorithm"]), r["seed"]))


def _score(run: dict, frames: int) -> str:
    returns = run["scores"].get(frames)
    return "–" if returns is None else f"{sum(returns) / len(returns):.2f}"


def _table(runs: list[dict]) -> None:
    print("Mean return on the 100 evaluation episodes at each budget (– where the run did not")
    print(f"reach it); a uniform random policy scores {RANDOM}. Entropy: the policy's, in the")
    print("first iteration and at its lowest.\n")
    header = ["run", "state", "last iteration at", *(f"{f:,}" for f in BUDGETS), "entropy"]
    print("| " + " | ".join(header) + " |")
    print("| --- | --- |" + " ---: |" * (len(header) - 2))
    for run in runs:
        first, lowest = run["entropy"][1][0], min(run["entropy"][1])
        cells = [f"{run['algorithm']} s{run['seed']}", run["state"], f"{run['frames']:,}"]
        cells += [_score(run, f) for f in BUDGETS] + [f"{first:+.2f} → {lowest:+.2f}"]
        print("| " + " | ".join(cells) + " |")


def _figure(runs: list[dict], path: Path) -> None:
    fig, (ret, ent) = plt.subplots(1, 2, figsize=(7.0, 3.2))
    top = 3.0  # entropy shoots up in the last iterations of some runs: shown as a cross at the top
    for run in runs:
        style = {"color": STYLES[run["algorithm"]], "linestyle": SEEDS[run["seed"]], "lw": 1}
        for ax, key in ((ret, "eval"), (ent, "entropy")):
            xs, ys = run[key]
            ax.plot([x / 1e6 for x in xs], ys, label=f"{run['algorithm']} s{run['seed']}", **style)
            if run["state"] != "done":
                ax.plot(xs[-1] / 1e6, min(ys[-1], top), "x", color=style["color"], ms=6)
    ret.axhline(RANDOM, color="grey", lw=0.8, ls="--")
    ret.set(xlabel="frames (millions)", ylabel="evaluation return (10 episodes)",
            title="return; random policy dashed")  # fmt: skip
    ent.set(xlabel="frames (millions)", ylabel="policy entropy", ylim=(-15, top),
            title="entropy; x where a run stopped")  # fmt: skip
    handles, labels = ret.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=5, fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    fig.savefig(path, dpi=150, metadata={"Software": None})
    plt.close(fig)


def main(sweep: Path, figure: Path) -> None:
    runs = _runs(sweep)
    _table(runs)
    _figure(runs, figure)


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]) if len(sys.argv) > 2 else HERE / "wheel_runs.png")
