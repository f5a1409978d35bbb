"""After a suite's cells ran: its report, its paper figures, its regression check, its history.

A suite config (bench/conf/suite/*.yaml) has `name`, `trials`, `blocks` (cross products of
methods x datasets x swept values, see bench.kernel.suite_cells) and optionally
`paper` (kanatani2007 | christy1996: the paper's tables and figure), `baseline` (a file
name under reports/nightly/baselines/: compare with it, write regression.csv and regression.md,
exit 1 on a regression), `update_baseline` (write the baseline from this run instead),
`accuracy_relative`, `accuracy_floor`, `speed_threshold`, `speed_threshold_long`
(reports.nightly.regression), `recorded` (false: leave the recorded blocks out, and judge the
generated cells only), `allow_missing` (cells that may be absent: a method, a dataset or
'METHOD on DATASET', wildcards * and ?), `history` (a history store to record every run
of the suite in, e.g. `${history}`: on a machine other than the baseline's, speed is
judged against the suite's recent runs there), `bisect` (true: on a regression, find
the commit that caused it, reports.nightly.bisect), `leaderboard` (true: write the leaderboard,
reports.leaderboard.board, which report.html then shows), `map` (true: the suite is a map,
reports.map.grid), `grids` and `grid` (a block with `grid: true` sweeps the grid that `grid`
names among `grids`);
and `shards` / `shard` to split the cells over the jobs of a multirun
(`-m suite=nightly suite.shards=4 suite.shard=0,1,2,3`): job i runs the cells of a
quarter of the datasets (dealt out in the order of a digest, bench.shards.shard_cells),
then takes over the datasets of the sweep's other jobs that none has begun
(bench.shards.shard_work), and the multirun's end (bench.callbacks) finishes the suite on
the combined table, so a sharded nightly is checked and recorded once, by one process.
"""
from __future__ import annotations

import logging
import os
from pathlib import Path

import pandas as pd
from omegaconf import DictConfig

from bench.types import InputError

log = logging.getLogger(__name__)

#: Written into a run folder: the suite's cells that did not run, and why.
NOT_RUN = "not-run.csv"


def thresholds(suite: DictConfig) -> dict:
    """The regression check's thresholds from the suite config (InputError if one is not a
    number >= 0): checked before the cells run, so that a typo does not cost a run."""
    from reports.nightly import regression

    values = dict(rel=suite.get("accuracy_relative", regression.RELATIVE),
                  floor=suite.get("accuracy_floor", regression.FLOOR),
                  speed=suite.get("speed_threshold", regression.SPEED),
                  speed_long=suite.get("speed_threshold_long", regression.SPEED_LONG))
    regression.check_thresholds(**values)
    return values


def suite_labels(suite: DictConfig, recorded: bool | None = None) -> dict:
    """The suite's cells (method label, dataset label) -> True for a recorded cell
    (see bench.kernel.suite_cells)."""
    from bench.kernel import cell_labels, suite_cells

    return {cell_labels(o): rec for o, _, rec in suite_cells(suite, recorded)}


def allowed_missing(suite: DictConfig) -> dict:
    """The cells suite.allow_missing names (InputError for a pattern naming none): checked
    before the cells run."""
    from reports.nightly.regression import allowed_missing as allowed

    return allowed(list(suite.get("allow_missing") or []), list(suite_labels(suite, True)),
                   "suite.allow_missing")


def write_not_run(out_dir: Path, not_run: dict) -> None:
    """The cells that did not run (cell -> reason) into NOT_RUN (removed when none)."""
    path = out_dir / NOT_RUN
    if not not_run:
        path.unlink(missing_ok=True)
        return
    pd.DataFrame([(m, d, why) for (m, d), why in not_run.items()],
                 columns=["method", "dataset", "reason"]).to_csv(path, index=False)


def read_not_run(out_dir: Path) -> dict:
    """The cells that did not run in `out_dir` or in its shards' folders."""
    found = {}
    for path in [out_dir / NOT_RUN, *sorted(out_dir.glob(f"*/{NOT_RUN}"))]:
        if path.is_file():
            table = pd.read_csv(path, dtype=str, keep_default_na=False)
            found.update({(m, d): why for m, d, why in table.itertuples(index=False)})
    return found


