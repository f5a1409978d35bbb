"""Command line of the reports, built from stored results only.

    python -m reports build RESULTS [--out DIR] [--history PAGE]
    python -m reports compare RESULTS [RESULTS_B] --a METHOD [--b METHOD]
        [--metric shape_rms_mirror] [--min-effect 0.005] [--dataset NAME ...]
    python -m reports check RESULTS --baseline FILE [--relative X] [--floor X] [--speed X]
        [--speed-long X] [--allow-missing PATTERN ...] [--out DIR] [--write-baseline]
    python -m reports history [--history FILE] [--out DIR] [--baseline FILE]
        [--add RESULTS ...]
    python -m reports docs RUN_FOLDER [--page docs/papers.md]
    python -m reports map FOLDER [--out DIR] [--doc docs/map.md]
    python -m reports bisect RUN_FOLDER [--history FILE] [--repo DIR]
    python -m reports leaderboard RESULTS [--out DIR] [--own-support DATASET ...]
    python -m reports merge RESULTS RESULTS ... --out DIR
    python -m reports submit FOLDER --benchmark RUN_FOLDER
    python -m reports publish FOLDER ... --out SITE [--history FILE]
    python -m reports advice RUN_FOLDER [RUN_FOLDER ...]
    python -m reports advice-map FOLDER [--out DIR]

RESULTS is a results.csv, a run folder or a sweep folder. Every command that writes files
takes --out as the folder to write them into. Exit status 0 on success,
2 on bad input (one-line message), 1 on an internal error or a failed check (a
regression, or a baseline cell that is missing or could not be paired).
"""
from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from bench.types import ConfigError, InputError
from reports import stats
from reports.compare import MIN_EFFECT, comparison_markdown, compare
from reports.nightly import history, regression
from reports.pages.report import build
from reports.results import METRICS, load_results
from reports.tables import markdown_table

