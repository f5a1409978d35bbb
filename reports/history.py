"""The history of benchmark runs: an SQLite store outside the run folders, and its page.

Each recorded run is one row of `runs` (time, commit, dirty flag, package versions,
machine, suite, folder, verdict) with its per-cell summaries (`cells`: the summary
statistics and the time ratio), its per-trial values (`trials`: the cell's error metric,
seconds, ref_seconds) and, for a checked run, its verdict rows (`verdicts`: the columns
of regression.csv). A run is appended in one transaction (BEGIN IMMEDIATE, with a busy
timeout), so concurrent writers wait for each other and a reader never sees half a run.
A store of another SCHEMA is refused, not misread.

Change points: per cell, every run whose per-trial values differ from the cell's run
before (a trial's status, or its value by more than rounding), with the size of the change.
"""
from __future__ import annotations

import html
import json
import logging
import os
import platform
import sqlite3
from dataclasses import dataclass, field
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

import numpy as np
import pandas as pd

from bench.records import git_output
from bench.types import InputError
from reports.regression import (ROUNDING, TIME_RATIO, VERDICT_COLUMNS, Baseline,
                                anchor, cell_mean, time_ratios, trial_table)
from reports.results import SCORED
from reports.tables import formatted, summary_table

log = logging.getLogger(__name__)

SCHEMA = 1
PAGE_FILE = "history.html"
BUSY_SECONDS = 60.0
PACKAGES = ("affine-bench", "numpy", "scipy", "pandas", "pycolmap", "hydra-core")

_TABLES = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE runs (id INTEGER PRIMARY KEY AUTOINCREMENT, time TEXT NOT NULL,
    commit_id TEXT, dirty INTEGER, versions TEXT, machine TEXT, suite TEXT, folder TEXT,
    verdict TEXT);
CREATE TABLE cells (run INTEGER NOT NULL REFERENCES runs(id), method TEXT, dataset TEXT,
    metric TEXT, trials INTEGER, ok INTEGER, failed INTEGER, skipped INTEGER, mean REAL,
    ci_low REAL, ci_high REAL, time_ratio REAL, PRIMARY KEY (run, method, dataset));
CREATE TABLE trials (run INTEGER NOT NULL REFERENCES runs(id), method TEXT, dataset TEXT,
    trial INTEGER, seed INTEGER, status TEXT, value REAL, seconds REAL, ref_seconds REAL);
CREATE INDEX trials_by_run ON trials (run);
CREATE TABLE verdicts (run INTEGER NOT NULL REFERENCES runs(id), method TEXT,
    dataset TEXT, metric TEXT, verdict TEXT, baseline REAL, current REAL, difference REAL,
    ci_low REAL, ci_high REAL, threshold REAL, pairs INTEGER, new_failures INTEGER,
    fixed_failures INTEGER);