def coverage(suite: DictConfig, baseline, out_dir: Path):
    """Why the baseline's cells that are absent from this run are absent: the reasons
    recorded while the cells ran, the cells the suite no longer has; and those left out
    on purpose (suite.recorded=false, suite.allow_missing)."""
    from reports.nightly.regression import Coverage

    cells = suite_labels(suite, True)
    not_run = {c: f"not a cell of suite {suite.get('name', '')} (rewrite the baseline on "
                  "purpose)" for c in baseline.cells() if c not in cells}
    not_run.update(read_not_run(out_dir))
    left_out = {} if suite.get("recorded", True) else {
        c: "suite.recorded=false" for c, rec in cells.items()
        if rec}
    left_out.update(allowed_missing(suite))
    return Coverage(not_run, left_out)


def speed_reference(baseline, meta: dict, store: str | None, suite: DictConfig):
    """The baseline's speed rows on the machine that made them; elsewhere the median of
    the suite's recent runs on this machine in the history store."""
    from reports.nightly.history import same_machine, speed_reference as recent
    from reports.nightly.regression import SpeedReference, baseline_speed

    if same_machine(baseline.meta.get("machine"), meta["machine"]):
        return baseline_speed(baseline, "the baseline's time ratios (made on this machine, "
                                        f"commit {baseline.meta.get('commit', '?')[:12]})")
    if not store:
        return SpeedReference(None, "nothing: the baseline was made on another machine and "
                                    "no history store is kept here (history=null)")
    return recent(store, str(suite.get("name", "")), meta["machine"])


def finish_suite(suite: DictConfig, df: pd.DataFrame, out_dir: Path,
                 history: str | None = None) -> int:
    """Check the baseline (or rewrite it), record the run in the history store (`history`,
    else the suite's own `history`), write the report with the verdict first (and paper
    outputs). Returns the exit status: 1 when the check failed (a regression, or a
    baseline cell that did not run or could not be paired), else 0. A map suite (`map:
    true`) writes its map instead (reports.map.grid: map.csv, map.html), not the report of
    every cell."""
    if suite.get("map"):
        from reports.map.grid import wins, write_map
        from reports.tables import markdown_table

        paths = write_map(df, out_dir)
        print(markdown_table(wins(pd.read_csv(paths["csv"]))))
        print(f"results: {out_dir}\nmap: {paths['html']}")
        return 0
    from reports.nightly import regression
    from reports.nightly.history import provenance, record_run, write_page
    from reports.papers.experiments import write_paper
    from reports.nightly.regression import baseline_path
    from reports.pages.report import build

    if suite.get("paper"):
        for path in write_paper(suite.paper, df, out_dir).values():
            log.info("wrote %s", path)
        print((out_dir / f"{suite.paper}.md").read_text())
    if suite.get("leaderboard"):
        from reports.leaderboard.board import write_leaderboard

        print(write_leaderboard(out_dir, df=df)["md"].read_text())
    verdict, label = None, None
    meta = provenance(df)
    path = baseline_path(suite.baseline) if suite.get("baseline") else None
    base = None
    store = history or suite.get("history")
    if path is not None:
        if suite.get("update_baseline"):
            path.parent.mkdir(parents=True, exist_ok=True)
            regression.write_baseline(df, path, meta)
            print(f"baseline rewritten: {path}")
            label = "new baseline"
        else:
            base = regression.read_baseline(path)
            verdict = regression.check(df, base, **thresholds(suite),
                                       coverage=coverage(suite, base, out_dir),
                                       speed_reference=speed_reference(base, meta, store,
                                                                       suite))
            verdict.write(out_dir)
            print(verdict.markdown())
    page = None
    if store:
        record_run(store, df, None if verdict is None else verdict.table,
                   suite=str(suite.get("name", "")), folder=str(out_dir), label=label,
                   meta=meta)
        if base is None and path is not None and path.is_file():
            base = regression.read_baseline(path)  # the one just rewritten
        page = write_page(store, baseline=base)
        print(f"history: {page}")
    link = None if page is None else os.path.relpath(page.resolve(), out_dir.resolve())
    print(f"report: {build(out_dir, history=link)['html']}")
    if suite.get("bisect") and store and verdict is not None and verdict.regressed:
        from reports.nightly.bisect import bisect_folder

        try:  # the culprit, into the report; the nightly's verdict stands either way
            bisect_folder(out_dir, store)
        except InputError as exc:
            print(f"bisect: error: {exc}")
    return 1 if verdict is not None and verdict.failed else 0
