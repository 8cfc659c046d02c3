"""Issue 9: the paper's Figure 4 claim, that C-QMIX, C-MAPPO and C-IPPO are "among the top four
curves" of sample efficiency, checked on our curves.

Per task (and over all tasks), every algorithm of the main grid (the seven baselines and their
C-variants; not the controls) is ranked by the area under its sample-efficiency curve: the IQM
of the normalised evaluation return over seeds at each evaluation point, from the report's
``metrics.json``, integrated over frames (trapezoids) and divided by the frames spanned. That
is the mean normalised score over training, so a curve that rises early ranks above one that
ends at the same height later. The final point's rank is given beside it. Usage::

    .venv/bin/python results/reproduction/figure4_ranks.py results/reproduction/report/metrics.json
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from side_by_side import ORDER, TASKS

HIGHLIGHTED = ("c-qmix", "c-mappo", "c-ippo")
"""The C-variants that the paper's Figure 4 caption puts among the top four curves."""


def area(frames: list[float], values: list[float]) -> float:
    """Mean of a piecewise-linear curve over its frames: sum of trapezoids / frames spanned."""
    pieces = zip(frames, frames[1:], values, values[1:], strict=False)
    total = sum((f1 - f0) * (v0 + v1) / 2 for f0, f1, v0, v1 in pieces)
    return total / (frames[-1] - frames[0])


def main(metrics_path: Path) -> None:
    curves = json.loads(metrics_path.read_text())["sample_efficiency"]
    print("| task | curves | rank by area (C-QMIX, C-MAPPO, C-IPPO) | top four by area |")
    print("| --- | ---: | --- | --- |")
    for task in (*TASKS, "COMBINED"):
        present = {a: c for a, c in curves.get(task, {}).items() if a in ORDER}
        if not present:
            continue
        by_area = sorted(present, key=lambda a: -area(present[a]["frames"], present[a]["iqm"]))
        by_final = sorted(present, key=lambda a: -present[a]["iqm"][-1])
        ranks = []
        for name in HIGHLIGHTED:
            if name in present:
                ranks.append(f"{name} {by_area.index(name) + 1} (final {by_final.index(name) + 1})")
            else:
                ranks.append(f"{name} not run")
        top = ", ".join(
            f"{a} {area(present[a]['frames'], present[a]['iqm']):.2f}" for a in by_area[:4]
        )
        print(f"| {task} | {len(present)} | {'; '.join(ranks)} | {top} |")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