"""


def provenance(results: pd.DataFrame) -> dict:
    """commit (of the results' rows), dirty (uncommitted changes to tracked files of the
    source tree, None if unknown), versions and machine: what a run is keyed by."""
    commits = sorted(set(results["commit"].dropna().astype(str)) - {""})
    status = git_output("status", "--porcelain", "--untracked-files=no")
    versions = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    return {"commit": ",".join(commits), "dirty": None if status is None else bool(status),
            "versions": json.dumps(versions, sort_keys=True),
            "machine": json.dumps({"node": platform.node(), "machine": platform.machine(),
                                   "cpus": os.cpu_count()}, sort_keys=True)}


def connect(path: str | Path, create: bool = True) -> sqlite3.Connection:
    """The store at `path` (made when `create` and absent), its schema checked."""
    path = Path(path)
    if not path.exists() and not create:
        raise InputError(f"{path}: no history store there; record runs with `python -m "
                         "bench suite=nightly` (or record=true), or give --history FILE")
    path.parent.mkdir(parents=True, exist_ok=True)
    has_meta = "SELECT 1 FROM sqlite_master WHERE name = 'meta'"
    try:
        conn = sqlite3.connect(path, timeout=BUSY_SECONDS, isolation_level=None)
        if create and not conn.execute(has_meta).fetchone():
            conn.execute("BEGIN IMMEDIATE")  # two first writers must not both make the tables
            if not conn.execute(has_meta).fetchone():
                for statement in _TABLES.strip().split(";"):
                    if statement.strip():
                        conn.execute(statement)
                conn.execute("INSERT INTO meta VALUES ('schema', ?)", (str(SCHEMA),))
            conn.execute("COMMIT")
        (found,) = conn.execute("SELECT value FROM meta WHERE key = 'schema'").fetchone()
    except sqlite3.DatabaseError as exc:
        raise InputError(f"{path}: not a history store of this harness ({exc})") from None
    if found != str(SCHEMA):
        conn.close()
        raise InputError(f"{path}: history schema {found}; this version reads schema "
                         f"{SCHEMA} only: use another --history file")
    return conn


def _sql(v):
    """A value as SQLite takes it: None for NaN / None, Python numbers."""
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return None
    if isinstance(v, (np.integer, np.bool_)):
        return int(v)
    if isinstance(v, np.floating):
        return None if np.isnan(v) else float(v)
    return v


def _rows(table: pd.DataFrame, columns: list[str], run: int) -> list[tuple]:
    return [(run, *map(_sql, row)) for row in table[columns].itertuples(index=False)]


def record_run(path: str | Path, results: pd.DataFrame, verdict: pd.DataFrame | None = None,
               *, suite: str = "", folder: str = "", label: str | None = None,
               meta: dict | None = None, when: str | None = None) -> int:
    """Append one run (results table, and its verdict table when checked) to the store at
    `path` in one transaction; returns the run's id.

    label: the run's verdict word (default: regressed / passed from `verdict`, else
    empty); meta: provenance(results) unless given; when: UTC ISO time (default: now)."""
    meta = meta or provenance(results)
    when = when or datetime.now(timezone.utc).isoformat(timespec="seconds")
    if label is None and verdict is not None:
        label = "regressed" if (verdict["verdict"] == "regressed").any() else "passed"
    cells = summary_table(results).merge(time_ratios(results), on=["method", "dataset"],
                                         how="left")
    trials = trial_table(results).join(results[["seconds", "ref_seconds"]])
    conn = connect(path)
    try:
        conn.execute("BEGIN IMMEDIATE")
        run = conn.execute(
            "INSERT INTO runs (time, commit_id, dirty, versions, machine, suite, folder, "
            "verdict) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
            (when, meta["commit"], _sql(meta["dirty"]), meta["versions"], meta["machine"],
             suite, folder, label or "")).lastrowid
        conn.executemany("INSERT INTO cells VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                         _rows(cells, ["method", "dataset", "metric", "trials", "ok", "failed",
                                       "skipped", "mean", "ci95_low", "ci95_high",
                                       TIME_RATIO], run))
        conn.executemany("INSERT INTO trials VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                         _rows(trials, ["method", "dataset", "trial", "seed", "status",
                                        "value", "seconds", "ref_seconds"], run))
        if verdict is not None:
            marks = ", ".join("?" * (len(VERDICT_COLUMNS) + 1))
            conn.executemany(f"INSERT INTO verdicts VALUES ({marks})",
                             _rows(verdict, list(VERDICT_COLUMNS), run))
        conn.execute("COMMIT")
    except BaseException:
        conn.execute("ROLLBACK")
        raise
    finally:
        conn.close()
    log.info("run %d recorded in %s", run, path)
    return run


@dataclass
class History:
    """The store's tables as DataFrames, runs in the order they were recorded."""

    runs: pd.DataFrame
    cells: pd.DataFrame
    trials: pd.DataFrame
    verdicts: pd.DataFrame
    #: The first bad commit per cell of a run, when bisected (reports.bisect).
    culprits: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(
        columns=["run", "method", "dataset", "metric", "commit_id", "subject"]))


def load(path: str | Path) -> History:
    """Read the whole store at `path` (InputError when absent or of another schema)."""
    conn = connect(path, create=False)
    try:
        tables = {name: pd.read_sql_query(f"SELECT * FROM {name} ORDER BY {order}", conn)
                  for name, order in (("runs", "id"), ("cells", "run"),
                                      ("trials", "run, method, dataset, trial"),
                                      ("verdicts", "run"))}
        if conn.execute("SELECT 1 FROM sqlite_master WHERE name = 'culprits'").fetchone():
            tables["culprits"] = pd.read_sql_query("SELECT * FROM culprits ORDER BY run", conn)
    finally:
        conn.close()
    return History(**tables)


