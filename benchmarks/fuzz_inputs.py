"""Hostile inputs, fuzzed: how many each reader was given and what became of them (issue: hostile
input). The strategies and probes are those of ``tests/safety/hostile.py``.

Each reader gets ``--examples`` inputs drawn by hypothesis (derandomized: the same inputs every
run): NaN and inf, wrong shapes and dtypes, ragged rows, empty and truncated files, huge agent
counts, non-UTF-8 bytes, JSON and YAML of the wrong structure, ``!!python`` tags, random text,
checkpoints of a real run damaged at random offsets (flipped, cut short, bytes inserted, their
records gone or hostile). A reader keeps its contract when it refuses bad input with a
CollabError that names the problem (the report loader: a listed Problem, with the good run beside
it still read; a resume: goes on from an earlier checkpoint, renaming the damaged ones, never
losing a file), accepts only valid input, and leaves no file behind.

Usage: .venv/bin/python benchmarks/fuzz_inputs.py [--examples 200] [--show 3] [--reader NAME]
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import time
import warnings
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--examples", type=int, default=200, help="inputs per reader (200)")
    parser.add_argument("--show", type=int, default=3, help="broken cases to print per reader")
    parser.add_argument("--reader", action="append", default=None, metavar="NAME",
                        help="fuzz only this reader, e.g. checkpoint (repeatable)")  # fmt: skip
    args = parser.parse_args()
    hostile = _load(ROOT / "tests" / "safety" / "hostile.py")
    unknown = sorted(set(args.reader or ()) - set(hostile.STRATEGIES))
    if unknown:
        parser.error(f"--reader {unknown[0]} is not one of {', '.join(hostile.STRATEGIES)}")
    warnings.simplefilter("ignore")
    broken: dict[str, list[tuple[object, object]]] = {}
    start = time.perf_counter()
    per_reader: dict[str, float] = {}
    for reader, strategy in hostile.STRATEGIES.items():
        if args.reader and reader not in args.reader:
            continue
        begin = time.perf_counter()
        _fuzz(hostile, strategy, args.examples, broken.setdefault(reader, []))
        per_reader[reader] = time.perf_counter() - begin
    seconds = time.perf_counter() - start
    print(f"fuzzed inputs, {args.examples} drawn per reader (hypothesis, derandomized), "
          f"{seconds:.0f} s\n")  # fmt: skip
    print(hostile.summary(per_reader))
    total = {k: sum(c[k] for c in hostile.TALLY.values()) for k in hostile.KEYS}
    print(f"\n{total['tried']} inputs tried, {total['other']} escaped as non-CollabError, "
          f"{total['left output']} left output, {total['broken']} broke the contract")  # fmt: skip
    for reader, cases in broken.items():
        if not cases:
            continue
        print(f"\n{reader}: {len(cases)} broken, e.g.")
        for case, out in cases[: args.show]:
            print(f"  - {case.what}: {out.broken}"[:400])  # type: ignore[attr-defined]
    return 1 if total["broken"] else 0


def _fuzz(hostile, strategy, examples: int, broken: list) -> None:  # type: ignore[no-untyped-def]
    """Probe ``examples`` cases of ``strategy``; keep the broken ones in ``broken``."""

    @settings(max_examples=examples, database=None, deadline=None, derandomize=True,
              suppress_health_check=list(HealthCheck), phases=[Phase.generate])  # fmt: skip
    @given(strategy)
    def fuzz(case: object) -> None:
        out = hostile.probe(case)
        if out.broken is not None:
            broken.append((case, out))

    fuzz()


def _load(path: Path):  # type: ignore[no-untyped-def]
    """The shared catalogue, under the name its own ``load()`` uses."""
    name = "collabmarl_safety_hostile"
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


if __name__ == "__main__":
    raise SystemExit(main())
