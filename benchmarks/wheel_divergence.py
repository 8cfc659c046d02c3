"""Why MAPPO diverges on wheel under the ``cpu`` preset: the run-level reproducer (issue 35).

``tests/experiment/test_divergence.py`` shows the mechanism on TorchRL's distribution and loss
alone. This shows it in a real run: ``mappo`` with no label on ``vmas/wheel``, ``cpu`` preset,
trained from frame 0 until it diverges (or reaches ``--max-frames``), a checkpoint every
iteration (the newest two kept). Every update of every iteration is watched:

- of each collected batch: the largest pre-tanh mean ``|loc|``, the smallest scale, the share of
  stored actions at TanhNormal's clamp (``|tanh| = 1 - 1e-6``, pre-image 7.25) and the largest
  ``(|loc| - 7.25) / scale`` among them, that is how many scales past the clamp the policy put
  its mean (past sqrt(2 * 88.7 / 2) = 9.4, a log-ratio can exceed log(float32 max) = 88.7);
- of each minibatch update: the largest PPO log-ratio, whether ``loss_objective`` is finite,
  whether the gradient before ``clip_grad_norm_`` is finite, inf or NaN, and after it.

When the run raises ``Diverged``, it is rebuilt from its last checkpoint (the iteration before)
and trained one more iteration under the same probes, to see whether the divergence comes back.
It prints the last iterations before the divergence, the first update with anything non-finite
in it, the same for the resumed iteration, and draws the batch statistics against frames.

Usage: .venv/bin/python benchmarks/wheel_divergence.py [--seed 0] [--max-frames 3000000]
           [--out results/wheel/divergence] [--redraw]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402

from collabmarl.atomic import atomic_write_bytes, atomic_write_json  # noqa: E402
from collabmarl.experiment.build import build_experiment, compose_config  # noqa: E402
from collabmarl.experiment.collab import Diverged  # noqa: E402
from collabmarl.runs import checkpoints  # noqa: E402

CLAMP = 1 - torch.finfo(torch.float32).resolution
"""Where TorchRL 0.11's SafeTanhTransform clamps tanh: a stored action is at most this."""
PRE_IMAGE = math.atanh(CLAMP)
EXP_OVERFLOW = math.log(torch.finfo(torch.float32).max)


class Probe:
    """Records, per iteration, the collected batch's statistics and each update's terms."""

    def __init__(self, experiment: Any) -> None:
        self.iterations: list[dict[str, Any]] = []
        self.experiment = experiment
        self._patch(experiment)

    def _patch(self, experiment: Any) -> None:
        (group,) = experiment.train_group_map
        self.group = group
        spec = experiment.action_spec[(group, "action")].space
        self.mid = (spec.high + spec.low) / 2
        self.half = (spec.high - spec.low) / 2
        collected = experiment._on_batch_collected
        loss = experiment.losses[group]
        self.log_prob_key = loss.tensor_keys.sample_log_prob
        log_weight = loss._log_weight
        forward = loss.forward
        grad_clip = experiment._grad_clip
        params = [p for p in loss.parameters() if p.requires_grad]

        def on_batch_collected(batch):
            self._batch(batch)
            return collected(batch)

        def probed_log_weight(tensordict, adv_shape):
            out = log_weight(tensordict, adv_shape)
            lw = out[0].detach()
            finite = lw[torch.isfinite(lw)]
            update = self.iterations[-1]["updates"][-1]
            update["log_ratio_max"] = finite.max().item() if finite.numel() else None
            update["log_ratio_nan"] = int(torch.isnan(lw).sum())
            update["log_ratio_inf"] = int(torch.isinf(lw).sum())
            update["ratio_inf"] = int((finite > EXP_OVERFLOW).sum())
            return out

        def probed_forward(tensordict):
            self.iterations[-1]["updates"].append(
                {"weights_finite": all(torch.isfinite(p).all().item() for p in params)}
            )
            out = forward(tensordict)
            update = self.iterations[-1]["updates"][-1]
            for key in ("loss_objective", "loss_critic"):
                update[f"{key}_finite"] = bool(torch.isfinite(out[key]).all())
            return out

        def probed_grad_clip(optimizer):
            grads = [
                p.grad for g in optimizer.param_groups for p in g["params"] if p.grad is not None
            ]
            update = self.iterations[-1]["updates"][-1]
            if not any(key.startswith("grad_before") for key in update):
                update["grad_before_clip"] = _state(grads)
                norm = grad_clip(optimizer)
                update["grad_after_clip"] = _state(grads)
                update["grad_norm"] = float(norm)
                return norm
            return grad_clip(optimizer)

        experiment._on_batch_collected = on_batch_collected
        loss._log_weight = probed_log_weight
        loss.forward = probed_forward
        experiment._grad_clip = probed_grad_clip

    def _batch(self, batch: Any) -> None:
        group = self.group
        loc = batch[(group, "loc")].detach()
        scale = batch[(group, "scale")].detach()
        u = ((batch[(group, "action")] - self.mid) / self.half).abs()
        at_clamp = u >= CLAMP - 1e-6
        past = (loc.abs() - PRE_IMAGE) / scale
        stored = batch[self.log_prob_key].detach()
        stored_finite = stored[torch.isfinite(stored)]
        self.iterations.append(
            {
                "frames": self.experiment.total_frames,
                "loc_abs_max": loc.abs().max().item(),
                "scale_min": scale.min().item(),
                "at_clamp": at_clamp.float().mean().item(),
                "scales_past_clamp_max": past[at_clamp].max().item() if at_clamp.any() else None,
                "stored_log_prob_min": stored_finite.min().item()
                if stored_finite.numel()
                else None,
                "stored_log_prob_nonfinite": int((~torch.isfinite(stored)).sum()),
                "updates": [],
            }
        )


