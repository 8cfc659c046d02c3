"""Issue 35, section 2: the label-off MAPPO tuning runs on wheel, one row per run.

Each row, from the committed files alone: the candidate, what it changes from the ``cpu``
preset (its grid's overrides other than ``max_n_frames``), the seed, its normalised score on
the 100 evaluation episodes at each budget it reached (``collab_eval.json``, on the scale of
``results/budget/bounds.yaml``) and where it diverged. Usage::

    .venv/bin/python results/wheel/tuning_runs.py > results/wheel/tuning_runs.md
"""

from __future__ import annotations

from pathlib import Path

from collabmarl.runs import evaluated_returns, find_runs
from collabmarl.stats.normalise import read_bounds
from collabmarl.sweep.grid import expand, load_grid
from collabmarl.sweep.status import RunFiles, read_json

HERE = Path(__file__).parent
CANDIDATES = ("scale01", "ent1e-3", "lr5e-5", "gaussian")
SWEEPS = (HERE / "tuning" / "sweep", HERE / "tuning" / "seeds")  # seed 100, then 101-102
BOUNDS = read_bounds(HERE.parent / "budget" / "bounds.yaml", ["wheel"])


def _normalised(returns: list[float]) -> float:
    return float(BOUNDS.apply("wheel", sum(returns) / len(returns)))


def _rows() -> list[list[str]]:
    rows = []
    for candidate in CANDIDATES:
        grid = load_grid(HERE / "tuning" / f"grid-{candidate}.yaml")
        frames = "experiment.max_n_frames="
        change = ", ".join(f"`{o}`" for o in grid.overrides if not o.startswith(frames))
        final = int(next(o for o in grid.overrides if o.startswith(frames)).removeprefix(frames))
        budgets = [*sorted(grid.keep_checkpoints), final]
        for spec in expand(grid):
            sweep = next(s for s in SWEEPS if RunFiles.of(s, spec.run_id).result.is_file())
            # a diverged run's progress holds the frames of the iteration whose loss was NaN
            files = RunFiles.of(sweep, spec.run_id)
            result, progress = read_json(files.result), read_json(files.progress)
            (run,) = find_runs(files.folder)
            scores = evaluated_returns(run)
            cells = [f"{_normalised(scores[f]):.2f}" if f in scores else "–" for f in budgets]
            diverged = f"at {progress['frames']:,}" if result["state"] == "failed" else "no"
            rows.append([f"`{candidate}`", change, str(spec.seed), *cells, diverged])
            change = ""
    return rows


def main() -> None:
    print("Normalised score on the 100 evaluation episodes at each budget (– where the run did")
    print("not reach it), on the scale of results/budget/bounds.yaml.\n")
    print("| candidate | change from cpu | seed | 480k | 960k | 1.002M | diverged |")
    print("| --- | --- | ---: | ---: | ---: | ---: | --- |")
    for row in _rows():
        print("| " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
