"""`collab render` of a run whose labels changed in training: each checkpoint is coloured by the
labels in force when it was saved, as coalitions.jsonl records them, not by the starting ones."""

import json

import numpy as np
import pytest
from PIL import Image

from collabmarl.cli import main
from collabmarl.errors import CollabError
from collabmarl.experiment.sources import dynamic_labels_set
from collabmarl.runs import COALITIONS_FILE, append_jsonl

SMALL = ["--steps", "1", "--size", "320", "--trail", "0"]


def near(image, rgb01, tol=25.0):
    """Pixels within ``tol`` (per channel) of an agent of colour ``rgb01`` drawn at alpha 0.9."""
    target = (0.9 * np.asarray(rgb01) + 0.1) * 255
    return int((np.abs(image.astype(float) - target) <= tol).all(-1).sum())


def test_each_checkpoint_is_coloured_by_the_labels_it_was_saved_with(dynamic_run, tmp_path):
    history = dynamic_run / COALITIONS_FILE
    before = history.read_bytes()
    lines = [json.loads(line) for line in before.decode().splitlines()]
    written = {r["frames"]: r["groups"]["agents"]["labels"] for r in lines}
    assert written == {200: [0, 0, 0, 1], 400: [0, 1, 1, 1]}  # the fixture's premise

    single, compare = tmp_path / "single", tmp_path / "compare"
    assert main(["render", str(dynamic_run), "--out", str(single), *SMALL]) == 0
    first = dynamic_run / "checkpoints" / "checkpoint_200.pt"
    assert main(["render", "--compare", str(first), str(dynamic_run), "--out", str(compare),
                 *SMALL]) == 0  # fmt: skip

    latest = json.loads((single / "render.json").read_text())
    panels = json.loads((compare / "compare.json").read_text())["panels"]
    assert latest["labels"] == panels[1]["labels"] == written[400]  # the run: its newest
    assert panels[0]["labels"] == written[200]  # not the newest labels, nor the start's
    assert latest["label_update"] == {"iteration": 1, "frames": 400}
    assert panels[0]["label_update"] == {"iteration": 0, "frames": 200}

    # one colour per label, the same in both panels: agents 1 and 2 change colour with the label
    colour = {}
    for meta in (panels[0], latest):
        for label, rgb in zip(meta["labels"], meta["colors"], strict=True):
            colour.setdefault(label, set()).add(tuple(rgb))
    assert all(len(c) == 1 for c in colour.values()) and len(colour) == 2
    assert panels[0]["colors"][1] != latest["colors"][1]

    # and so in the picture: label 1 covers 1 agent at 200 frames and 3 at 400
    one = next(iter(colour[1]))
    at_200 = near(np.asarray(Image.open(compare / "compare.png").convert("RGB"))[:, :320], one)
    at_400 = near(np.asarray(Image.open(single / "still.png").convert("RGB")), one)
    assert at_200 > 3 and at_400 > 2 * at_200, (at_200, at_400)
    assert history.read_bytes() == before  # rendering leaves the history as it was


def test_labels_set_says_which_update_or_that_the_history_disagrees(tmp_path):
    line = {"iteration": 2, "frames": 600, "layout": "se", "groups": {"agents": {
        "labels": [0, 1, 1], "communities": [0, 1, 1], "h2": 1.0, "n_coalitions": 2,
        "changed": 2, "nmi": 0.0}}}  # fmt: skip
    append_jsonl(tmp_path / COALITIONS_FILE, line)
    start = [0, 0, 0]
    text, update = dynamic_labels_set(tmp_path, 800, "agents", np.array([0, 1, 1]), start)
    assert (text, update.iteration) == ("set at iteration 2, 600 frames", 2)
    text, update = dynamic_labels_set(tmp_path, 400, "agents", np.array([0, 0, 0]), start)
    assert (text, update) == ("the starting labels: no update by 400 frames", None)
    for frames, labels in ((800, [0, 0, 0]), (400, [0, 1, 1])):
        text, update = dynamic_labels_set(tmp_path, frames, "agents", np.array(labels), start)
        assert update is None and "coalitions.jsonl has other labels" in text
    (tmp_path / COALITIONS_FILE).write_text('{"iteration": 0, "frames": true}\n')
    with pytest.raises(CollabError, match=r"coalitions.jsonl line 1 lacks layout, groups"):
        dynamic_labels_set(tmp_path, 800, "agents", np.array([0, 1, 1]), start)