def change_points(hist: History) -> pd.DataFrame:
    """Per cell, every run whose per-trial values differ from the run before that has the
    cell: method, dataset, run, commit, previous (run), changed (trials), difference (mean
    paired difference over the trials scored in both), relative (to the previous mean),
    note."""
    rows = []
    commits = dict(zip(hist.runs["id"], hist.runs["commit_id"]))
    for (method, dataset), cell in hist.trials.groupby(["method", "dataset"], sort=False):
        prev = None
        for run, now in cell.groupby("run", sort=True):
            if prev is not None:
                change = _change(prev[1], now)
                if change:
                    rows.append(dict(method=method, dataset=dataset, run=run,
                                     commit=commits.get(run, ""), previous=prev[0], **change))
            prev = (run, now)
    return pd.DataFrame(rows, columns=["method", "dataset", "run", "commit", "previous",
                                       "changed", "difference", "relative", "note"])


def movement(a: pd.DataFrame, b: pd.DataFrame) -> np.ndarray:
    """How far each trial of one cell moved from run a to run b (rows of the same trials
    and seeds, in the same order; columns status, value): inf for a change of status or of
    having a value, |b - a| where both are scored and differ beyond rounding, else 0."""
    status_a, status_b = a["status"].to_numpy(), b["status"].to_numpy()
    va, vb = a["value"].to_numpy(np.float64), b["value"].to_numpy(np.float64)
    scored = np.isin(status_a, SCORED) & np.isin(status_b, SCORED) & ~np.isnan(va + vb)
    step = np.abs(vb - va)
    out = np.where(scored & (step > ROUNDING * np.maximum(np.abs(va), np.abs(vb))), step, 0.0)
    out[(status_a != status_b) | (np.isnan(va) != np.isnan(vb))] = np.inf
    return out


def _change(a: pd.DataFrame, b: pd.DataFrame) -> dict | None:
    """How the trials of one cell moved from run a to run b; None if not at all."""
    keys = ["trial", "seed"]
    if not np.array_equal(a[keys].to_numpy(), b[keys].to_numpy()):
        return dict(changed=max(len(a), len(b)), difference=np.nan, relative=np.nan,
                    note="trials or seeds differ")
    changed = movement(a, b) > 0
    if not changed.any():
        return None
    status_a, status_b = a["status"].to_numpy(), b["status"].to_numpy()
    va, vb = a["value"].to_numpy(np.float64), b["value"].to_numpy(np.float64)
    scored = np.isin(status_a, SCORED) & np.isin(status_b, SCORED) & ~np.isnan(va + vb)
    d = (vb - va)[scored]
    diff = float(d.mean()) if len(d) else np.nan
    base = float(va[scored].mean()) if len(d) else np.nan
    flips = int((status_a != status_b).sum())
    return dict(changed=int(changed.sum()), difference=diff,
                relative=diff / base if base else np.nan,
                note=f"{flips} trials changed status" if flips else "")


def speed_spread(hist: History) -> pd.DataFrame:
    """Per method, over the checked runs: runs, the smallest and largest speed growth
    against the baseline (time ratio current / baseline) and how many runs judged it
    regressed; then one row `accuracy` counting the runs with a regressed cell: the
    false-alarm count when the code did not change."""
    v = hist.verdicts
    speed = v[v["metric"] == TIME_RATIO].assign(growth=lambda t: t["difference"] + 1)
    out = speed.groupby("method", sort=False).agg(
        runs=("run", "nunique"), min_growth=("growth", "min"),
        max_growth=("growth", "max"),
        regressed=("verdict", lambda s: int((s == "regressed").sum()))).reset_index()
    acc = v[v["metric"] != TIME_RATIO]
    bad = acc[acc["verdict"] == "regressed"]["run"].nunique()
    extra = pd.DataFrame([dict(method="accuracy (any cell)", runs=acc["run"].nunique(),
                               min_growth=np.nan, max_growth=np.nan, regressed=bad)])
    return pd.concat([out, extra], ignore_index=True) if len(acc) else out