log = logging.getLogger("reports")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m reports", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("build", help="rebuild summary.md/.csv/.tex, plots and report.html")
    p.add_argument("results", type=Path)
    p.add_argument("--out", type=Path, help="folder to write into (default: the results')")
    p.add_argument("--history", help="a link to the history page, shown with the verdict")

    p = sub.add_parser("compare", help="paired comparison of two methods")
    p.add_argument("results", type=Path)
    p.add_argument("results_b", type=Path, nargs="?", help="a second table for method B")
    p.add_argument("--a", required=True, help="method A (label as in the table)")
    p.add_argument("--b", help="method B (default: the same as A, for two tables)")
    p.add_argument("--metric", default="shape_rms_mirror", choices=METRICS)
    p.add_argument("--min-effect", type=float, default=MIN_EFFECT)
    p.add_argument("--dataset", action="append", help="only this dataset (repeatable)")
    p.add_argument("--resamples", type=int, default=stats.RESAMPLES)
    p.add_argument("--seed", type=int, default=stats.SEED)

    p = sub.add_parser("check", help="paired regression check against a baseline file")
    p.add_argument("results", type=Path)
    p.add_argument("--baseline", type=Path, required=True)
    p.add_argument("--relative", type=float, default=regression.RELATIVE,
                   help="accuracy threshold, share of the baseline mean")
    p.add_argument("--floor", type=float, default=regression.FLOOR,
                   help="accuracy threshold, absolute part")
    p.add_argument("--speed", type=float, default=regression.SPEED,
                   help="speed threshold: regressed beyond a growth of 1 + SPEED")
    p.add_argument("--speed-long", type=float, default=regression.SPEED_LONG,
                   help="speed threshold of methods with trials of milliseconds")
    p.add_argument("--allow-missing", action="append", default=[], metavar="PATTERN",
                   help="baseline cells that may be absent: a method, a dataset or "
                        "'METHOD on DATASET' (wildcards * and ?; repeatable)")
    p.add_argument("--out", type=Path, help="write regression.csv and regression.md here")
    p.add_argument("--write-baseline", action="store_true",
                   help="rewrite the baseline from RESULTS instead of checking")

    p = sub.add_parser("history", help="the history page (and --add: record runs first)")
    p.add_argument("--history", type=Path, default=Path("outputs") / "history.sqlite",
                   help="the history store (default: outputs/history.sqlite)")
    p.add_argument("--out", type=Path, help=f"folder to write {history.PAGE_FILE} into "
                   "(default: the store's)")
    p.add_argument("--baseline", type=Path, default=regression.BASELINES / "nightly.csv",
                   help="the baseline to mark (default: the nightly's)")
    p.add_argument("--add", type=Path, action="append", default=[],
                   help="record this results folder first (with its regression.csv)")

    p = sub.add_parser("leaderboard", help="common-support leaderboard, profiles and ranks")
    p.add_argument("results", type=Path)
    p.add_argument("--out", type=Path, help="folder to write into (default: the results')")
    p.add_argument("--own-support", action="append", metavar="DATASET",
                   help="rank this dataset on each method's own support, marked as not like "
                        "for like (repeatable; without it a dataset whose common support "
                        "cannot be formed is refused)")

    p = sub.add_parser("merge", help="combine results tables of runs, shards or machines")
    p.add_argument("sources", type=Path, nargs="+", help="results.csv files, run, sweep "
                   "or merged folders")
    p.add_argument("--out", type=Path, required=True, help="the new folder to write into")

    p = sub.add_parser("submit", help="enter a method that ran elsewhere, scored here")
    p.add_argument("folder", type=Path, help="submission.yaml and one NPZ per sequence")
    p.add_argument("--benchmark", type=Path, required=True,
                   help="the run folder whose sequences it reconstructed (save=true)")

    p = sub.add_parser("publish", help="a static site of runs: an index, their pages, the "
                       "nightly history")
    p.add_argument("folders", type=Path, nargs="+", help="run or sweep folders")
    p.add_argument("--out", type=Path, required=True, help="the site's folder (new, or an "
                   "earlier site to add to)")
    p.add_argument("--history", type=Path, default=Path("outputs") / "history.sqlite",
                   help="the history store to publish (default: outputs/history.sqlite; "
                   "none there: no history page)")

    p = sub.add_parser("docs", help="put a paper suite's tables into a docs page")
    p.add_argument("folder", type=Path, help="the run folder of python -m bench suite=KIND")
    p.add_argument("--page", type=Path, default=Path("docs/papers.md"))

    p = sub.add_parser("map", help="rebuild map.csv and map.html of a map run (suite=map)")
    p.add_argument("folder", type=Path, help="the run or sweep folder of python -m bench "
                   "suite=map")
    p.add_argument("--out", type=Path, help="folder to write into (default: the results')")
    p.add_argument("--doc", type=Path, help="also write this findings page (docs/map.md)")

    p = sub.add_parser("advice", help="rebuild advice.md/.csv/.html of an advice run "
                       "(suite=advise); a row per run")
    p.add_argument("folders", type=Path, nargs="+",
                   help="run folders of python -m bench suite=advise")

    p = sub.add_parser("advice-map", help="write the map the advice reads (reports/advice/"
                       "map.csv, map.json) from a map run")
    p.add_argument("folder", type=Path, help="the run or sweep folder of python -m bench "
                   "suite=map")
    p.add_argument("--out", type=Path, help="folder to write into (default: the map the "
                   "advice reads, reports/advice/)")

    p = sub.add_parser("bisect", help="find the commit that moved a nightly's cells")
    p.add_argument("folder", type=Path, help="the run folder of a checked nightly")
    p.add_argument("--history", type=Path, help="the history store (default: the run's)")
    p.add_argument("--repo", type=Path, help="the harness's git checkout (default: the one "
                   "python -m reports runs from)")
    return parser


