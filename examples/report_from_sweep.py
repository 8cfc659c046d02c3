"""A report from a sweep: rliable tables, figures and an HTML page from its run folders.

    python examples/report_from_sweep.py results/cpu-balance-wheel/sweep --out report
    python examples/report_from_sweep.py results/cpu-balance-wheel/sweep --out report --smoke

Any folder of BenchMARL run folders works, as do marl-eval JSON files from other frameworks
(``collab report --help``). ``--smoke`` uses 50 bootstrap replications instead of 2000.
"""

from __future__ import annotations

import argparse

from collabmarl.report.pipeline import make_report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", nargs="+", help="sweep folders, run folders or marl-eval json")
    parser.add_argument("--out", required=True, help="folder for the report")
    parser.add_argument("--smoke", action="store_true", help="50 bootstrap replications")
    args = parser.parse_args()

    report = make_report(args.sweep, args.out, reps=50 if args.smoke else 2000, progress=False)
    print(report.summary)
    print(f"open {report.out / 'index.html'}")


if __name__ == "__main__":
    main()