def _svg(values: np.ndarray, labels: list[str], baseline: float, marks: set[int],
         title: str, width: int = 420, height: int = 170) -> str:
    """A line chart of values (n,) over runs 0..n-1 (NaN: no value, inf: failed) with the
    baseline dashed and the change points (indices in `marks`) in red."""
    left, right, top, bottom = 64, 12, 22, 56
    w, h = width - left - right, height - top - bottom
    finite = values[np.isfinite(values)]
    span = np.concatenate([finite, [baseline] if np.isfinite(baseline) else []])
    lo, hi = (float(span.min()), float(span.max())) if len(span) else (0.0, 1.0)
    pad = max((hi - lo) * 0.08, abs(hi) * 0.01) or 1.0  # rounding-level moves stay flat
    lo, hi = lo - pad, hi + pad
    n = len(values)
    x = (lambda i: left + (w * i / (n - 1) if n > 1 else w / 2))
    y = (lambda v: top + h * (hi - v) / (hi - lo))
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
           f'role="img"><title>{html.escape(title)}</title>',
           f'<text x="{left}" y="14" font-size="12">{html.escape(title)}</text>',
           f'<rect x="{left}" y="{top}" width="{w}" height="{h}" fill="none" stroke="#bbb"/>',
           f'<text x="{left - 4}" y="{top + 10}" font-size="10" text-anchor="end">{hi:.4g}</text>',
           f'<text x="{left - 4}" y="{top + h}" font-size="10" text-anchor="end">{lo:.4g}</text>']
    if np.isfinite(baseline):
        out.append(f'<line x1="{left}" x2="{left + w}" y1="{y(baseline):.1f}" '
                   f'y2="{y(baseline):.1f}" stroke="#2166ac" stroke-dasharray="5,3"/>'
                   f'<text x="{left + w - 2}" y="{y(baseline) - 3:.1f}" font-size="10" '
                   'fill="#2166ac" text-anchor="end">baseline</text>')
    for i in sorted(marks):
        out.append(f'<line x1="{x(i):.1f}" x2="{x(i):.1f}" y1="{top}" y2="{top + h}" '
                   'stroke="#d62728" stroke-dasharray="2,2"/>')
    pts = [f"{x(i):.1f},{y(v):.1f}" for i, v in enumerate(values) if np.isfinite(v)]
    if len(pts) > 1:
        out.append(f'<polyline points="{" ".join(pts)}" fill="none" stroke="#333"/>')
    for i, v in enumerate(values):
        if np.isfinite(v):
            colour = "#d62728" if i in marks else "#333"
            out.append(f'<circle cx="{x(i):.1f}" cy="{y(v):.1f}" r="3" fill="{colour}"/>')
        elif np.isinf(v):
            out.append(f'<text x="{x(i):.1f}" y="{top + 10}" font-size="10" fill="#d62728" '
                       'text-anchor="middle">failed</text>')
    step = max(1, int(np.ceil(n / 14)))
    for i in range(0, n, step):
        out.append(f'<text font-size="9" text-anchor="end" transform="translate('
                   f'{x(i):.1f},{top + h + 10}) rotate(-40)">{html.escape(labels[i])}</text>')
    return "".join(out) + "</svg>"


PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ font-family: sans-serif; margin: 2em; max-width: 80em; }}
table {{ border-collapse: collapse; margin: 0.5em 0 1.5em; font-size: 0.9em; }}
th, td {{ border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: right; }}
th {{ background: #f0f0f0; }}
td:first-child, th:first-child {{ text-align: left; }}
.cell {{ margin: 0 0 1em 0; }}
.runs td {{ white-space: nowrap; }}
.note {{ color: #555; }}
</style></head><body>
<h1>{title}</h1>
<p class="note">{about}</p>
<h2 id="change-points">Change points</h2>
<p class="note">Per cell, each run whose per-trial values differ from the cell's run before
(a status, or a value by more than a relative {rounding:g}); difference: mean paired change
of the error over the trials scored in both runs; relative: to the run before's mean.</p>
{changes}
<h2 id="culprits">Culprits</h2>
<p class="note">Per bisected run and cell, the first commit that moved its numbers
(python -m reports bisect RUN_FOLDER).</p>
{culprits}
<h2 id="speed">Speed against the baseline</h2>
<p class="note">Per method over the checked runs: the smallest and largest growth of its
time ratio against the baseline, and the runs that judged it regressed.</p>
{speed}
<h2 id="runs">Runs</h2>
{runs}
<h2 id="cells">Cells</h2>
<p class="note">Mean error (failures as inf) and time ratio (lower quartile of the trials'
seconds over that of the reference computation timed after each trial) per run; the
baseline dashed, change points in red.</p>
{cells}
</body></html>
"""


def _table(df: pd.DataFrame) -> str:
    return formatted(df).to_html(index=False, border=0, escape=True) if len(df) else \
        "<p>None.</p>"


def history_html(hist: History, baseline: Baseline | None = None,
                 title: str = "Benchmark history") -> str:
    """The page of a store: change points, speed spread, runs, and per cell the mean error
    and time ratio over the runs (commit and date on the axis)."""
    runs = hist.runs
    index = {run: i for i, run in enumerate(runs["id"])}
    labels = [f"{str(c or '?')[:7]}{'+' if d == 1 else ''} {str(t)[5:10]}"
              for c, d, t in zip(runs["commit_id"], runs["dirty"], runs["time"])]
    points = change_points(hist)
    base_err, base_time = {}, {}
    if baseline is not None:
        table = baseline.table
        for key, rows in table[table["metric"] != TIME_RATIO].groupby(["method", "dataset"]):
            base_err[key] = cell_mean(rows)
        speed = table[table["metric"] == TIME_RATIO]
        base_time = dict(zip(zip(speed["method"], speed["dataset"]), speed["value"]))
    sections = []
    for (method, dataset), cell in hist.cells.groupby(["method", "dataset"], sort=False):
        err, ratio = np.full(len(runs), np.nan), np.full(len(runs), np.nan)
        pos = cell["run"].map(index).to_numpy()
        err[pos] = cell["mean"].to_numpy(np.float64)
        ratio[pos] = cell[TIME_RATIO].to_numpy(np.float64)
        mine = points[(points["method"] == method) & (points["dataset"] == dataset)]
        marks = {index[r] for r in mine["run"]}
        key = (method, dataset)
        name = f"{method} on {dataset}"
        sections.append(
            f'<div class="cell" id="{anchor("cell", method, dataset)}"><h3>{html.escape(name)}</h3>'
            + _svg(err, labels, base_err.get(key, np.nan), marks,
                   f"mean {cell['metric'].iloc[0]}")
            + " " + _svg(ratio, labels, base_time.get(key, np.nan), marks, "time ratio")
            + "</div>")
    shown = points.assign(cell=[f'<a href="#{anchor("cell", m, d)}">{html.escape(m)} on '
                                f'{html.escape(d)}</a>' for m, d in
                                zip(points["method"], points["dataset"])])
    changes = (shown[["cell", "run", "commit", "previous", "changed", "difference",
                      "relative", "note"]])
    changes_html = (formatted(changes).to_html(index=False, border=0, escape=False)
                    if len(changes) else "<p>No change points.</p>")
    about = (f"{len(runs)} runs from {runs['time'].iloc[0] if len(runs) else '-'} to "
             f"{runs['time'].iloc[-1] if len(runs) else '-'}; commits marked + had "
             "uncommitted changes")
    compact = (lambda texts: [", ".join(f"{k} {v}" for k, v in json.loads(t or "{}").items())
                              for t in texts])
    shown_runs = runs.rename(columns={"commit_id": "commit"}).assign(
        versions=compact(runs["versions"]), machine=compact(runs["machine"]))
    return PAGE.format(title=html.escape(title), about=html.escape(about),
                       rounding=ROUNDING, changes=changes_html,
                       culprits=_table(hist.culprits),
                       speed=_table(speed_spread(hist)),
                       runs=_table(shown_runs).replace("<table", '<table class="runs"', 1),
                       cells="\n".join(sections))


def write_page(store: str | Path, out: str | Path | None = None,
               baseline: Baseline | None = None, hist: History | None = None) -> Path:
    """Write the history page of `store` (default: history.html beside it); `hist`: the
    store already loaded."""
    out = Path(out) if out is not None else Path(store).with_name(PAGE_FILE)
    out.write_text(history_html(load(store) if hist is None else hist, baseline),
                   encoding="utf-8")
    log.info("history page written to %s", out)
    return out