def _state(grads: list[torch.Tensor]) -> str:
    if any(torch.isnan(g).any() for g in grads):
        return "nan"
    if any(torch.isinf(g).any() for g in grads):
        return "inf"
    return "finite"


def first_fault(iteration: dict[str, Any]) -> tuple[int, dict[str, Any]] | None:
    """The first update of ``iteration`` with anything non-finite, and its index."""
    for index, update in enumerate(iteration["updates"]):
        bad = (
            not update["weights_finite"]
            or update.get("ratio_inf", 0)
            or update.get("log_ratio_nan", 0)
            or update.get("log_ratio_inf", 0)
            or not update.get("loss_objective_finite", True)
            or update.get("grad_before_clip", "finite") != "finite"
        )
        if bad:
            return index, update
    return None


def summary(iteration: dict[str, Any]) -> dict[str, Any]:
    updates = iteration["updates"]
    ratios = [u["log_ratio_max"] for u in updates if u.get("log_ratio_max") is not None]
    norms = [u["grad_norm"] for u in updates if "grad_norm" in u and math.isfinite(u["grad_norm"])]
    return {
        "frames": iteration["frames"],
        "loc_abs_max": iteration["loc_abs_max"],
        "scale_min": iteration["scale_min"],
        "at_clamp": iteration["at_clamp"],
        "scales_past_clamp_max": iteration["scales_past_clamp_max"],
        "stored_log_prob_min": iteration["stored_log_prob_min"],
        "stored_log_prob_nonfinite": iteration["stored_log_prob_nonfinite"],
        "log_ratio_max": max(ratios) if ratios else None,
        "grad_norm_max": max(norms) if norms else None,
    }


