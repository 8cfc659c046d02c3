"""The label history in `collab report`: runs with a coalitions.jsonl get a figure and a table
row; a damaged history is a named problem; runs without one leave the report as it was."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from sklearn.metrics import normalized_mutual_info_score

from collabmarl.report import figures
from collabmarl.report.loading import relative_name
from collabmarl.report.pipeline import make_report
from collabmarl.runs import COALITIONS_FILE

REPS = 20
FRAMES = 600  # the fake runs' frames per iteration
HOSTILE = "<img src=x onerror=alert(1)>"
DEFAULT = [0, 0, 1, 1]  # contiguous:2, balance's default layout, for 4 agents
HISTORIES = {  # (algorithm, seed): the labels after each update, from a start [0, 0, 0, 0]
    ("se-mappo", 0): [[0, 0, 0, 1], [0, 0, 1, 1], [0, 0, 1, 1]],  # settles after update 2
    ("se-mappo", 1): [[0, 0, 0, 0], [0, 0, 0, 0]],  # never changes
    ("shuffle-mappo", 0): [[1, 0, 0, 0], [0, 1, 0, 0]],  # still changing at the end
}


def write_history(run: Path, labels: list[list[int]], group: str = "agents") -> None:
    previous, lines = [0, 0, 0, 0], []
    for i, now in enumerate(labels):
        changed = sum(a != b for a, b in zip(now, previous, strict=True))
        nmi = normalized_mutual_info_score(previous, now)
        entry = {"labels": now, "communities": now, "h2": 1.0, "n_coalitions": len(set(now)),
                 "changed": changed, "nmi": nmi}  # fmt: skip
        lines.append(
            {"iteration": i, "frames": FRAMES * (i + 1), "layout": "se", "groups": {group: entry}}
        )
        previous = now
    (run / COALITIONS_FILE).write_text("".join(json.dumps(line) + "\n" for line in lines))


@pytest.fixture(scope="module")
def folders(fakes, tmp_path_factory) -> dict[str, Path]:
    """``all``: mappo seeds 0, 1 without histories, the runs of :data:`HISTORIES`, and
    shuffle-mappo seed 1 with a damaged history (``bad``). (A report without any history is
    tests/report/test_fake_report.py's.)"""
    root = tmp_path_factory.mktemp("label_history")
    for seed in (0, 1):
        fakes.write_run(root / "plain", task="balance", algorithm="mappo", seed=seed)
    for (algorithm, seed), labels in HISTORIES.items():
        run = fakes.write_run(root / "dynamic", task="balance", algorithm=algorithm, seed=seed)
        write_history(run, labels, group=HOSTILE if algorithm == "shuffle-mappo" else "agents")
    bad = fakes.write_run(root / "dynamic", task="balance", algorithm="shuffle-mappo", seed=1)
    write_history(bad, [[0, 0, 0, 1], [0, 0, 1, 1]])
    first, second = (bad / COALITIONS_FILE).read_text().splitlines()
    damaged = json.loads(second)
    damaged["groups"]["agents"]["changed"] = 3  # 1 agent moved from [0,0,0,1] to [0,0,1,1]
    (bad / COALITIONS_FILE).write_text(f"{first}\n{json.dumps(damaged)}\n")
    return {"all": root, "bad": bad}


@pytest.fixture(scope="module")
def report(folders, tmp_path_factory):
    return make_report([folders["all"]], tmp_path_factory.mktemp("out"), reps=REPS, progress=False)


def test_each_run_with_a_history_gets_its_figure_in_report_order(report):
    runs = report.metrics["label_history"]["runs"]
    assert [(r["algorithm"], r["seed"], r["figure"]) for r in runs] == [
        ("se-mappo", 0, "label_history_0"),
        ("se-mappo", 1, "label_history_1"),
        ("shuffle-mappo", 0, "label_history_2"),
    ]
    for r in runs:
        (group,) = r["groups"].values()
        assert group["labels"] == HISTORIES[(r["algorithm"], r["seed"])]
        assert group["frames"] == [FRAMES * (i + 1) for i in range(len(group["labels"]))]
        for suffix in (".png", ".pdf"):
            assert (report.out / "figures" / f"{r['figure']}{suffix}").stat().st_size > 1000
    assert not list((report.out / "figures").glob("label_history_3*"))  # not the damaged one


def test_cells_say_when_labels_last_changed_and_how_close_to_the_default(report):
    cells = {c["algorithm"]: c for c in report.metrics["label_history"]["cells"]}
    se, shuffle = cells["se-mappo"], cells["shuffle-mappo"]
    assert [(r["seed"], r["last_change"], r["settled"]) for r in se["runs"]] == [
        (0, {"update": 2, "iteration": 1, "frames": 2 * FRAMES}, True),
        (1, None, True),
    ]
    assert [(r["last_change"]["update"], r["settled"]) for r in shuffle["runs"]] == [(2, False)]
    assert (se["default_layout"], se["n_runs"], shuffle["group"]) == ("contiguous:2", 2, HOSTILE)

    def mean_nmi(key):
        return np.mean([normalized_mutual_info_score(DEFAULT, row) for row in HISTORIES[key]])

    assert se["mean_nmi_default"] == pytest.approx(
        (mean_nmi(("se-mappo", 0)) + mean_nmi(("se-mappo", 1))) / 2
    )
    assert shuffle["mean_nmi_default"] == pytest.approx(mean_nmi(("shuffle-mappo", 0)))


def test_a_damaged_history_is_a_note_naming_its_line_and_the_run_stays(report, folders):
    (note,) = [p for p in report.problems if "label history" in p.reason]
    name = relative_name(folders["bad"], report.out)  # as the report names the run
    assert note.where == name and not note.excluded
    assert f"{name}/{COALITIONS_FILE} line 2: group 'agents' has changed=3" in note.reason
    assert name in set(report.results.runs["run"])


def test_the_page_shows_the_table_and_figures_with_names_escaped(report):
    page = (report.out / "index.html").read_text()
    section = page[page.index("<h2>Label history</h2>") : page.index("<h2>Problems")]
    assert "seed 0: update 2 of 3, iteration 1, 1200 frames<br>" in section
    assert "seed 1: no change in 2 update(s)" in section
    assert "update 2 of 2, iteration 1, 1200 frames (still changing)" in section
    assert section.count("<img alt=") == 3
    assert "label_history_2.pdf" in section
    assert HOSTILE not in page and "&lt;img src=x onerror=alert(1)&gt;" in section


def test_label_figures_drawn_twice_are_the_same_bytes(report, tmp_path):
    for run in report.metrics["label_history"]["runs"]:
        with plt.rc_context(figures.STYLE):
            for path in figures._save(figures.label_history(run), tmp_path, run["figure"]):
                assert path.read_bytes() == (report.out / "figures" / path.name).read_bytes()


def test_the_heatmap_holds_each_agents_label_at_each_update(report):
    entry = dict(report.metrics["label_history"]["runs"][0])
    entry["groups"] = {"a": entry["groups"]["agents"], "b$": entry["groups"]["agents"]}
    with plt.rc_context(figures.STYLE):
        fig = figures.label_history(entry)
    heatmaps = [ax.collections[0] for ax in fig.axes[:2]]
    for mesh in heatmaps:  # [agents, updates]
        assert np.asarray(mesh.get_array()).reshape(4, 3).T.tolist() == HISTORIES[("se-mappo", 0)]
    assert [ax.get_ylabel() for ax in fig.axes[:2]] == ["a\nagent", "b\\$\nagent"]
    plt.close(fig)


def test_a_history_with_many_groups_draws_the_first_few(report):
    entry = dict(report.metrics["label_history"]["runs"][0])
    entry["groups"] = {f"g{i}": entry["groups"]["agents"] for i in range(40)}
    with plt.rc_context(figures.STYLE):
        fig = figures.label_history(entry)
    assert len(fig.axes) == figures.GROUPS_SHOWN + 2  # the heatmaps, the lines and their twin
    assert fig.axes[0].get_title().endswith(f"first {figures.GROUPS_SHOWN} of 40 groups)")
    plt.close(fig)
