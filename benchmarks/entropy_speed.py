"""Speed and quality of the structural-entropy toolkit, side by side in one run (issues 3, 14).

Run: ``.venv/bin/python benchmarks/entropy_speed.py [--part exact|greedy|timeline ...]
[--quick] [--full10]``. Without ``--part`` every part runs. Numba compile time is measured
first and reported apart; every timing after it is warm. Times are wall clock and, where it
says so, CPU time of this process (``time.process_time``), which a busy machine inflates less.

- ``exact``: the H^inf subset DP against the exhaustive enumeration of all a(n) trees
  (``--full10`` times n = 10 in full, about a minute; otherwise n = 10 is extrapolated from
  n = 9 by the ratio of tree counts, and the table says so), and exact H^inf and H^2 at n = 20
  against the solver of ``--baseline`` (default ``90ce78b``, before issue 14's part 4; its
  kernels are read with ``git show``), on dense random graphs and on a swarm, with the same
  answers checked.
- ``greedy``: the greedy against the exact solvers on two families of random graphs, ``er``
  (each pair an edge with probability 0.4, uniform weights) and ``swarm`` (agents uniform in a
  square, edges within distance 1, Gaussian weights, mean degree up to 10): the share of graphs
  where the greedy's entropy is within 1e-9 of the exact optimum ("hits") and the mean gap in
  bits; and the greedy's speed at n = 1000, beside the greedy of ``--greedy-baseline``
  (default ``24df3ee``, before issue 14; its sources are read with ``git archive`` and timed
  in a subprocess on the same graph).
- ``timeline``: ``entropy_timeline`` on a swarm of 10,000 agents for 1,000 frames (``--quick``:
  2,000 agents, 100 frames), sparse graphs within radius 1 (mean degree about 10), with warm
  starts, against today's from-scratch greedy H^2 of every frame: both frame by frame.

``--quick`` shrinks every part (n <= 18 for the exact solvers, fewer graphs, the small swarm).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402
from scipy.sparse.csgraph import connected_components  # noqa: E402

from collabmarl.entropy import (  # noqa: E402
    GraphConfig,
    Trajectory,
    count_encoding_trees,
    entropy_timeline,
    exhaustive_minimum,
    greedy_tree,
    optimal_tree,
    proximity_graph,
)
from collabmarl.entropy import kernels as K  # noqa: E402
from collabmarl.entropy.graphs import proximity_graphs  # noqa: E402
from collabmarl.entropy.greedy import greedy_tree_unchecked  # noqa: E402
from collabmarl.entropy.timeline import DIRTY, REBUILD, graph_change  # noqa: E402

PARTS = ("exact", "greedy", "timeline")
TOLERANCE = 0.005
"""The warm timeline's H^2 may exceed the from-scratch greedy's by this share (issue 14)."""


def _graph(rng: np.random.Generator, n: int) -> np.ndarray:
    w = np.triu(rng.random((n, n)), 1)
    return w + w.T


def _erdos_renyi(rng: np.random.Generator, n: int) -> np.ndarray:
    """Each pair an edge with probability 0.4, weight uniform in [0, 1)."""
    a = rng.random((n, n)) * (rng.random((n, n)) < 0.4)
    w = np.triu(a, 1)
    return w + w.T


def _swarm(rng: np.random.Generator, n: int) -> sp.csr_array:
    """n agents uniform in a square sized for a mean degree of 10 at radius 1 (less near the
    edges), Gaussian weights exp(-|x_i - x_j|^2)."""
    x = rng.random((n, 2)) * np.sqrt(n * np.pi / 10)
    return proximity_graph(x, radius=1.0, beta=0, gamma=0)


FAMILIES = {"er": _erdos_renyi, "swarm": _swarm}


def swarm_trajectory(
    rng: np.random.Generator, n: int, frames: int, step: float = 0.01
) -> Trajectory:
    """n agents in a square sized for a mean degree of 10 at radius 1, each moving with a
    persistent random velocity (v <- 0.9 v + sqrt(0.19) step N(0, 1) per frame and axis, so
    each axis moves about ``step`` per frame), reflected at the walls."""
    side = np.sqrt(n * np.pi / 10)
    x = rng.random((n, 2)) * side
    v = rng.normal(size=(n, 2)) * step
    pos = np.empty((frames, n, 2))
    for t in range(frames):
        v = 0.9 * v + np.sqrt(1 - 0.9**2) * step * rng.normal(size=(n, 2))
        x = x + v
        x = np.where(x < 0, -x, x)
        x = np.where(x > side, 2 * side - x, x)
        pos[t] = x
    return Trajectory(pos, dt=0.1)


def _hits(gaps: list[float]) -> str:
    g = np.array(gaps)
    assert g.min() > -1e-9, "a greedy tree below the exact optimum"
    return f"{np.mean(g < 1e-9):>5.0%} {max(g.mean(), 0.0):>8.4f}"


def _best_of(fn: Callable[[], Any], repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _clock(fn: Callable[[], Any]) -> tuple[Any, float, float]:
    """fn's result, its wall time and its CPU time (this process)."""
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t0, time.process_time() - c0