def fmt(value: Any, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def _not_finite(count: int) -> str:
    return f" ({count} not finite)" if count else ""


def table(rows: list[dict[str, Any]]) -> str:
    head = (
        "| frames | max abs loc | min scale | at clamp | max scales past clamp | max log-ratio "
        "| max grad norm | min stored log-prob |\n" + "| ---: " * 8 + "|"
    )
    lines = [
        f"| {r['frames']:,} | {r['loc_abs_max']:.2f} | {r['scale_min']:.4f} | {r['at_clamp']:.1%} "
        f"| {fmt(r['scales_past_clamp_max'], '.1f')} | {fmt(r['log_ratio_max'], '.2f')} "
        f"| {fmt(r['grad_norm_max'], '.3g')} | {fmt(r['stored_log_prob_min'], '.1f')}"
        f"{_not_finite(r['stored_log_prob_nonfinite'])} |"
        for r in rows
    ]
    return "\n".join([head, *lines])


def describe(label: str, iteration: dict[str, Any]) -> str:
    found = first_fault(iteration)
    if found is None:
        return f"{label}: every update finite ({len(iteration['updates'])} updates)."
    index, update = found
    terms = ", ".join(f"{k}={v}" for k, v in update.items())
    return (
        f"{label}: first non-finite update is #{index + 1} of {len(iteration['updates'])} in the "
        f"iteration that reached {iteration['frames']:,} frames: {terms}"
    )


def plot(rows: list[dict[str, Any]], path: Path, title: str) -> None:
    frames = [r["frames"] / 1e3 for r in rows]
    series = [
        ("max |loc| (pre-tanh)", "loc_abs_max", PRE_IMAGE, "clamp's pre-image 7.25"),
        ("min scale", "scale_min", 0.01, "floor 0.01"),
        ("share of actions at the clamp", "at_clamp", None, None),
        ("max scales past the clamp", "scales_past_clamp_max", 9.4, "9.4: a ratio can overflow"),
        ("max PPO log-ratio", "log_ratio_max", EXP_OVERFLOW, "88.7: exp overflows"),
    ]
    fig, axes = plt.subplots(len(series), 1, figsize=(8, 11), sharex=True)
    for ax, (name, key, line, line_label) in zip(axes, series, strict=True):
        values = [float("nan") if r[key] is None else r[key] for r in rows]
        ax.plot(frames, values, lw=1)
        if line is not None:
            ax.axhline(line, color="tab:red", ls="--", lw=0.8, label=line_label)
            ax.legend(loc="upper left", fontsize=8)
        ax.set_ylabel(name, fontsize=8)
        if key == "scale_min":
            ax.set_yscale("log")
        if key == "log_ratio_max":
            ax.set_yscale("symlog", linthresh=1)
            ax.set_ylim(bottom=0)
    axes[-1].set_xlabel("frames (thousands)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    with tempfile.TemporaryFile() as buffer:
        fig.savefig(buffer, format="png", dpi=110, metadata={"Software": None})
        buffer.seek(0)
        atomic_write_bytes(path, buffer.read(), "the divergence plot")
    plt.close(fig)


def overrides(seed: int, folder: Path, max_frames: int) -> list[str]:
    return [
        "algorithm=mappo",
        "task=vmas/wheel",
        "experiment=cpu",
        "coalition=none",
        f"seed={seed}",
        f"experiment.max_n_frames={max_frames}",
        f"experiment.save_folder={folder}",
        "experiment.checkpoint_interval=6000",
        "experiment.keep_checkpoints_num=2",
        "experiment.evaluation=false",
        "experiment.loggers=[csv]",
    ]


def resume_one_iteration(
    seed: int, folder: Path, frames: int, checkpoint: Path
) -> tuple[Probe, str | None]:
    """The run of ``checkpoint`` rebuilt and trained to ``frames`` under a new probe; the
    probe and the ``Diverged`` message, if it diverged again."""
    resumed = build_experiment(
        compose_config([*overrides(seed, folder, frames), f"experiment.restore_file={checkpoint}"])
    )
    probe = Probe(resumed)
    try:
        resumed.run()
        return probe, None
    except Diverged as err:
        return probe, str(err)
    finally:
        resumed.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-frames", type=int, default=3_000_000)
    parser.add_argument("--out", type=Path, default=Path("results/wheel/divergence"))
    parser.add_argument(
        "--redraw", action="store_true", help="draw the figure again from the JSON in --out"
    )
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    name = f"mappo_wheel_s{args.seed}"
    title = f"mappo, wheel, cpu preset, seed {args.seed}"
    if args.redraw:
        rows = json.loads((args.out / f"{name}.json").read_text())["iterations"]
        plot(rows, args.out / f"{name}.png", title)
        return 0

    with tempfile.TemporaryDirectory() as tmp:
        experiment = build_experiment(
            compose_config(overrides(args.seed, Path(tmp), args.max_frames))
        )
        probe = Probe(experiment)
        start = time.time()
        error = None
        try:
            experiment.run()
        except Diverged as err:
            error = err
        print(f"trained {experiment.total_frames:,} frames in {time.time() - start:.0f} s")
        rows = [summary(i) for i in probe.iterations]
        result: dict[str, Any] = {"seed": args.seed, "iterations": rows}
        if error is None:
            print(f"no divergence by {experiment.total_frames:,} frames")
        else:
            print(f"Diverged: {error}")
            last = checkpoints(experiment.folder_name)[0]
            print(describe("run", probe.iterations[-1]))
            again, repeat = resume_one_iteration(
                args.seed, Path(tmp), experiment.total_frames, last
            )
            print(
                f"resumed from {last.name}: {'Diverged: ' + repeat if repeat else 'no divergence'}"
            )
            print(describe("resumed", again.iterations[-1]))
            result["diverged"] = str(error)
            result["first_fault"] = first_fault(probe.iterations[-1])
            result["resumed_from"] = last.name
            result["resumed_diverged"] = repeat
            result["resumed_first_fault"] = first_fault(again.iterations[-1])
        experiment.close()

    print("\nthe last 12 iterations:\n" + table(rows[-12:]))
    print("\nevery 10th iteration:\n" + table(rows[::10]))
    atomic_write_json(args.out / f"{name}.json", result, "the probe's record", indent=1)
    plot(rows, args.out / f"{name}.png", title)
    print(f"wrote {args.out}/{name}.json and .png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
