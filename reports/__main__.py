"""Command line of the reports, built from stored results only.

    python -m reports build RESULTS [--out DIR]
    python -m reports compare RESULTS [RESULTS_B] --a METHOD [--b METHOD]
        [--metric shape_rms_mirror] [--min-effect 0.005] [--dataset NAME ...]
    python -m reports check RESULTS --baseline FILE [--accuracy-tol X] [--speed-ratio X]
        [--write-baseline]
    python -m reports docs RUN_FOLDER [--page docs/papers.md]

RESULTS is a results.csv, a run folder or a sweep folder. Exit status 0 on success,
2 on bad input (one-line message), 1 on an internal error or a detected regression.
"""
from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from bench.types import ConfigError, InputError
from reports import stats
from reports.compare import comparison_markdown, compare
from reports.regression import (ACCURACY_TOL, SPEED_RATIO, check, read_baseline,
                                write_baseline)
from reports.report import build
from reports.results import METRICS, load_results

log = logging.getLogger("reports")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m reports", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("build", help="rebuild summary.md/.csv/.tex, plots and report.html")
    p.add_argument("results", type=Path)
    p.add_argument("--out", type=Path, help="folder to write into (default: the results')")

    p = sub.add_parser("compare", help="paired comparison of two methods")
    p.add_argument("results", type=Path)
    p.add_argument("results_b", type=Path, nargs="?", help="a second table for method B")
    p.add_argument("--a", required=True, help="method A (label as in the table)")
    p.add_argument("--b", help="method B (default: the same as A, for two tables)")
    p.add_argument("--metric", default="shape_rms_mirror", choices=METRICS)
    p.add_argument("--min-effect", type=float, default=0.005)
    p.add_argument("--dataset", action="append", help="only this dataset (repeatable)")
    p.add_argument("--resamples", type=int, default=stats.RESAMPLES)
    p.add_argument("--seed", type=int, default=stats.SEED)

    p = sub.add_parser("check", help="regression check against a baseline file")
    p.add_argument("results", type=Path)
    p.add_argument("--baseline", type=Path, required=True)
    p.add_argument("--accuracy-tol", type=float, default=ACCURACY_TOL)
    p.add_argument("--speed-ratio", type=float, default=SPEED_RATIO)
    p.add_argument("--write-baseline", action="store_true",
                   help="rewrite the baseline from RESULTS instead of checking")

    p = sub.add_parser("docs", help="put a paper suite's tables into a docs page")
    p.add_argument("folder", type=Path, help="the run folder of python -m bench suite=KIND")
    p.add_argument("--page", type=Path, default=Path("docs/papers.md"))
    return parser


def run(args: argparse.Namespace) -> int:
    """Do the command; the exit status."""
    if args.command == "build":
        paths = build(args.results, args.out)
        print(paths["html"])
        return 0
    if args.command == "compare":
        if args.b is None and args.results_b is None:
            raise InputError("compare: give --b METHOD, or a second results table")
        b = args.b or args.a
        results_b = None if args.results_b is None else load_results(args.results_b)
        result = compare(load_results(args.results), args.a, b, results_b=results_b,
                         metric=args.metric, min_effect=args.min_effect,
                         datasets=args.dataset, resamples=args.resamples, seed=args.seed)
        names = (args.a, b) if results_b is None else (f"{args.results}:{args.a}",
                                                       f"{args.results_b}:{b}")
        print(comparison_markdown(result, *names, args.metric, args.min_effect))
        return 0
    if args.command == "docs":
        from reports.docs import include_tables  # loads matplotlib (reports.papers)
        for kind in include_tables(args.folder, args.page):
            print(f"{args.page}: {kind} table from {args.folder / (kind + '.md')}")
        return 0
    if args.write_baseline:
        print(write_baseline(load_results(args.results), args.baseline))
        return 0
    verdict = check(load_results(args.results), read_baseline(args.baseline),
                    args.accuracy_tol, args.speed_ratio)
    print(verdict.markdown())
    return 1 if verdict.regressed else 0


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    args = _parser().parse_args(argv)
    try:
        return run(args)
    except (InputError, ConfigError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except Exception:  # an internal error: show where
        log.exception("internal error")
        return 1


if __name__ == "__main__":
    sys.exit(main())