def _baseline_kernels(rev: str) -> ModuleType | None:
    """``collabmarl/entropy/kernels.py`` as it was at ``rev`` (git show), as a module."""
    root = Path(__file__).resolve().parents[1]
    try:
        source = subprocess.run(
            ["git", "show", f"{rev}:src/collabmarl/entropy/kernels.py"],
            cwd=root, capture_output=True, text=True, check=True,
        ).stdout  # fmt: skip
    except (OSError, subprocess.CalledProcessError) as exc:
        print(f"  (no baseline: git show {rev} failed: {exc})")
        return None
    folder = Path(tempfile.mkdtemp(prefix="entropy-baseline-"))
    path = folder / f"kernels_{rev}.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location(path.stem, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = module
    spec.loader.exec_module(module)
    return module


def _baseline_greedy(rev: str, w: sp.csr_array) -> tuple[float, float] | None:
    """Best of 5 of ``greedy_tree(w)`` at ``rev`` and its H^2, in a subprocess that imports the
    sources of ``rev`` (``git archive``), after a warm-up call."""
    root = Path(__file__).resolve().parents[1]
    folder = Path(tempfile.mkdtemp(prefix="greedy-baseline-"))
    try:
        archive = subprocess.run(
            ["git", "archive", rev, "src"], cwd=root, capture_output=True, check=True
        ).stdout
        subprocess.run(["tar", "-x", "-C", str(folder)], input=archive, check=True)
    except (OSError, subprocess.CalledProcessError) as exc:
        print(f"  (no greedy baseline: git archive {rev} failed: {exc})")
        return None
    sp.save_npz(folder / "w.npz", sp.csr_matrix(w))
    script = (
        "import sys, time; import scipy.sparse as sp\n"
        "from collabmarl.entropy import greedy_tree\n"
        "w = sp.csr_array(sp.load_npz(sys.argv[1])); g = greedy_tree(w); best = float('inf')\n"
        "for _ in range(5):\n"
        "    t = time.perf_counter(); greedy_tree(w); best = min(best, time.perf_counter() - t)\n"
        "print(best, g.entropy)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(folder / "src")}
    out = subprocess.run(
        [sys.executable, "-c", script, str(folder / "w.npz")],
        env=env, capture_output=True, text=True, check=True,
    ).stdout.split()  # fmt: skip
    return float(out[0]), float(out[1])


def _baseline_exact(kernels: ModuleType, w: np.ndarray, height: int | None) -> float:
    """The baseline's exact H^inf or H^2 of a connected graph (its solver's own steps)."""
    vol = float(w.sum())
    big_g, big_l, c, sum_g, sum_c = kernels.subset_stats(w, vol)
    size = 1 << w.shape[0]
    if height is None:
        return float(kernels.binary_dp(big_g, big_l, c)[0][size - 1])
    module = c + kernels.flat_cost(big_l, sum_g, sum_c)
    p, choice = np.zeros(size), np.zeros(size, dtype=np.int64)
    return float(kernels.partition_dp(size - 1, np.log2(vol), big_g, module, p, choice))


def part_exact(rng: np.random.Generator, args: argparse.Namespace) -> None:
    print("Exact H^inf: binary-split subset DP vs exhaustive enumeration of all a(n) trees")
    print(f"{'n':>3} {'trees a(n)':>12} {'exhaustive s':>14} {'DP s':>10} {'speed-up':>10}  agree")
    last = None
    for n in range(6, 9 if args.quick else 11):
        w = _graph(rng, n)
        dp = _best_of(lambda w=w: optimal_tree(w), 5)
        h_dp = optimal_tree(w).entropy
        note = ""
        if n <= 9 or args.full10:
            t0 = time.perf_counter()
            best, count = exhaustive_minimum(w)
            ex = time.perf_counter() - t0
            assert count == count_encoding_trees(n)
            agree = f"{abs(best.entropy - h_dp):.1e}"
            last = (n, ex)
        else:
            assert last is not None
            ex = last[1] * count_encoding_trees(n) / count_encoding_trees(last[0])
            agree = "n/a"
            note = f"  <- EXTRAPOLATED from n={last[0]} x a({n})/a({last[0]}), not measured"
        print(
            f"{n:>3} {count_encoding_trees(n):>12} {ex:>14.4f} {dp:>10.6f} {ex / dp:>10.0f}  "
            f"{agree}{note}"
        )
    w12 = _graph(rng, 12)
    t = _best_of(lambda: optimal_tree(w12, 3), 1)
    print(f"\nExact H^3 at n = 12 (O(4^n) DP): {t:.3f} s")

    n_big = 18 if args.quick else 20
    print(
        f"\nExact H^inf and H^2 at n = {n_big}: baseline {args.baseline} (today's solver) vs "
        "this tree, same graph, wall / CPU seconds, one run each"
    )
    old = _baseline_kernels(args.baseline)
    graphs = {"dense": _graph(rng, n_big)}
    while "swarm" not in graphs:  # a connected swarm, so that H^2 is one component
        s = _swarm(rng, n_big)
        if connected_components(s)[0] == 1:
            graphs["swarm"] = s.toarray()
    for family, w in graphs.items():
        for label, height in (("H^inf", None), ("H^2", 2)):
            new, wall, cpu = _clock(lambda w=w, height=height: optimal_tree(w, height).entropy)
            line = f"  {family:<6} {label:<6} this tree {wall:6.2f} s wall {cpu:6.2f} s CPU"
            if old is not None:
                was, wall0, cpu0 = _clock(
                    lambda w=w, height=height: _baseline_exact(old, w, height)
                )
                assert abs(was - new) < 1e-9, (family, label, was, new)
                line = (
                    f"  {family:<6} {label:<6} baseline {wall0:6.2f} s wall {cpu0:6.2f} s CPU | "
                    f"this tree {wall:6.2f} s wall {cpu:6.2f} s CPU | {cpu0 / cpu:4.1f}x CPU, "
                    f"same H = {new:.6f}"
                )
            print(line, flush=True)


def part_greedy(rng: np.random.Generator, args: argparse.Namespace) -> None:
    n = 300 if args.quick else 1000
    print(f"Greedy at n = {n} (swarm): best of 5, interleaved; x = time / merges-only time")
    t0 = time.perf_counter()
    w = _swarm(rng, n)
    build = time.perf_counter() - t0
    print(f"  graph (cKDTree radius): {build:.3f} s, mean degree {w.nnz / n:.1f}")
    communities = greedy_tree(w).communities()
    runs = {
        "H^2 merges only (refine=False)": lambda: greedy_tree(w, refine=False),
        "H^2 refined (default)": lambda: greedy_tree(w),
        "H^2 warm start from its own result": lambda: greedy_tree(w, start=communities),
        "H^3 (default)": lambda: greedy_tree(w, 3),
        "binary hierarchy (H^inf upper bound)": lambda: greedy_tree(w, None),
        "binary hierarchy over the communities": lambda: greedy_tree(
            w, None, start=communities, refine=False
        ),
    }
    fastest = dict.fromkeys(runs, np.inf)
    for _ in range(5):  # interleaved, so that a changing load hits every variant alike
        for label, fn in runs.items():
            fastest[label] = min(fastest[label], _best_of(fn, 1))
    base = fastest["H^2 merges only (refine=False)"]
    for label, fn in runs.items():
        g = fn()
        print(f"  {label:<38} {fastest[label]:.3f} s ({fastest[label] / base:.2f}x)  "
              f"H = {g.entropy:.4f} bits, {g.communities().max() + 1} root children")  # fmt: skip
    old = _baseline_greedy(args.greedy_baseline, w)
    if old is not None:
        seconds, entropy = old
        refined = fastest["H^2 refined (default)"]
        print(f"  {'H^2 at ' + args.greedy_baseline + ' (before issue 14)':<38} {seconds:.3f} s "
              f"({seconds / base:.2f}x)  H = {entropy:.4f} bits; refined / before: "
              f"{refined / seconds:.2f}x the time")  # fmt: skip

    print("\nTimeline: 500 frames, 5 agents (graphs, H^1, H^2, H^inf, communities, NMI/ARI)")
    pos = np.cumsum(rng.normal(size=(500, 5, 2)) * 0.05, axis=0)
    tr = Trajectory(pos, dt=0.1, labels=[0, 0, 1, 1, 1])
    t = _best_of(lambda: entropy_timeline(tr, progress=False), 3)
    print(f"  {t:.3f} s")

    count = 10 if args.quick else 50
    sizes = (8, 12) if args.quick else (8, 12, 16)
    print(f"\nGreedy H^2 vs exact H^2, {count} graphs per family and n: hits and mean gap (bits)")
    print(f"{'family':>6} {'n':>3} | {'merges only':>14} | {'refined':>14} | "
          f"{'warm (shuffled)':>15} | binary H^inf gap")  # fmt: skip
    for family, make in FAMILIES.items():
        for n in sizes:
            before, after, warm, binary = [], [], [], []
            for _ in range(count):
                w = make(rng, n)
                h2, hinf = optimal_tree(w, 2).entropy, optimal_tree(w).entropy
                before.append(greedy_tree(w, refine=False).entropy - h2)
                after.append(greedy_tree(w).entropy - h2)
                # a warm start from a poor guess: the exact communities with 2 agents swapped
                guess = optimal_tree(w, 2).communities()
                i, j = rng.choice(n, 2, replace=False)
                guess[[i, j]] = guess[[j, i]]
                warm.append(greedy_tree(w, start=guess).entropy - h2)
                binary.append(greedy_tree(w, None).entropy - hinf)
            print(f"{family:>6} {n:>3} | {_hits(before)} | {_hits(after)} | {_hits(warm):>15} | "
                  f"{np.mean(binary):>16.4f}")  # fmt: skip

    heights = (3, 4, 5, 6)
    print(f"\nGreedy H^k vs exact H^k, {count} graphs per family and n: hits and mean gap (bits)")
    print(f"{'family':>6} {'n':>3} | " + " | ".join(f"{f'k = {k}':>14}" for k in heights)
          + " | H^k rises with k | H^inf above H^6")  # fmt: skip
    for family, make in FAMILIES.items():
        for n in (8, 12):
            gaps: dict[int, list[float]] = {k: [] for k in heights}
            rises = above = 0
            for _ in range(count):
                w = make(rng, n)
                greedy = [greedy_tree(w, k).entropy for k in (2, *heights)]
                rises += any(b > a + 1e-12 for a, b in zip(greedy, greedy[1:], strict=False))
                above += greedy_tree(w, None).entropy > greedy[-1] + 1e-12
                for k, h in zip(heights, greedy[1:], strict=True):
                    gaps[k].append(h - optimal_tree(w, k).entropy)
            print(f"{family:>6} {n:>3} | " + " | ".join(_hits(gaps[k]) for k in heights)
                  + f" | {rises:>16} | {above:>15}")  # fmt: skip


def part_timeline(rng: np.random.Generator, args: argparse.Namespace) -> None:
    n, frames = (2000, 100) if args.quick else (10_000, 1000)
    n, frames = args.agents or n, args.frames or frames
    tr = swarm_trajectory(rng, n, frames, step=args.step)
    cfg = GraphConfig(beta=0, gamma=0)  # weights exp(-|x_i - x_j|^2), pairs within radius 1
    print(
        f"Timeline: {n:,} agents, {frames:,} frames, persistent random walk ({args.step} per "
        f"frame and axis), sparse graphs within radius 1, rebuild = {args.rebuild}, "
        f"dirty = {args.dirty}"
    )
    entropy_timeline(Trajectory(tr.positions[:2, :300], dt=0.1), graph=cfg, radius=1.0)
    table, wall, cpu = _clock(
        lambda: entropy_timeline(
            tr, graph=cfg, radius=1.0, rebuild=args.rebuild, dirty=args.dirty, progress=False
        )
    )
    print(
        f"  entropy_timeline, warm starts (graphs, H^1, H^2, H^inf, communities): {wall:.1f} s "
        f"wall, {cpu:.1f} s CPU; {wall / frames * 1e3:.1f} ms per frame"
    )
    print(
        "\nframe  change  method |  H2 warm  H2 scratch   excess | scratch ms | "
        "Hinf warm | communities warm/scratch"
    )
    excess, scratch_time, scratch_cpu, ref = [], 0.0, 0.0, None
    for f, w in enumerate(proximity_graphs(tr.positions, dt=tr.dt, radius=1.0, beta=0, gamma=0)):
        row = table.iloc[f]
        if row["method"] != "warm":
            ref = w
        assert ref is not None
        scratch, t_wall, t_cpu = _clock(lambda w=w: greedy_tree_unchecked(w, 2))
        scratch_time += t_wall
        scratch_cpu += t_cpu
        excess.append(row["H2"] / scratch.entropy - 1.0)
        print(
            f"{f:>5} {graph_change(w, ref):>7.3f} {row['method']:>7} | {row['H2']:>8.4f} "
            f"{scratch.entropy:>11.4f} {excess[-1]:>+8.3%} | {t_wall * 1e3:>10.1f} | "
            f"{row['Hinf']:>9.4f} | {row['n_communities']}/{scratch.communities().max() + 1}",
            flush=True,
        )
    e = np.array(excess)
    rebuilt = int((table["method"] == "greedy").sum())
    print(
        f"\n  today's from-scratch greedy H^2 alone, every frame: {scratch_time:.1f} s wall, "
        f"{scratch_cpu:.1f} s CPU ({scratch_time / frames * 1e3:.1f} ms per frame)"
    )
    print(
        f"  warm timeline vs scratch H^2 alone: {scratch_time / wall:.1f}x wall, "
        f"{scratch_cpu / cpu:.1f}x CPU; {rebuilt} of {frames} frames solved from single agents"
    )
    print(
        f"  H^2 warm over scratch: max {e.max():+.3%}, mean {e.mean():+.3%}, min {e.min():+.3%}; "
        f"frames above +{TOLERANCE:.1%}: {int((e > TOLERANCE).sum())}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--part", action="append", choices=PARTS, help="run only this part")
    parser.add_argument("--quick", action="store_true", help="smaller sizes, fewer graphs")
    parser.add_argument("--full10", action="store_true", help="time n=10 exhaustively in full")
    parser.add_argument("--baseline", default="90ce78b", help="git revision of today's solver")
    parser.add_argument(
        "--greedy-baseline", default="24df3ee", help="git revision of the greedy before issue 14"
    )
    parser.add_argument("--step", type=float, default=0.01, help="swarm motion per frame")
    parser.add_argument("--rebuild", type=float, default=REBUILD, help="timeline rebuild rule")
    parser.add_argument("--dirty", type=float, default=DIRTY, help="timeline dirty-agent rule")
    parser.add_argument("--agents", type=int, help="timeline: swarm size instead of 10,000")
    parser.add_argument("--frames", type=int, help="timeline: frames instead of 1,000")
    args = parser.parse_args()
    rng = np.random.default_rng(0)

    t0 = time.perf_counter()
    w4 = _graph(rng, 4)
    for h in (1, 2, 3, None):
        optimal_tree(w4, h)
        greedy_tree(w4, h)
    greedy_tree(w4, start=[0, 0, 1, 1])
    greedy_tree(w4, None, start=[0, 0, 1, 1])
    exhaustive_minimum(w4)
    K.binary_dp(*K.subset_stats(w4, float(w4.sum()))[:3])
    print(f"numba first call (compile or cache load): {time.perf_counter() - t0:.2f} s")
    print(f"load average at start: {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs\n")
    for part in args.part or PARTS:
        {"exact": part_exact, "greedy": part_greedy, "timeline": part_timeline}[part](rng, args)
        print(f"\n(load average now: {os.getloadavg()[0]:.1f})\n")


def pursuit_speed(steps: int = 50, seed: int = 0) -> None:
    """Time per structural-entropy frame on ``magent/adversarial_pursuit`` (issue 13): 75 agents
    (25 predators, 50 prey) of a random policy, positions in grid cells and velocities one-step
    differences (``collabmarl.rollout.states``). The rollout is timed apart; each graph setting
    is timed warm (after a 2-frame warm-up) over all ``steps + 1`` frames, with the solver mix.
    Run: ``.venv/bin/python benchmarks/entropy_speed.py --pursuit [--steps N]``."""
    from collabmarl.entropy import GraphConfig
    from collabmarl.experiment.sources import random_source
    from collabmarl.rollout import record_rollout

    env = random_source("magent/adversarial_pursuit").env(1, seed)
    t0 = time.perf_counter()
    try:
        (tr,) = record_rollout(env, n_steps=steps, seed=seed)
    finally:
        env.close()
    print(f"adversarial_pursuit: {tr.n_agents} agents, {tr.n_frames} frames; random rollout "
          f"{(time.perf_counter() - t0) / steps * 1e3:.1f} ms per step")  # fmt: skip
    for alpha in (1.0, 0.01):
        graph = GraphConfig(alpha=alpha, tau=0.05)
        entropy_timeline(Trajectory(tr.positions[:2], tr.velocities[:2], dt=tr.dt), graph=graph,
                         progress=False)  # fmt: skip
        t0 = time.perf_counter()
        table = entropy_timeline(tr, graph=graph, progress=False)
        per = (time.perf_counter() - t0) / tr.n_frames
        mix = ", ".join(f"{k} {v}" for k, v in table["method"].value_counts().items())
        print(f"  alpha {alpha:<5} tau 0.05: {per * 1e3:8.2f} ms per SE frame ({mix}; mean "
              f"{table['n_edges'].mean():.0f} edges, {table['n_communities'].mean():.1f} "
              "communities)")  # fmt: skip


def _pursuit_main() -> None:
    parser = argparse.ArgumentParser(description=pursuit_speed.__doc__)
    parser.add_argument("--pursuit", action="store_true", help="time SE on adversarial_pursuit")
    parser.add_argument("--steps", type=int, default=50, help="rollout steps (frames - 1)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    pursuit_speed(args.steps, args.seed)


if __name__ == "__main__":
    import sys

    _pursuit_main() if "--pursuit" in sys.argv else main()
