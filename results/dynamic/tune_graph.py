"""Tune the se layout's interaction-graph defaults with the label OFF (issue 12).

Rolls out trained label-off IPPO policies (results/reproduction, seed 0) and uniform random
actions on balance, discovery and wheel, and counts the coalitions that the se update rule
(collabmarl.labeling.dynamic.coalition_update, K=4) finds under each graph setting. A useful
setting finds structure in trained behaviour (more than one coalition where agents split up)
and does not split agents at random. No run here sees a label.

    python results/dynamic/tune_graph.py RUN_BALANCE RUN_DISCOVERY RUN_WHEEL
"""

import itertools
import sys

import numpy as np
import torch

from collabmarl.entropy import GraphConfig, community_nmi
from collabmarl.experiment.sources import policy_rollout
from collabmarl.experiment.task import default_layout
from collabmarl.labeling import parse_layout, resolve_labels
from collabmarl.labeling.dynamic import coalition_update, window_graph
from collabmarl.rollout import random_rollout

torch.set_num_threads(1)
TASKS = ("vmas/balance", "vmas/discovery", "vmas/wheel")
SEEDS = (0, 1, 2)
GRID = {"alpha": (1.0, 3.0, 10.0, 30.0, 100.0), "tau": (0.0, 0.2, 0.5), "window": (25,)}


def rollouts(task: str, run: str | None, seed: int):
    if run is None:
        return random_rollout(task, n_episodes=4, n_steps=100, seed=seed)
    return policy_rollout(run, n_episodes=4, seed=seed)


def main(runs: list[str]) -> None:
    print("task       policy  alpha  tau   window  n_coalitions(per seed)  NMI vs hand-set")
    for task, run in zip(TASKS, runs, strict=True):
        for policy, source in (("random", None), ("trained", run)):
            trajs = {s: rollouts(task, source, s) for s in SEEDS}
            n = trajs[0][0].positions.shape[1]
            hand = resolve_labels(parse_layout(default_layout(task)[0]), n)
            for alpha, tau, window in itertools.product(*GRID.values()):
                graph = GraphConfig(alpha=alpha, tau=tau, window=window, gamma=0.01)
                counts, nmis = [], []
                for s in SEEDS:
                    u = coalition_update(window_graph(trajs[s], graph), np.zeros(n, int), 4)
                    counts.append(u.n_coalitions)
                    nmis.append(community_nmi(u.labels, hand))
                print(
                    f"{task[5:]:10s} {policy:7s} {alpha:5.1f} {tau:5.2f} {window:6d}  "
                    f"{str(counts):22s}  {np.mean(nmis):.2f}"
                )


if __name__ == "__main__":
    main(sys.argv[1:])
