"""What ``collab report`` costs, and where the time goes.

Three measurements:

``profile [REPORT_DIR]``
    ``collab report --redraw`` of a committed report (default the reproduction's, 258 runs),
    drawn into a scratch copy (the recorded folders linked in at the same relative places, so
    the committed files are not touched): wall and CPU seconds and peak RSS of a plain run,
    then a cProfile run with the time split by phase (loading, normalising, bootstrap,
    plotting, tables, metrics.json, index.html, summary, the rest) and each phase's top
    functions by cumulative time.
``scale [--runs 258,2000,10000]``
    The same on synthetic run folders in BenchMARL's layout, written by the report tests' own
    fake-run writer (``tests/report/conftest.py``: config.pkl, collab_config.yaml, the
    marl-eval json, the csv scalars, a checkpoint), 3 tasks x 8 algorithms and as many seeds as
    it takes: seconds and peak RSS of each size, per phase, and how each grows.
``statistics``
    Three of the report's bootstraps, collabmarl's functions against rliable's own on the same
    seeded draws (a performance profile, P(X > Y), the IQM), and whether they agree.

Each measurement of ``profile`` and ``scale`` runs in a process of its own, so that its peak
RSS is its own. Timings on a machine shared with training runs are slow and noisy: compare the
sizes and phases of one run with each other, not with another day's.

Usage: .venv/bin/python benchmarks/report_speed.py {profile,scale,statistics} [options]
"""

from __future__ import annotations

