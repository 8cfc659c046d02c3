"""The disk a run holds at its peak, with a list of frames to keep (issue 26).

A QMIX checkpoint holds the replay buffer (300k frames under the ``cpu`` preset: 234 MB on
balance). A grid's ``keep_checkpoints: [F, ...]`` turns off BenchMARL's rotation, and a run used
to keep every checkpoint it wrote until its end pruned them to the list. It now deletes the
others as it trains. This trains the same QMIX run on balance (``cpu`` preset, a checkpoint
every iteration, two frames listed) twice in one process, side by side:

- ``listed``: ``keep_checkpoints: [12000, 30000]``, what a budget study runs;
- ``every``: ``keep_checkpoints: all`` with the rotation off, which is what a run with a list
  held while it trained before it pruned as it went.

A thread samples the bytes and the number of the files under each run's ``checkpoints/`` every
50 ms (the temporary file of a checkpoint being written included), and prints the peak of each,
and what each run kept once done.

Usage: .venv/bin/python benchmarks/checkpoint_peak.py [--iters 10]
"""

from __future__ import annotations

import argparse
import tempfile
import threading
import time
from pathlib import Path

import torch

from collabmarl.runs import checkpoint_frames
from collabmarl.sweep.executors import LocalExecutor
from collabmarl.sweep.grid import GridSpec
from collabmarl.sweep.runner import run_sweep

FRAMES_PER_ITER = 6000
"""The ``cpu`` preset's frames per iteration for an off-policy algorithm."""


class _Peak(threading.Thread):
    """Samples the checkpoint files under ``folder`` until stopped."""

    def __init__(self, folder: Path):
        super().__init__(daemon=True)
        self.folder = folder
        self.bytes = 0
        self.files = 0
        self.done = threading.Event()

    def run(self) -> None:
        while not self.done.is_set():
            sizes = []
            for path in self.folder.rglob("checkpoints/*"):
                try:
                    sizes.append(path.stat().st_size)
                except FileNotFoundError:  # renamed or deleted between the listing and the stat
                    continue
            self.bytes = max(self.bytes, sum(sizes))
            self.files = max(self.files, len(sizes))
            time.sleep(0.05)


def _train(keep: str | list[int], iters: int, root: Path) -> tuple[_Peak, list[int]]:
    overrides = [f"experiment.max_n_iters={iters}"]
    if keep == "all":
        overrides.append("experiment.keep_checkpoints_num=null")
    grid = GridSpec(
        tasks=["vmas/balance"], algorithms=["qmix"], variants=["none"], seeds=[0],
        experiment="cpu", overrides=overrides, checkpoint_interval=FRAMES_PER_ITER,
        keep_checkpoints=keep, evaluate_episodes=2,
    )  # fmt: skip
    sweep = root / ("listed" if isinstance(keep, list) else "every")
    sweep.mkdir()
    peak = _Peak(sweep)
    peak.start()
    status = run_sweep(grid, sweep, LocalExecutor(), progress=False)
    peak.done.set()
    peak.join()
    (record,) = status.runs.values()
    if record.state != "done":
        raise SystemExit(f"the {sweep.name} run ended {record.state}: {record.error}")
    kept = sorted(checkpoint_frames(p) for p in sweep.rglob("checkpoints/checkpoint_*.pt"))
    return peak, kept


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iters", type=int, default=10, help="iterations a run (default 10)")
    args = parser.parse_args()
    if args.iters < 6:
        parser.error(f"--iters {args.iters}: the listed frames need at least 6 iterations")
    torch.set_num_threads(1)
    listed = [2 * FRAMES_PER_ITER, 5 * FRAMES_PER_ITER]
    print(f"QMIX on balance, cpu preset, {args.iters} iterations of {FRAMES_PER_ITER} frames, "
          "a checkpoint each; one thread")  # fmt: skip
    print("| keep_checkpoints | peak files | peak MB | kept once done |")
    print("| --- | ---: | ---: | --- |")
    rows = {}
    with tempfile.TemporaryDirectory(prefix="checkpoint-peak-") as tmp:
        for keep in (listed, "all"):
            peak, kept = _train(keep, args.iters, Path(tmp))
            name = f"{listed} (pruned as it trains)" if keep == listed else "all, rotation off"
            rows[name] = peak
            frames = ", ".join(f"{f:,}" for f in kept)
            print(f"| {name} | {peak.files} | {peak.bytes / 1e6:,.0f} | {frames} |")
    pruned, every = rows.values()
    print(f"\npeak disk, pruned / every checkpoint: {pruned.bytes / every.bytes:.2f}")


if __name__ == "__main__":
    main()