def run(args: argparse.Namespace) -> int:
    """Do the command; the exit status."""
    if args.command == "build":
        paths = build(args.results, args.out, history=args.history)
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
        from reports.papers.docs import include_tables  # loads matplotlib (reports.papers.experiments)
        for kind in include_tables(args.folder, args.page):
            print(f"{args.page}: {kind} table from {args.folder / (kind + '.md')}")
        return 0
    if args.command == "map":
        from reports.map.grid import build_map  # loads matplotlib
        paths = build_map(args.folder, doc=args.doc, out=args.out)
        print("\n".join(str(p) for p in paths.values()))
        return 0
    if args.command == "advice":
        from reports.advice import summary
        print(markdown_table(summary(args.folders)))
        return 0
    if args.command == "advice-map":
        from reports.advice.stored import write_stored
        from reports.advice.stored import HERE
        print(write_stored(args.folder, args.out or HERE))
        return 0
    if args.command == "history":
        return show_history(args)
    if args.command == "bisect":
        from reports.nightly.bisect import bisect_folder

        bisect_folder(args.folder, args.history, args.repo)
        return 0
    if args.command == "leaderboard":
        from reports.leaderboard.board import write_leaderboard  # loads matplotlib
        print(write_leaderboard(args.results, args.out,
                                own_support=tuple(args.own_support or ()))["md"].read_text())
        return 0
    if args.command == "merge":
        return show_merge(args)
    if args.command == "publish":
        from reports.travel.publish import publish  # loads matplotlib

        done = publish(args.folders, args.out, args.history)
        for run_id in done["kept"]:
            print(f"already published, kept as it was: {run_id}")
        print(f"published {len(done['added'])} runs: {done['index']}")
        return 0
    if args.command == "submit":
        from reports.travel.submit import submit  # loads matplotlib

        done = submit(args.folder, args.benchmark)
        print(f"{done['method']}: {done['rows']} reconstructions scored and added; "
              f"the leaderboard: {done['leaderboard']}")
        print(done["leaderboard"].read_text())
        return 0
    results = load_results(args.results)
    if args.write_baseline:
        print(regression.write_baseline(results, args.baseline, history.provenance(results)))
        return 0
    baseline = regression.read_baseline(args.baseline)
    allowed = regression.allowed_missing(args.allow_missing, baseline.cells(),
                                         "--allow-missing")
    verdict = regression.check(results, baseline, args.relative, args.floor, args.speed,
                               args.speed_long, coverage=regression.Coverage(left_out=allowed))
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        verdict.write(args.out)
    print(verdict.markdown())
    return 1 if verdict.failed else 0


def show_history(args: argparse.Namespace) -> int:
    """Record the --add folders, write the page, print its path and the speed spread."""
    for folder in args.add:
        results = load_results(folder)
        where = folder if folder.is_dir() else folder.parent
        verdict = regression.load_verdict(where)
        run = history.record_run(args.history, results, verdict, folder=str(where))
        print(f"recorded run {run}")
    baseline = regression.read_baseline(args.baseline) if args.baseline.is_file() else None
    hist = history.load(args.history)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
    page = history.write_page(args.history, None if args.out is None else
                              args.out / history.PAGE_FILE, baseline, hist)
    spread = history.speed_spread(hist)
    print(history.holdings(hist))
    print(markdown_table(spread) if len(spread) else
          "No run checked against a baseline yet, so no speed spread: `python -m bench "
          "suite=nightly` records checked runs.")
    print(page)
    return 0


def show_merge(args: argparse.Namespace) -> int:
    """Merge the sources into --out; print what was merged and what was kept apart."""
    from reports.travel.merge import merge

    done = merge(args.sources, args.out)
    print(f"merged {done.rows} rows of {done.sources} sources into {done.folder / 'results.csv'}"
          f" ({done.duplicates} duplicate rows kept once)")
    for line in done.apart:
        print(f"kept apart by machine: {line}")
    return 0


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