import argparse
import cProfile
import importlib.util
import io
import json
import os
import pstats
import resource
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_REPORT = ROOT / "results" / "reproduction" / "report"
PHASES: dict[str, list[tuple[str, str]]] = {
    "loading": [("collabmarl.report.pipeline", "load_results")],
    "normalising": [("collabmarl.report.pipeline", "_normalisation"),
                    ("collabmarl.report.pipeline", "_scored")],
    "bootstrap": [("collabmarl.report.pipeline", "compute"),
                  ("collabmarl.report.pipeline", "budget_metrics")],
    "plotting": [("collabmarl.report.figures", "write_all")],
    "tables": [("collabmarl.report.pipeline", "_write_tables")],
    "metrics.json": [("collabmarl.report.pipeline", "_write_json")],
    "index.html": [("collabmarl.report.html_page", "write")],
    "summary": [("collabmarl.report.pipeline", "summary")],
}  # fmt: skip
"""Each phase's functions, as the module that calls them looks them up. A phase's time is its
own: a phase inside another (normalising in the bootstrap's ``compute``) is taken out of it."""
NOTE = (
    "note: timed on a machine that may be running training at the same time; seconds are "
    "slow and noisy there, the ratios within one run of this script are what to compare."
)
SYNTHETIC_TASKS = ("balance", "discovery", "wheel")
SYNTHETIC_ALGORITHMS = (
    "mappo", "c-mappo", "a-mappo", "ca-mappo", "se-mappo", "shuffle-mappo", "qmix", "c-qmix",
)  # fmt: skip
SYNTHETIC_ITERS = 7
"""Evaluation steps of a synthetic run, as the reproduction's runs have."""
SYNTHETIC_EPISODES = 10
"""Episodes per evaluation step, as the reproduction's runs have."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pycache", type=Path, default=None, metavar="DIR",
                        help="let the measured processes keep Python's bytecode cache in DIR "
                        "(PYTHONPYCACHEPREFIX), warmed by one import first, where the "
                        "environment sets PYTHONDONTWRITEBYTECODE")  # fmt: skip
    commands = parser.add_subparsers(dest="command", required=True)
    p = commands.add_parser("profile", help="profile --redraw of a committed report")
    p.add_argument("report", type=Path, nargs="?", default=DEFAULT_REPORT)
    p.add_argument("--top", type=int, default=8, help="functions shown per phase (8)")
    p.add_argument("--against", type=Path, default=None, metavar="SRC",
                   help="also time the plain redraw with the collabmarl sources in SRC (e.g. "
                   "an older checkout's src, from git archive), in the same run, for a "
                   "before/after under the same load")  # fmt: skip
    s = commands.add_parser("scale", help="time synthetic reports of growing size")
    s.add_argument("--runs", default="258,2000,10000", help="sizes, comma-separated")
    s.add_argument("--reps", type=int, default=2000, help="bootstrap replications (2000)")
    s.add_argument("--cache", type=Path, default=None,
                   help="keep the synthetic runs here, and reuse them (default: a scratch "
                   "folder)")  # fmt: skip
    t = commands.add_parser("statistics", help="our bootstraps against rliable's")
    t.add_argument("--runs", type=int, default=3, help="seeds per algorithm")
    t.add_argument("--tasks", type=int, default=4)
    t.add_argument("--reps", type=int, default=2000)
    t.add_argument("--repeat", type=int, default=3, help="timings per side; the best is kept")
    one = commands.add_parser("_one")  # one measurement, in a process of its own
    one.add_argument("how", choices=["redraw", "report", "import"])
    one.add_argument("target", type=Path, nargs="?")
    one.add_argument("--out", type=Path)
    one.add_argument("--reps", type=int, default=2000)
    one.add_argument("--profile", action="store_true")
    one.add_argument("--top", type=int, default=8)
    args = parser.parse_args()
    global PYCACHE
    PYCACHE = args.pycache
    if args.command in ("profile", "scale"):
        _note_bytecode()
    if args.command == "profile":
        profile(args.report, top=args.top, against=args.against)
    elif args.command == "scale":
        scale([int(n) for n in args.runs.split(",")], reps=args.reps, cache=args.cache)
    elif args.command == "statistics":
        statistics(args.runs, args.tasks, args.reps, args.repeat)
    else:
        print(json.dumps(_measure(args)))


PYCACHE: Path | None = None
"""``--pycache``: where the measured processes keep their bytecode cache; None: as the
environment says."""


def _note_bytecode() -> None:
    """Say whether the measured processes compile every module from source."""
    if PYCACHE is not None:
        print(f"bytecode cache in {PYCACHE} (warmed first): imports as an installed Python makes "
              "them")  # fmt: skip
        _run_one(["import"])
    elif sys.dont_write_bytecode:
        print("note: PYTHONDONTWRITEBYTECODE is set, so every import compiles from source "
              "(pandas, matplotlib, scipy: most of 'importing'); --pycache DIR times it "
              "with a bytecode cache")  # fmt: skip


def profile(report: Path, *, top: int, against: Path | None = None) -> None:
    """A plain redraw of ``report`` then a profiled one, each into its own scratch copy; with
    ``against``, first a plain one with those sources."""
    recorded = json.loads((report / "metrics.json").read_text())
    print(f"collab report --redraw {_shown(report)} ({len(recorded['runs'])} runs, "
          f"{recorded['arguments']['reps']} bootstrap draws)")  # fmt: skip
    print(NOTE)
    if against is not None:
        before = _in_copy(report, profiled=False, top=top, src=against)
        print(f"with the sources in {against}: {before['wall']:.1f} s wall, "
              f"{before['cpu']:.1f} s CPU, peak RSS {before['peak_rss_mb']:.0f} MB")  # fmt: skip
        _print_phases(before["phases"], before["wall"])
    plain = _in_copy(report, profiled=False, top=top)
    print(f"plain run: {plain['wall']:.1f} s wall, {plain['cpu']:.1f} s CPU, peak RSS "
          f"{plain['peak_rss_mb']:.0f} MB")  # fmt: skip
    _print_phases(plain["phases"], plain["wall"])
    profiled = _in_copy(report, profiled=True, top=top)
    print(f"\nunder cProfile (slower by its overhead): {profiled['wall']:.1f} s wall")
    _print_phases(profiled["phases"], profiled["wall"], profiled["top"])


def scale(sizes: list[int], *, reps: int, cache: Path | None) -> None:
    """Reports of ``sizes`` synthetic runs (the tests' fake runs), timed and compared."""
    print(f"collab report of synthetic runs: {len(SYNTHETIC_TASKS)} tasks x "
          f"{len(SYNTHETIC_ALGORITHMS)} algorithms x seeds, {SYNTHETIC_ITERS} evaluation steps "
          f"of {SYNTHETIC_EPISODES} episodes, {reps} bootstrap draws")  # fmt: skip
    print(NOTE)
    scratch = Path(tempfile.mkdtemp(prefix="report-speed-"))
    root = cache or scratch
    rows = []
    try:
        for n in sizes:
            folder, written, seconds = synthetic_runs(root / f"runs-{n}", n)
            made = f"wrote {written} runs in {seconds:.0f} s" if seconds else "reused"
            print(f"\n{n} runs requested, {_count_runs(folder)} on disk ({made})")
            found = _run_one(["report", str(folder), "--out", str(scratch / f"report-{n}"),
                              "--reps", str(reps)])  # fmt: skip
            found["n"] = _count_runs(folder)
            rows.append(found)
            print(f"  {found['wall']:.1f} s wall, {found['cpu']:.1f} s CPU, peak RSS "
                  f"{found['peak_rss_mb']:.0f} MB")  # fmt: skip
            _print_phases(found["phases"], found["wall"])
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    print("\ngrowth (each size against the first):")
    first = rows[0]
    for row in rows:
        ratio = row["n"] / first["n"]
        print(f"  {row['n']:>6} runs (x{ratio:.1f}): wall x{row['wall'] / first['wall']:.1f}, "
              f"peak RSS x{row['peak_rss_mb'] / first['peak_rss_mb']:.1f}; "
              + ", ".join(f"{k} x{row['phases'][k]['wall'] / max(v['wall'], 1e-9):.1f}"
                          for k, v in first["phases"].items() if v["wall"] > 0.05))  # fmt: skip


def synthetic_runs(folder: Path, n: int) -> tuple[Path, int, float]:
    """At least ``n`` fake run folders under ``folder`` (seeds until 3 x 8 x seeds >= n),
    written by the report tests' writer; runs already there are kept. Returns the folder, how
    many runs were written and the seconds it took."""
    fakes = _fake_writer()
    seeds = -(-n // (len(SYNTHETIC_TASKS) * len(SYNTHETIC_ALGORITHMS)))
    start, written = time.perf_counter(), 0
    have = {p.name for p in folder.glob("*")} if folder.is_dir() else set()
    for task in SYNTHETIC_TASKS:
        for algorithm in SYNTHETIC_ALGORITHMS:
            for seed in range(seeds):
                if f"{algorithm}_{task}_mlp__{seed:08x}_26_01_01-00_00_00" in have:
                    continue
                fakes.write_fake_run(
                    folder, task=task, algorithm=algorithm, seed=seed,
                    n_iters=SYNTHETIC_ITERS, episodes=SYNTHETIC_EPISODES,
                )  # fmt: skip
                written += 1
    return folder, written, time.perf_counter() - start if written else 0.0


def _fake_writer() -> Any:
    """``tests/report/conftest.py``, the fake-run writer of the report tests (a conftest,
    which the tests cannot import either, loaded from its path)."""
    spec = importlib.util.spec_from_file_location("report_fakes", ROOT / "tests/report/conftest.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _count_runs(folder: Path) -> int:
    return sum(1 for _ in folder.glob("*/config.pkl"))


def _in_copy(report: Path, *, profiled: bool, top: int, src: Path | None = None) -> dict[str, Any]:
    """Redraw ``report`` in a scratch folder laid out as around it: its metrics.json copied,
    every folder and bounds file it records linked at the same relative place."""
    recorded = json.loads((report / "metrics.json").read_text())["arguments"]
    names = [*recorded["folders"], *([recorded["bounds"]] if recorded["bounds"] else [])]
    depth = max((Path(n).parts.count("..") for n in names), default=0)
    scratch = Path(tempfile.mkdtemp(prefix="report-speed-"))
    try:
        inner = scratch.joinpath(*[f"up{i}" for i in range(depth)]) / "report"
        inner.mkdir(parents=True)
        shutil.copy(report / "metrics.json", inner / "metrics.json")
        for name in names:
            link = Path(os.path.normpath(inner / name))
            target = Path(os.path.normpath(report.resolve() / name))
            link.parent.mkdir(parents=True, exist_ok=True)
            if not link.exists():
                link.symlink_to(target, target_is_directory=target.is_dir())
        extra = ["--profile", "--top", str(top)] if profiled else []
        return _run_one(["redraw", str(inner), *extra], src=src)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def _run_one(argv: list[str], src: Path | None = None) -> dict[str, Any]:
    """One measurement in a process of its own; ``src``: the collabmarl sources to import
    there (another checkout's ``src``) instead of this one's."""
    env = dict(os.environ)
    if PYCACHE is not None:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = str(PYCACHE)
    if src is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(src), env.get("PYTHONPATH", "")]).rstrip(
            os.pathsep
        )
    done = subprocess.run([sys.executable, __file__, "_one", *argv], check=True,
                          capture_output=True, text=True, env=env)  # fmt: skip
    return json.loads(done.stdout.strip().splitlines()[-1])


def _measure(args: argparse.Namespace) -> dict[str, Any]:
    """One report in this process: seconds and peak RSS, per phase (the imports of the
    report's modules first, as ``collab report`` makes them), and with ``--profile`` each
    phase's top functions."""
    start_wall, start_cpu = time.perf_counter(), time.process_time()
    import collabmarl.report.pipeline as pipeline

    imported = time.perf_counter() - start_wall, time.process_time() - start_cpu
    timer = _PhaseTimer(profiled=args.profile)
    timer.install()
    with open(os.devnull, "w") as quiet, _stdout(quiet):
        if args.how == "import":
            pass  # the report's modules, imported above: what warms a bytecode cache
        elif args.how == "redraw":
            pipeline.redraw(args.target, progress=False)
        else:
            pipeline.make_report([args.target], args.out, reps=args.reps, progress=False)
    wall, cpu = time.perf_counter() - start_wall, time.process_time() - start_cpu
    phases = {"importing": {"wall": imported[0], "cpu": imported[1]}}
    phases.update(timer.phases(wall - imported[0], cpu - imported[1]))
    return {
        "wall": wall,
        "cpu": cpu,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "phases": phases,
        "top": timer.top(args.top) if args.profile else {},
    }


class _PhaseTimer:
    """Wall and CPU seconds of each phase of :data:`PHASES`, each its own (a phase entered
    inside another is taken out of the outer one), optionally with a cProfile per phase."""

    def __init__(self, *, profiled: bool) -> None:
        self.profiled = profiled
        self.wall: dict[str, float] = dict.fromkeys(PHASES, 0.0)
        self.cpu: dict[str, float] = dict.fromkeys(PHASES, 0.0)
        self.profiles = {k: cProfile.Profile() for k in PHASES} if profiled else {}
        self.stack: list[tuple[str, float, float]] = []

    def install(self) -> None:
        for phase, functions in PHASES.items():
            for module_name, name in functions:
                module = importlib.import_module(module_name)
                setattr(module, name, self._wrap(phase, getattr(module, name)))

    def _wrap(self, phase: str, func: Callable[..., Any]) -> Callable[..., Any]:
        def timed(*args: Any, **kwargs: Any) -> Any:
            self._enter(phase)
            try:
                return func(*args, **kwargs)
            finally:
                self._leave()

        return timed

    def _enter(self, phase: str) -> None:
        now_wall, now_cpu = time.perf_counter(), time.process_time()
        if self.stack:
            self._pause(now_wall, now_cpu)
        self.stack.append((phase, now_wall, now_cpu))
        if self.profiled:
            self.profiles[phase].enable()

    def _leave(self) -> None:
        now_wall, now_cpu = time.perf_counter(), time.process_time()
        self._pause(now_wall, now_cpu)
        self.stack.pop()
        if self.stack:
            phase, _, _ = self.stack[-1]
            self.stack[-1] = (phase, now_wall, now_cpu)
            if self.profiled:
                self.profiles[phase].enable()

    def _pause(self, now_wall: float, now_cpu: float) -> None:
        phase, wall, cpu = self.stack[-1]
        if self.profiled:
            self.profiles[phase].disable()
        self.wall[phase] += now_wall - wall
        self.cpu[phase] += now_cpu - cpu

    def phases(self, wall: float, cpu: float) -> dict[str, dict[str, float]]:
        out = {k: {"wall": self.wall[k], "cpu": self.cpu[k]} for k in PHASES}
        out["the rest"] = {"wall": wall - sum(self.wall.values()),
                           "cpu": cpu - sum(self.cpu.values())}  # fmt: skip
        return out

    def top(self, n: int) -> dict[str, list[str]]:
        """Each phase's ``n`` functions of most cumulative time, as pstats prints them."""
        out = {}
        for phase, prof in self.profiles.items():
            if not prof.getstats():
                continue
            text = io.StringIO()
            stats = pstats.Stats(prof, stream=text)
            stats.sort_stats("cumulative").print_stats(n + 4)  # the wrappers come first
            lines = [line for line in text.getvalue().splitlines() if line.strip()]
            start = next(i for i, line in enumerate(lines) if "ncalls" in line)
            rows = [line for line in lines[start + 1 :] if "report_speed.py" not in line]
            out[phase] = [lines[start], *rows[:n]]
        return out


def _print_phases(
    phases: dict[str, dict[str, float]], wall: float, top: dict[str, list[str]] | None = None
) -> None:
    for phase, spent in phases.items():
        if spent["wall"] < 0.005 and phase not in (top or {}):
            continue
        share = spent["wall"] / wall if wall else 0.0
        print(f"  {phase:<13} {spent['wall']:7.2f} s wall ({share:4.0%}), "
              f"{spent['cpu']:7.2f} s CPU")  # fmt: skip
        for line in (top or {}).get(phase, []):
            print(f"      {_shown_line(line)}")


def _shown_line(line: str) -> str:
    """A pstats line with the site-packages and repository prefixes cut."""
    return line.replace(str(ROOT) + "/", "").replace(sysconfig.get_paths()["purelib"] + "/", "")


def _shown(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


@contextmanager
def _stdout(stream: Any) -> Iterator[None]:
    old, sys.stdout = sys.stdout, stream
    try:
        yield
    finally:
        sys.stdout = old


def statistics(runs: int, tasks: int, reps: int, repeat: int) -> None:
    """Three bootstraps of the report, collabmarl's against rliable's, on the same draws."""
    from rliable import library as rly
    from rliable import metrics as rmetrics

    from collabmarl.stats.metrics import (
        METRICS,
        interval_estimates,
        key_seed,
        performance_profiles,
        probability_of_improvement,
        seeded_global_numpy,
    )

    scores = np.random.default_rng(0).uniform(0, 1, (runs, tasks))
    taus = np.linspace(0, 1, 101)

    def ours() -> tuple[np.ndarray, ...]:
        return performance_profiles({"x": scores}, taus, reps=reps, seed=0)["x"]

    def rliable_default() -> tuple[np.ndarray, ...]:
        with seeded_global_numpy(key_seed(0, "x")):
            profile, cis = rly.create_performance_profile({"x": scores}, taus, reps=reps)
        return profile["x"], cis["x"][0], cis["x"][1]

    print(f"{runs} runs x {tasks} tasks, {reps} bootstrap draws, CPU seconds "
          f"(best of {repeat}):")  # fmt: skip
    print(NOTE)
    _compare(f"performance profile, {len(taus)} taus", rliable_default, ours, repeat)

    other = np.random.default_rng(1).uniform(0, 1, (runs, tasks))

    def ours_poi() -> tuple[float, ...]:
        est = probability_of_improvement({"k": (scores, other)}, reps=reps, seed=0)["k"]
        return est.point, est.low, est.high

    def rliable_poi() -> tuple[float, ...]:
        ((point, ci),) = interval_estimates(
            {"k": [scores, other]},
            lambda x, y: np.array([rmetrics.probability_of_improvement(x, y)]),
            reps=reps, seed=0,
        ).values()  # fmt: skip
        return point[0], ci[0, 0], ci[1, 0]

    _compare("probability of improvement", rliable_poi, ours_poi, repeat)

    def iqm_with(func: Callable[[np.ndarray], Any], batched: Any) -> Callable[[], tuple]:
        def run() -> tuple[float, ...]:
            ((point, ci),) = interval_estimates(
                {"k": scores}, lambda x: np.array([func(x)]), reps=reps, seed=0, batched=batched
            ).values()
            return point[0], ci[0, 0], ci[1, 0]

        return run

    def iqm_batched(draws: np.ndarray) -> np.ndarray:
        return np.asarray(METRICS["iqm"](draws.reshape(len(draws), -1), axis=1))[:, None]  # type: ignore[call-arg]

    _compare("IQM (S2)", iqm_with(rmetrics.aggregate_iqm, None),
             iqm_with(METRICS["iqm"], iqm_batched), repeat)  # fmt: skip


def _compare(what: str, theirs: Callable[[], Any], ours: Callable[[], Any], repeat: int) -> None:
    """Time rliable's way and ours (best CPU time of ``repeat``) and check the results agree."""
    timings = {}
    for name, func in (("rliable", theirs), ("collabmarl", ours)):
        best = float("inf")
        for _ in range(repeat):
            start = time.process_time()
            result = func()
            best = min(best, time.process_time() - start)
        timings[name] = (best, result)
    (slow, a), (fast, b) = timings["rliable"], timings["collabmarl"]
    same = all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    print(f"{what}:")
    print(f"  rliable:    {slow:.2f} s")
    print(f"  collabmarl: {fast:.2f} s  ({fast / slow:.2f}x the time)")
    print(f"  same point and CI: {same}")


if __name__ == "__main__":
    main()
