"""Issue 9, step 1: does each algorithm learn under the preset it will use, with no label?

Prints, per task and algorithm: the mean collection return of the first iteration, the mean
of the last 3 iterations, and the final policy's mean return over the 100 deterministic episodes
of ``collab evaluate`` (``collab_eval.json``); beside them, uniform random actions on 600
episodes of the same task settings (BenchMARL's task config, as the runs trained). Usage::

    .venv/bin/python results/reproduction/learnability/summarise.py SWEEP...
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from collabmarl.experiment.sources import random_return
from collabmarl.report.loading import load_results
from collabmarl.runs import read_scalar

RETURN = "collection_reward_episode_reward_mean"


def main(folders: list[str]) -> None:
    results = load_results(folders)
    table = results.runs.sort_values(["task", "base"])
    print(
        "| task | algorithm | random policy | first iteration | last 3 iterations "
        "| final policy, 100 episodes |"
    )
    print("| --- | --- | ---: | ---: | ---: | ---: |")
    randoms: dict[str, float] = {}
    for _, row in table.iterrows():
        if row["variant"] or row["seed"] != 0:
            continue
        task = str(row["task"])
        if task not in randoms:
            randoms[task] = random_return(f"vmas/{task}", episodes=600, seed=0)
        _, values = read_scalar(row["run"], RETURN)
        evaluation = json.loads((Path(row["run"]) / "collab_eval.json").read_text())
        print(
            f"| {task} | {row['algorithm']} | {randoms[task]:.2f} | {values[0]:.2f} | "
            f"{values[-3:].mean():.2f} | {evaluation['mean_return']:.2f} |"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
