"""Train MAPPO with a coalition label from Python, then score its final policy.

    python examples/train_with_label.py --out runs            # the cpu preset: a few minutes
    python examples/train_with_label.py --out runs --smoke    # one tiny iteration: seconds

The overrides are those of ``collab train`` (``collab train --help`` lists them).
"""

from __future__ import annotations

import argparse

from collabmarl.experiment.build import build_experiment, compose_config
from collabmarl.experiment.sources import episode_returns, random_return


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="folder for the run folder")
    parser.add_argument("--smoke", action="store_true", help="one tiny iteration")
    args = parser.parse_args()

    preset = "smoke" if args.smoke else "cpu"
    spec = compose_config(
        [
            "algorithm=mappo",
            "task=vmas/balance",
            "coalition.layout=contiguous:2",  # agents 0-1 and 2-3: the left and right pair
            f"experiment={preset}",
            f"experiment.save_folder={args.out}",
        ]
    )
    experiment = build_experiment(spec)
    experiment.run()
    print(f"run folder: {experiment.folder_name}")

    episodes = 4 if args.smoke else 100
    returns, _, _, run = episode_returns(experiment.folder_name, episodes=episodes, seed=0)
    trained = sum(returns) / len(returns)
    floor = random_return("vmas/balance", episodes=episodes)
    print(
        f"{run['algorithm']} after {run['frames']} frames: mean return {trained:.2f} "
        f"over {episodes} deterministic episodes (random actions: {floor:.2f})"
    )


if __name__ == "__main__":
    main()
