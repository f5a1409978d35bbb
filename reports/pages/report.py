"""Building the whole report of a run or a sweep from its stored results."""
from __future__ import annotations

import logging
from pathlib import Path

from reports.compare import of_two_methods
from reports.nightly.regression import load_verdict
from reports.results import RESULTS_FILE, cell_tables, concat_tables, load_results, typed
from reports.tables import summary_table, write_tables

log = logging.getLogger(__name__)

REPORT_FILE = "report.html"


def build(path: str | Path, out: str | Path | None = None,
          history: str | None = None) -> dict[str, Path]:
    """Rebuild summary.md, summary.csv, summary.tex, plots/*.png and report.html (with the
    verdict of the folder's regression.csv first, when there is one, and its forensics, then
    its leaderboard, when it has a leaderboard.csv: reports.leaderboard.board; for a
    table of two methods, their paired comparison: reports.compare.of_two_methods).

    path: a results.csv, a run folder or a sweep folder (see results.find_tables);
    out: the folder to write into (default: the folder of the results); history: a link
    to the history page, shown with the verdict.
    Returns {"md", "csv", "tex", "html": path, "plot:<title>": path, ...}.
    """
    # matplotlib loads only when a report is built, not for every import of reports
    from reports.nightly.forensics import section
    from reports.pages.html import write_html
    from reports.leaderboard.board import load_outputs
    from reports.pages.plots import write_plots

    path = Path(path)
    out = Path(out) if out is not None else (path if path.is_dir() else path.parent)
    df = load_results(path)
    summary = summary_table(df)
    paths = write_tables(summary, out)
    plots = write_plots(df, out / "plots")
    paths.update({f"plot:{p.title}": p.path for p in plots})
    paths["html"] = write_html(df, summary, plots, out / REPORT_FILE,
                               title=f"Benchmark report: {path.resolve().name}",
                               verdict=load_verdict(out), history=history,
                               forensics=section(out), leaderboard=load_outputs(out),
                               comparison=of_two_methods(df))
    log.debug("report written to %s", paths["html"])
    return paths


def combine(sweep_dir: str | Path, report: bool = True) -> Path:
    """Combine the cells' results.csv below `sweep_dir` into `sweep_dir`/results.csv
    (rows copied as text, cells in natural order) and build its report there (unless not
    `report`: a map's cells have their own, reports.map.grid).

    Returns the path of the combined report.html (results.csv without the report).
    """
    sweep_dir = Path(sweep_dir)
    cells = cell_tables(sweep_dir)
    raw = concat_tables(cells)
    typed(raw, where=str(sweep_dir))  # refuse garbage before writing anything
    raw.to_csv(sweep_dir / RESULTS_FILE, index=False)
    log.info("combined %d results tables (%d rows) into %s", len(cells), len(raw),
             sweep_dir / RESULTS_FILE)
    return build(sweep_dir)["html"] if report else sweep_dir / RESULTS_FILE
