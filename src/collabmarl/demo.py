"""``collab demo``: MAPPO and C-MAPPO on balance with the ``cpu`` preset, side by side.

The two runs train in parallel, one thread each, as separate ``collab train`` processes.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from collabmarl.errors import CollabError
from collabmarl.runs import find_runs, read_scalar

VARIANTS = {"mappo": "coalition=none", "c-mappo": "coalition=c"}
RETURN = "collection_reward_episode_reward_mean"
EVAL_RETURN = "eval_reward_episode_reward_mean"


def random_policy_return(task: str = "balance", n_envs: int = 60, seed: int = 0) -> float:
    """Mean episode return of uniform random actions on a VMAS task (one episode per env), as
    BenchMARL defines it: the reward summed over the episode, averaged over agents."""
    import torch
    import vmas

    env = vmas.make_env(task, num_envs=n_envs, device="cpu", continuous_actions=True, seed=seed)
    generator = torch.Generator().manual_seed(seed)
    env.reset()
    total = torch.zeros(n_envs)
    alive = torch.ones(n_envs, dtype=torch.bool)
    for _ in range(env.max_steps or 100):
        actions = [
            (torch.rand(n_envs, env.get_agent_action_size(a), generator=generator) * 2 - 1)
            * a.action.u_range_tensor
            for a in env.agents
        ]
        _, rewards, dones, _ = env.step(actions)
        reward = torch.stack([r.reshape(n_envs) for r in rewards]).mean(0)  # over agents
        total += torch.where(alive, reward, torch.zeros(()))
        alive &= ~dones
        if not alive.any():
            break
    return float(total.mean())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="collab demo", description=__doc__)
    parser.add_argument("--out", default="demo", help="output folder (default: demo)")
    parser.add_argument("--frames", type=int, default=180_000, help="frames per run")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.frames < 6000 or args.frames % 6000:
        raise CollabError(f"--frames={args.frames} must be a positive multiple of 6000.")

    out = Path(args.out).resolve()
    runs_dir = out / "runs"
    shutil.rmtree(runs_dir, ignore_errors=True)
    runs_dir.mkdir(parents=True)
    n_iters = args.frames // 6000
    print(f"collab demo: MAPPO and C-MAPPO on vmas/balance, {args.frames} frames each, in {out}")

    procs = {}
    for name, variant in VARIANTS.items():
        cmd = [
            sys.executable,
            "-m",
            "collabmarl.cli",
            "train",
            "algorithm=mappo",
            "task=vmas/balance",
            "experiment=cpu",
            variant,
            f"seed={args.seed}",
            "threads=1",
            f"experiment.max_n_frames={args.frames}",
            f"experiment.save_folder={runs_dir / name}",
        ]
        log = open(runs_dir / f"{name}.log", "w")  # noqa: SIM115 (closed below)
        procs[name] = (subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT), log)

    with tqdm(total=n_iters * len(procs), desc="training", unit="iter") as bar:
        while any(p.poll() is None for p, _ in procs.values()):
            time.sleep(2)
            bar.n = sum(_iterations_done(runs_dir / name) for name in procs)
            bar.refresh()
        bar.n = sum(_iterations_done(runs_dir / name) for name in procs)
        bar.refresh()
    for name, (proc, log) in procs.items():
        log.close()
        if proc.returncode != 0:
            raise CollabError(f"the {name} run failed; see {runs_dir / (name + '.log')}")

    curves = {name: _curve(runs_dir / name) for name in procs}
    random_return = random_policy_return(seed=args.seed)
    print()
    print(_table(curves, random_return))
    png = out / "learning_curves.png"
    _plot(curves, random_return, png)
    print(f"\nlearning curves: {png}")
    for name in procs:
        print(f"{name} run folder: {find_runs(runs_dir / name)[0]}")
    return 0


def _iterations_done(folder: Path) -> int:
    runs = find_runs(folder)
    try:
        return len(read_scalar(runs[0], RETURN)[0]) if runs else 0
    except CollabError:
        return 0


def _curve(folder: Path) -> dict[str, np.ndarray]:
    run = find_runs(folder)[0]
    _, frames = read_scalar(run, "counters_total_frames")
    _, returns = read_scalar(run, RETURN)
    eval_iters, eval_returns = read_scalar(run, EVAL_RETURN)
    return {
        "frames": frames,
        "return": returns,
        "eval_frames": frames[np.minimum(eval_iters, len(frames) - 1)],
        "eval_return": eval_returns,
    }


def _table(curves: dict[str, dict[str, np.ndarray]], random_return: float) -> str:
    lines = [
        "| policy | first-iteration return | final return (mean of last 3 iterations) "
        "| final evaluation return |",
        "| --- | ---: | ---: | ---: |",
        f"| random | {random_return:.2f} | | |",
    ]
    for name, c in curves.items():
        lines.append(
            f"| {name} | {c['return'][0]:.2f} | {c['return'][-3:].mean():.2f} "
            f"| {c['eval_return'][-1]:.2f} |"
        )
    return "\n".join(lines)


def _plot(curves: dict[str, dict[str, np.ndarray]], random_return: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=150)
    for (name, c), colour in zip(curves.items(), ("tab:blue", "tab:orange"), strict=False):
        ax.plot(c["frames"], c["return"], color=colour, label=f"{name} (collection)")
        ax.plot(
            c["eval_frames"],
            c["eval_return"],
            "o--",
            color=colour,
            ms=4,
            lw=1,
            label=f"{name} (evaluation)",
        )
    ax.axhline(random_return, color="grey", ls=":", label="random policy")
    ax.set_xlabel("frames")
    ax.set_ylabel("mean episode return")
    ax.set_title("vmas/balance, cpu preset, seed 0")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
