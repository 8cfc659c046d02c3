"""Resuming a BenchMARL run from a checkpoint without losing or doubling its logged history.

BenchMARL's restore (``experiment.restore_file=``) brings back the model, the optimisers and the
counters, but not the run's logs as they were at the checkpoint:

- the csv logger appends, so the iterations trained after the checkpoint, which are trained
  again, would appear twice (:func:`truncate_scalars` drops them first);
- the marl-eval json writer starts empty and rewrites the whole file at the next evaluation,
  which would drop every evaluation before the checkpoint (:func:`read_json_history` and
  :func:`restore_json_history` put them back);
- a dynamic layout's ``coalitions.jsonl`` appends too (:func:`truncate_coalitions` drops the
  updates after the checkpoint).

``collab train experiment.restore_file=`` and the sweep worker both go through
:func:`~collabmarl.experiment.build.build_experiment`, which applies these repairs.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import torch

from collabmarl.atomic import atomic_write_json, atomic_write_text, whole_lines
from collabmarl.errors import CollabError
from collabmarl.runs import (
    COALITIONS_FILE,
    DamagedCheckpoint,
    checkpoint_record,
    read_jsonl,
    read_marl_eval,
    verify_checkpoint,
    write_jsonl,
)

__all__ = [
    "checkpoint_counters",
    "load_checkpoint",
    "truncate_coalitions",
    "truncate_scalars",
    "read_json_history",
    "restore_json_history",
]


def load_checkpoint(
    checkpoint: str | Path, map_location: Any = None, *, trust_run: bool = False
) -> dict[str, Any]:
    """A BenchMARL checkpoint, checked against its record, then loaded with
    ``torch.load(weights_only=True)``.

    Every command that uses a checkpoint (a resume, ``collab evaluate``, ``collab render``, a
    dynamic layout's labels) loads it here, so each gets the check
    (:func:`~collabmarl.runs.verify_checkpoint`: its size and sha256 against the record written
    with it; a run written before records is loaded unchecked, with a warning). A BenchMARL
    checkpoint (losses, replay buffers, collector, counters) holds only tensors and plain
    containers, which the weights-only unpickler reads without running code; anything else in
    the file is refused. ``trust_run`` loads it as a full pickle instead.

    Raises:
        DamagedCheckpoint: if the file fails its check, or does not load. A file of a run
            written before records that the weights-only unpickler refuses is taken for
            damaged too (a cut or changed byte reads as an unknown class).
        CollabError: if a file that passes its check holds objects that the weights-only
            unpickler refuses.
    """
    verify_checkpoint(checkpoint)
    try:
        data = torch.load(checkpoint, map_location=map_location, weights_only=not trust_run)
    except pickle.UnpicklingError as err:
        why = _first_line(err.__context__ or err)  # torch's own message is about the option
        if checkpoint_record(checkpoint).is_file():  # the file as written: refused for what it is
            raise CollabError(
                f"checkpoint {checkpoint} holds more than tensors and plain data ({why}); "
                "loading it could run code. Pass --trust-run only if you trust whoever made it."
            ) from None
        raise DamagedCheckpoint(
            checkpoint,
            f"it does not load weights-only ({why}): it was cut short or changed, or it holds "
            "more than tensors and plain data (then pass --trust-run only if you trust whoever "
            "made it)",
        ) from None
    except Exception as err:
        raise DamagedCheckpoint(
            checkpoint, f"it does not load ({type(err).__name__}: {_first_line(err)})"
        ) from err
    if not isinstance(data, dict) or not isinstance(data.get("state"), dict):
        raise DamagedCheckpoint(checkpoint, "it is not a BenchMARL checkpoint (no 'state')")
    return data


def _first_line(err: BaseException) -> str:
    lines = str(err).strip().splitlines()
    return lines[0][:200] if lines else type(err).__name__


def checkpoint_counters(checkpoint: str | Path, *, trust_run: bool = False) -> dict[str, int]:
    """``total_frames`` and ``n_iters_performed`` saved in a BenchMARL checkpoint.

    Raises:
        CollabError: if the file fails its check or does not load (see
            :func:`load_checkpoint`).
    """
    state = load_checkpoint(checkpoint, map_location="cpu", trust_run=trust_run)["state"]
    try:
        return {
            "total_frames": int(state["total_frames"]),
            "n_iters_performed": int(state["n_iters_performed"]),
        }
    except (KeyError, TypeError, ValueError, RuntimeError) as err:
        raise DamagedCheckpoint(
            checkpoint, f"its counters are unreadable ({type(err).__name__}: {err})"
        ) from None


def truncate_scalars(run_folder: str | Path, n_iters: int) -> None:
    """Drop the csv rows of iterations ``>= n_iters``: a run resumed from a checkpoint taken
    after ``n_iters`` iterations logs them again. A torn last row (no newline: its write was
    cut short) is dropped too. Each file is rewritten atomically."""
    run_folder = Path(run_folder)
    for csv in (run_folder / run_folder.name / "scalars").glob("*.csv"):
        text = csv.read_text()
        lines = [line for line in whole_lines(text) if line]
        kept = [line for line in lines if int(float(line.split(",", 1)[0])) < n_iters]
        if len(kept) != len(lines) or (text and not text.endswith("\n")):
            atomic_write_text(csv, "".join(line + "\n" for line in kept), "a csv file")


def truncate_coalitions(run_folder: str | Path, n_iters: int) -> None:
    """Drop the lines of ``RUN/coalitions.jsonl`` from iterations ``>= n_iters`` (and a torn
    last line): a run resumed from a checkpoint taken after ``n_iters`` iterations relabels
    them again."""
    path = Path(run_folder) / COALITIONS_FILE
    if not path.is_file():
        return
    records = read_jsonl(path)
    kept = [r for r in records if int(r.get("iteration", -1)) < n_iters]
    if len(kept) != len(records) or not path.read_bytes().endswith(b"\n"):
        write_jsonl(path, kept)


def read_json_history(run_folder: str | Path) -> dict[str, Any] | None:
    """The one seed's entry of the run's marl-eval json, or None if there is none."""
    found = read_marl_eval(run_folder)
    return None if found is None else found.entry


def restore_json_history(experiment: Any, history: dict[str, Any]) -> None:
    """Put the evaluations up to the restored ``total_frames`` back into the experiment's
    marl-eval json writer, recompute ``absolute_metrics`` (the best of each metric) over them,
    and write the file."""
    writer = getattr(experiment.logger, "json_writer", None)
    if writer is None:
        return
    frames = experiment.total_frames
    steps = {
        k: v
        for k, v in history.items()
        if k.startswith("step_") and isinstance(v, dict) and v.get("step_count", 0) <= frames
    }
    writer.run_data.update(steps)
    best: dict[str, list[float]] = {}
    for values in steps.values():
        for metric, items in values.items():
            if metric != "step_count" and isinstance(items, list) and items:
                best[metric] = [max([max(items), *best.get(metric, [])])]
    writer.run_data["absolute_metrics"] = best
    atomic_write_json(writer.path, writer.data)
