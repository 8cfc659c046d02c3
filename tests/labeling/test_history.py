"""Reading a run's label history (coalitions.jsonl) strictly, and what it says."""

import json

import numpy as np
import pytest
from sklearn.metrics import normalized_mutual_info_score

from collabmarl.errors import CollabError
from collabmarl.labeling.dynamic import coalition_update
from collabmarl.labeling.history import group_history, labels_in_force, read_history
from collabmarl.runs import COALITIONS_FILE, append_jsonl


def record(iteration, labels, changed, *, nmi=0.5, group="agents", **entry):
    """One line as Relabel writes it."""
    value = {"labels": labels, "communities": list(range(len(labels))), "h2": 1.5,
             "n_coalitions": len(set(labels)), "changed": changed, "nmi": nmi, **entry}  # fmt: skip
    return {"iteration": iteration, "frames": 200 * (iteration + 1), "layout": "se",
            "groups": {group: value}}  # fmt: skip


def test_what_relabel_writes_reads_back_and_says_when_labels_settled(tmp_path):
    assert read_history(tmp_path) == []  # no file: no history
    w = np.zeros((4, 4))
    w[0, 1] = w[1, 0] = w[2, 3] = w[3, 2] = 1.0
    previous, written = np.zeros(4, dtype=int), []
    for iteration, weights in enumerate([w, w, np.ones((4, 4)) - np.eye(4), w, w]):
        update = coalition_update(weights, previous, 2)
        line = {"iteration": iteration, "frames": 200 * (iteration + 1), "layout": "se",
                "groups": {"agents": update.as_dict()}}  # fmt: skip
        append_jsonl(tmp_path / COALITIONS_FILE, line)
        written.append(update.labels.tolist())
        previous = update.labels
    assert written == [[0, 0, 1, 1], [0, 0, 1, 1], [0, 0, 0, 0], [0, 0, 1, 1], [0, 0, 1, 1]]

    history = read_history(tmp_path)
    assert [u.frames for u in history] == [200, 400, 600, 800, 1000]
    assert [list(u.groups["agents"].labels) for u in history] == written
    g = group_history(history, "agents", default=[0, 1, 0, 1])
    assert g.changed.tolist() == [2, 0, 2, 2, 0]
    assert (g.last_change, g.settled) == (3, True)  # the 4th update, at 800 frames
    assert g.n_coalitions.tolist() == [2, 2, 1, 2, 2]
    expected = [normalized_mutual_info_score([0, 1, 0, 1], row) for row in written]
    assert g.nmi_default.tolist() == pytest.approx(expected)
    assert labels_in_force(history, 799).frames == 600
    assert labels_in_force(history, 800).frames == 800

    still = group_history(history[:4], "agents")
    assert (still.last_change, still.settled, still.nmi_default) == (3, False, None)
    with pytest.raises(CollabError, match=r"no group 'other'; its groups are \['agents'\]"):
        group_history(history, "other")


GOOD = [record(0, [0, 0, 0, 1], 1), record(1, [0, 0, 1, 1], 1, nmi=0.3)]


def damaged(index, **changes):
    lines = json.loads(json.dumps(GOOD))
    entry = lines[index]["groups"]["agents"]
    for key, value in changes.items():
        if key in lines[index]:
            lines[index][key] = value
        else:
            entry[key] = value
    return lines


@pytest.mark.parametrize(
    "lines, match",
    [
        ([{"iteration": 0, "frames": 200}], r"line 1 lacks layout, groups"),
        (damaged(0, iteration=True), r"line 1: iteration=True is not a whole number"),
        (damaged(1, frames=-5), r"line 2: frames=-5 is not a whole number"),
        (damaged(0, layout=3), r"line 1: layout=3 is not a layout name"),
        (damaged(0, groups=[]), r"line 1: groups=\[\] is not a mapping"),
        (damaged(0, labels=[0, -1, 0, 1]), r"line 1, group 'agents': labels holds -1"),
        (damaged(0, labels=[0, 0.5, 0, 1]), r"labels holds 0.5; each entry must be an integer"),
        (damaged(0, labels="0,0,1"), r"labels='0,0,1' is not a list of 1 to"),
        (damaged(0, communities=[0, 1]), r"communities has 2 entries but labels has 4"),
        (damaged(0, h2=-1.0), r"h2=-1.0 is negative"),
        (damaged(0, nmi=1.5), r"nmi=1.5 is outside \[0, 1\]"),
        (damaged(0, n_coalitions=3), r"n_coalitions=3 but the labels \[0, 0, 0, 1\] have 2"),
        (damaged(0, changed=5), r"changed=5 is more than the group's 4 agents"),
        (damaged(1, changed=2), r"line 2: group 'agents' has changed=2, but 1 agent\(s\)"),
        (damaged(1, iteration=0), r"line 2: iteration 0 at 400 frames does not come after"),
        (damaged(1, groups={"x": GOOD[1]["groups"]["agents"]}), r"line 2: groups \['x'\] differ"),
        (damaged(1, labels=[0, 1, 1], communities=[0, 1, 2]), r"has 3 labels but 4 on the line"),
    ],
)
def test_a_damaged_line_is_named_with_its_file_line_and_value(tmp_path, lines, match):
    path = tmp_path / COALITIONS_FILE
    path.write_text("".join(json.dumps(line) + "\n" for line in lines))
    with pytest.raises(CollabError, match=match) as err:
        read_history(tmp_path)
    assert str(path) in str(err.value)


@pytest.mark.parametrize("token", ["NaN", "Infinity", "1e999"])
def test_json_numbers_that_are_not_finite_are_refused(tmp_path, token):
    text = json.dumps(GOOD[0]).replace('"nmi": 0.5', f'"nmi": {token}')
    (tmp_path / COALITIONS_FILE).write_text(text + "\n")
    with pytest.raises(CollabError, match=r"line 1, group 'agents': nmi=.* is not a finite"):
        read_history(tmp_path)


def test_a_torn_last_line_is_skipped_and_a_bad_one_inside_is_not(tmp_path):
    path = tmp_path / COALITIONS_FILE
    path.write_text(json.dumps(GOOD[0]) + "\n" + json.dumps(GOOD[1])[:30])
    assert [u.iteration for u in read_history(tmp_path)] == [0]
    path.write_text("[1, 2]\n" + json.dumps(GOOD[0]) + "\n")
    with pytest.raises(CollabError, match=r"coalitions.jsonl line 1 is not a JSON object"):
        read_history(tmp_path)
