"""The history of benchmark runs: an SQLite store outside the run folders, and its page.

Each recorded run is one row of `runs` (time, commit, dirty flag, package versions,
machine, suite, folder, verdict) with its per-cell summaries (`cells`: the summary
statistics, the timed trials and the time ratio), its per-trial values (`trials`: the
cell's error metric, seconds, ref_seconds), for a checked run its verdict rows
(`verdicts`: the columns of regression.csv) and, once a bisection found them, the commits
that moved its cells (`culprits`). A run is appended in one transaction (BEGIN IMMEDIATE,
with a busy timeout), so concurrent writers wait for each other and a reader never sees
half a run. A store of schema 1 is brought to SCHEMA in place; another is refused.

Series: the runs of one suite on one machine (ad-hoc `record=true` runs of single cells
are their own series, AD_HOC). Change points, per series: per cell, every run whose
per-trial values differ from the cell's run before (a status, or a value by more than
rounding), with the commit range between the two runs; per method, every run whose time
ratio stepped beyond its speed threshold against the median of the previous K runs.
"""
from __future__ import annotations

import html
import json
import logging
import platform
import sqlite3
from dataclasses import dataclass, field
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

import numpy as np
import pandas as pd

from bench.kernel import git_output, machine
from bench.types import InputError
from reports.nightly import regression
from reports.nightly.regression import (ALL_DATASETS, MIN_TIMED, TIME_RATIO, VERDICT_COLUMNS,
                                         Baseline, SpeedReference, anchor, cell_mean,
                                         time_ratios, trial_table)
from reports.results import SCORED
from reports.tables import formatted, summary_table
from reports.verdicts import (ROUNDING, TRIAL_KEY, any_regressed, equal_to_rounding, failed,
                              pair_trials)

log = logging.getLogger(__name__)

SCHEMA = 2
PAGE_FILE = "history.html"
BUSY_SECONDS = 60.0
PACKAGES = ("affine-bench", "numpy", "scipy", "pandas", "pycolmap", "hydra-core")
#: The series of runs recorded outside a suite (record=true on one cell).
AD_HOC = "ad hoc"
#: Speed is judged against the median of this many previous runs of the series.
K = 5

_TABLES = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE runs (id INTEGER PRIMARY KEY AUTOINCREMENT, time TEXT NOT NULL,
    commit_id TEXT, dirty INTEGER, versions TEXT, machine TEXT, suite TEXT, folder TEXT,
    verdict TEXT);
CREATE TABLE cells (run INTEGER NOT NULL REFERENCES runs(id), method TEXT, dataset TEXT,
    metric TEXT, trials INTEGER, ok INTEGER, failed INTEGER, skipped INTEGER, mean REAL,
    ci_low REAL, ci_high REAL, time_ratio REAL, timed INTEGER,
    PRIMARY KEY (run, method, dataset));
CREATE TABLE trials (run INTEGER NOT NULL REFERENCES runs(id), method TEXT, dataset TEXT,
    trial INTEGER, seed INTEGER, status TEXT, value REAL, seconds REAL, ref_seconds REAL);
CREATE INDEX trials_by_run ON trials (run);
CREATE TABLE verdicts (run INTEGER NOT NULL REFERENCES runs(id), method TEXT,
    dataset TEXT, metric TEXT, verdict TEXT, baseline REAL, current REAL, difference REAL,
    ci_low REAL, ci_high REAL, threshold REAL, pairs INTEGER, new_failures INTEGER,
    fixed_failures INTEGER, mde REAL, note TEXT);
CREATE TABLE culprits (run INTEGER NOT NULL REFERENCES runs(id), method TEXT, dataset TEXT,
    metric TEXT, commit_id TEXT, subject TEXT);
"""
# Schema 1 to 2: the timed trials of a cell, the verdict's mde and note, the culprits.
_UPGRADE = """
ALTER TABLE cells ADD COLUMN timed INTEGER;
ALTER TABLE verdicts ADD COLUMN mde REAL;
ALTER TABLE verdicts ADD COLUMN note TEXT;
CREATE TABLE IF NOT EXISTS culprits (run INTEGER NOT NULL REFERENCES runs(id),
    method TEXT, dataset TEXT, metric TEXT, commit_id TEXT, subject TEXT);
UPDATE meta SET value = '2' WHERE key = 'schema'
"""


def same_machine(a: str | None, b: str | None) -> bool:
    """Two machine records (JSON, as provenance writes them) name the same machine."""
    try:
        return json.loads(a or "null") == json.loads(b or "null") and a is not None
    except json.JSONDecodeError:
        return False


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
            "machine": json.dumps(machine(), sort_keys=True)}


def _script(conn: sqlite3.Connection, script: str) -> None:
    for statement in script.strip().split(";"):
        if statement.strip():
            conn.execute(statement)


def connect(path: str | Path, create: bool = True) -> sqlite3.Connection:
    """The store at `path` (made when `create` and absent), its schema checked (and a
    store of schema 1 upgraded in place)."""
    path = Path(path)
    if not path.exists() and not create:
        raise InputError(f"{path}: no history store there; record runs with `python -m "
                         "bench suite=nightly` (or record=true), or give --history FILE")
    path.parent.mkdir(parents=True, exist_ok=True)
    has_meta = "SELECT 1 FROM sqlite_master WHERE name = 'meta'"
    schema = "SELECT value FROM meta WHERE key = 'schema'"
    try:
        conn = sqlite3.connect(path, timeout=BUSY_SECONDS, isolation_level=None)
        if create and not conn.execute(has_meta).fetchone():
            conn.execute("BEGIN IMMEDIATE")  # two first writers must not both make the tables
            if not conn.execute(has_meta).fetchone():
                _script(conn, _TABLES)
                conn.execute("INSERT INTO meta VALUES ('schema', ?)", (str(SCHEMA),))
            conn.execute("COMMIT")
        (found,) = conn.execute(schema).fetchone()
        if found == "1":
            conn.execute("BEGIN IMMEDIATE")
            if conn.execute(schema).fetchone()[0] == "1":  # not upgraded by another writer
                _script(conn, _UPGRADE)
            conn.execute("COMMIT")
            found = str(SCHEMA)
    except sqlite3.DatabaseError as exc:
        raise InputError(f"{path}: not a history store of this harness ({exc})") from None
    if found != str(SCHEMA):
        conn.close()
        raise InputError(f"{path}: history schema {found}; this version reads schema "
                         f"{SCHEMA} (and upgrades 1) only: use another --history file")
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


def _insert(conn: sqlite3.Connection, name: str, table: pd.DataFrame, run: int,
            columns: dict | None = None) -> None:
    """Rows of `table` into store table `name` for run `run`: the store's columns that the
    table has (`columns` renames the table's to the store's)."""
    have = [r[1] for r in conn.execute(f"PRAGMA table_info({name})")][1:]
    table = table.rename(columns=columns or {})
    cols = [c for c in have if c in table.columns]
    rows = [(run, *map(_sql, row)) for row in table[cols].itertuples(index=False)]
    conn.executemany(f"INSERT INTO {name} (run, {', '.join(cols)}) VALUES "
                     f"({', '.join('?' * (len(cols) + 1))})", rows)


def record_run(path: str | Path, results: pd.DataFrame, verdict: pd.DataFrame | None = None,
               *, suite: str = "", folder: str = "", label: str | None = None,
               meta: dict | None = None, when: str | None = None) -> int:
    """Append one run (results table, and its verdict table when checked) to the store at
    `path` in one transaction; returns the run's id.

    suite: the suite's name ("" for an ad-hoc run); label: the run's verdict word
    (default: regressed / failed / passed from `verdict`, else empty); meta:
    provenance(results) unless given; when: UTC ISO time (default: now)."""
    meta = meta or provenance(results)
    when = when or datetime.now(timezone.utc).isoformat(timespec="seconds")
    if label is None and verdict is not None:
        label = ("regressed" if any_regressed(verdict) else "failed" if failed(verdict)
                 else "passed")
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
        _insert(conn, "cells", cells, run, {"ci95_low": "ci_low", "ci95_high": "ci_high"})
        _insert(conn, "trials", trials, run)
        if verdict is not None:
            _insert(conn, "verdicts", verdict, run)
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
    """The store's tables as DataFrames, runs in the order they were recorded; runs has
    a `series` column (the suite's name, or AD_HOC)."""

    runs: pd.DataFrame
    cells: pd.DataFrame
    trials: pd.DataFrame
    verdicts: pd.DataFrame
    #: The first bad commit per cell of a run, when bisected (reports.nightly.bisect).
    culprits: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(
        columns=["run", "method", "dataset", "metric", "commit_id", "subject"]))

    def series_runs(self, series: str, machine_record: str | None) -> pd.DataFrame:
        """The runs of one series on one machine, in order."""
        runs = self.runs
        mine = [same_machine(m, machine_record) for m in runs["machine"]]
        return runs[(runs["series"] == series) & np.array(mine, dtype=bool)]


def series_name(suite: str | None) -> str:
    return suite or AD_HOC


def load(path: str | Path) -> History:
    """Read the whole store at `path` (InputError when absent or of another schema)."""
    conn = connect(path, create=False)
    try:
        tables = {name: pd.read_sql_query(f"SELECT * FROM {name} ORDER BY {order}", conn)
                  for name, order in (("runs", "id"), ("cells", "run"),
                                      ("trials", "run, method, dataset, trial"),
                                      ("verdicts", "run"), ("culprits", "run"))}
    finally:
        conn.close()
    runs = tables["runs"]
    tables["runs"] = runs.assign(series=[series_name(s) for s in runs["suite"].fillna("")])
    cells = tables["cells"]
    tables["cells"] = cells.assign(timed=cells["timed"].fillna(cells["ok"]))
    return History(**tables)


def reference_ratios(cells: pd.DataFrame, runs: list[int]) -> pd.DataFrame:
    """Per cell (method, dataset): `value`, the median time ratio over `runs`."""
    mine = cells[cells["run"].isin(runs) & cells[TIME_RATIO].notna()]
    return mine.groupby(["method", "dataset"], sort=False)[TIME_RATIO].median().rename(
        "value").reset_index()


def _describe(runs: pd.DataFrame, series: str) -> str:
    first, last = runs.iloc[0], runs.iloc[-1]
    if len(runs) == 1:
        return (f"the one earlier run of {series} on this machine in the history store "
                f"(run {first['id']}, {str(first['time'])[:10]})")
    return (f"the median of the last {len(runs)} runs of {series} on this machine in the "
            f"history store (runs {first['id']}-{last['id']}, {str(first['time'])[:10]} to "
            f"{str(last['time'])[:10]})")


def speed_reference(store: str | Path, suite: str, machine_record: str,
                    k: int = K) -> SpeedReference:
    """What a new run of `suite` on this machine is judged against for speed: per cell the
    median time ratio of the last `k` runs of the same series and machine in the store;
    ratios None (speed not judged) when the store holds none yet."""
    series = series_name(suite)
    hist = load(store) if Path(store).exists() else None
    runs = pd.DataFrame() if hist is None else hist.series_runs(series, machine_record)
    if runs.empty:
        return SpeedReference(None, f"nothing: the baseline was made on another machine and "
                                    f"the history store ({store}) holds no run of {series} "
                                    "on this one yet; this run is recorded, and the next "
                                    "one is judged against it")
    last = runs.tail(k)
    return SpeedReference(reference_ratios(hist.cells, list(last["id"])),
                          _describe(last, series))


CHANGE_COLUMNS = ["method", "dataset", "metric", "series", "run", "previous", "since",
                  "commit", "changed", "difference", "relative", "culprit", "note"]


def change_points(hist: History, k: int = K) -> pd.DataFrame:
    """Per series and machine: per cell, every run whose per-trial values differ from the
    run before that has the cell; per method, every run whose time ratio stepped beyond
    its threshold against the median of the previous `k` runs (dataset ALL_DATASETS,
    metric time_ratio). Columns CHANGE_COLUMNS: since..commit is the commit range between
    the previous run and this one; changed (trials), difference (mean paired difference
    over the trials scored in both; for speed the growth - 1), relative (to the previous
    mean), culprit (from the culprits table), note."""
    rows = []
    runs = hist.runs.set_index("id")
    groups = hist.runs.groupby(["series", "machine"], sort=False, dropna=False)["id"]
    for (series, _), ids in groups:
        ids = list(ids)
        trials = hist.trials[hist.trials["run"].isin(ids)]
        for (method, dataset), cell in trials.groupby(["method", "dataset"], sort=False):
            for run, previous, change in _cell_changes(cell):
                rows.append(dict(method=method, dataset=dataset, metric=_metric(
                    hist, run, method, dataset), series=series, run=run,
                    previous=previous, **change))
        rows += _speed_steps(hist, ids, series, k)
    table = pd.DataFrame(rows, columns=[c for c in CHANGE_COLUMNS if c not in (
        "since", "commit", "culprit")] if rows else CHANGE_COLUMNS)
    if not rows:
        return table
    commits = runs["commit_id"].fillna("")
    dirty = runs["dirty"].fillna(0).astype(int)
    table = table.assign(
        since=table["previous"].map(commits),
        commit=table["run"].map(commits) + table["run"].map(dirty).map({1: "+", 0: ""}),
        culprit=[_culprit(hist.culprits, r.run, r.method, r.dataset, r.metric)
                 for r in table.itertuples()])
    return table[CHANGE_COLUMNS].sort_values(["series", "run"], kind="stable").reset_index(
        drop=True)


def _metric(hist: History, run: int, method: str, dataset: str) -> str:
    cells = hist.cells
    row = cells[(cells["run"] == run) & (cells["method"] == method)
                & (cells["dataset"] == dataset)]
    return str(row["metric"].iloc[0]) if len(row) else ""


def _culprit(culprits: pd.DataFrame, run: int, method: str, dataset: str, metric: str) -> str:
    found = culprits[(culprits["run"] == run) & (culprits["method"] == method)
                     & (culprits["dataset"] == dataset) & (culprits["metric"] == metric)]
    if found.empty:
        return ""
    first = found.iloc[-1]
    return f"{first['commit_id']} {first['subject'] or ''}".strip()


def _speed_steps(hist: History, ids: list[int], series: str, k: int) -> list[dict]:
    """The speed change points of one series: per method, each run whose time ratio
    stepped against the median of the (up to `k`) runs before it since the method's last
    step, so that a lasting step is one change point (see change_points). The verdict is
    regression.speed_step's, on arrays of the method's ratios (runs x datasets): the page
    is rebuilt after every nightly from the whole history."""
    rows = []
    cells = hist.cells[hist.cells["run"].isin(ids)]
    v = hist.verdicts
    limits = v[v["metric"] == TIME_RATIO].set_index(["run", "method"])["threshold"]
    for method, mine in cells.groupby("method", sort=False):
        ratio, timed = (mine.pivot_table(index="run", columns="dataset", values=c,
                                         aggfunc="median", dropna=False)
                        for c in (TIME_RATIO, "timed"))
        runs = [r for r in ids if r in ratio.index]
        ratio = ratio.loc[runs].to_numpy(np.float64)
        timed = timed.loc[runs].to_numpy(np.float64)
        start = 0
        for i, run in enumerate(runs[1:], 1):
            before = ratio[max(start, i - k):i]
            judged = ~np.isnan(before).all(axis=0)  # a reference ratio: some run has one
            ref = np.full(before.shape[1], np.nan)
            ref[judged] = np.nanmedian(before[:, judged], axis=0)
            with np.errstate(divide="ignore", invalid="ignore"):
                growth = np.log(ratio[i] / ref)
            ok = (timed[i] >= MIN_TIMED) & np.isfinite(growth)
            if not ok.any():
                continue
            limit = limits.get((run, method), np.nan)
            speed = (limit, limit) if pd.notna(limit) else (regression.SPEED,
                                                             regression.SPEED_LONG)
            verdict, factor, _, _ = regression.speed_step(growth[ok], ref[ok], *speed)
            if verdict in ("regressed", "improved"):
                start = i
                rows.append(dict(method=method, dataset=ALL_DATASETS, metric=TIME_RATIO,
                                 series=series, run=run, previous=runs[i - 1],
                                 changed=int(ok.sum()), difference=factor - 1,
                                 relative=factor - 1,
                                 note=f"time ratio x{factor:.3g} of the median "
                                      f"of the {len(before)} runs before"))
    return rows


def movement(a: pd.DataFrame, b: pd.DataFrame) -> np.ndarray:
    """How far each trial of one cell moved from run a to run b (rows of the same trials
    and seeds, in the same order; columns status, value): inf for a change of status or of
    having a value, |b - a| where both are scored and differ beyond rounding, else 0."""
    return _moved(*_arrays(a), *_arrays(b))


def _arrays(rows: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    return rows["status"].to_numpy(), rows["value"].to_numpy(np.float64)


def _moved(status_a, va, status_b, vb) -> np.ndarray:
    """movement on arrays of statuses and values (any shape, a and b alike)."""
    scored = np.isin(status_a, SCORED) & np.isin(status_b, SCORED) & ~np.isnan(va + vb)
    out = np.where(scored & ~equal_to_rounding(va, vb), np.abs(vb - va), 0.0)
    out[(status_a != status_b) | (np.isnan(va) != np.isnan(vb))] = np.inf
    return out


def _cell_changes(cell: pd.DataFrame) -> list[tuple[int, int, dict]]:
    """(run, the run before it, how its trials moved: _change) for every run of one cell's
    trials (rows of several runs) that differs from the run before. Two runs with the same
    trials in the same order (the runs of a suite) are compared on arrays, without pairing
    the tables: the page is rebuilt after every nightly from the whole history."""
    cell = cell.sort_values("run", kind="stable")
    runs, first, counts = np.unique(cell["run"].to_numpy(), return_index=True,
                                    return_counts=True)
    keys = [cell[k].to_numpy() for k in TRIAL_KEY]
    status, value = _arrays(cell)
    out = []
    for i in range(1, len(runs)):
        a = slice(first[i - 1], first[i - 1] + counts[i - 1])
        b = slice(first[i], first[i] + counts[i])
        if counts[i] == counts[i - 1] and all((k[a] == k[b]).all() for k in keys):
            moved = _moved(status[a], value[a], status[b], value[b]) > 0
            change = (_summary(status[a], value[a], status[b], value[b], moved)
                      if moved.any() else None)
        else:
            change = _change(cell.iloc[a], cell.iloc[b])
        if change:
            out.append((int(runs[i]), int(runs[i - 1]), change))
    return out


def _change(a: pd.DataFrame, b: pd.DataFrame) -> dict | None:
    """How the trials of one cell moved from run a to run b; None if not at all."""
    p = pair_trials(a, b)
    if len(p) != len(a) or len(p) != len(b):
        return dict(changed=max(len(a), len(b)), difference=np.nan, relative=np.nan,
                    note="trials or seeds differ")
    a, b = (p[[f"status_{s}", f"value_{s}"]].set_axis(["status", "value"], axis=1)
            for s in "ab")
    changed = movement(a, b) > 0
    return _summary(*_arrays(a), *_arrays(b), changed) if changed.any() else None


def _summary(status_a, va, status_b, vb, changed) -> dict:
    """_change's answer for one pair of runs' trials (arrays) of which `changed` moved."""
    scored = np.isin(status_a, SCORED) & np.isin(status_b, SCORED) & ~np.isnan(va + vb)
    d = (vb - va)[scored]
    diff = float(d.mean()) if len(d) else np.nan
    base = float(va[scored].mean()) if len(d) else np.nan
    flips = int((status_a != status_b).sum())
    return dict(changed=int(changed.sum()), difference=diff,
                relative=diff / base if base else np.nan,
                note=f"{flips} trials changed status" if flips else "")


def holdings(hist: History) -> str:
    """What the store holds, in a sentence: runs per series, checked runs, cells, trials."""
    if hist.runs.empty:
        return "The store holds no run yet."
    per = hist.runs["series"].value_counts(sort=False)
    checked = hist.verdicts["run"].nunique()
    runs = len(hist.runs)
    return (f"The store holds {runs} run{'s' * (runs != 1)} ("
            + ", ".join(f"{n} of {s}" for s, n in per.items())
            + f"; {checked} checked against a baseline), {len(hist.cells)} cell results and "
            f"{len(hist.trials)} trials, from {hist.runs['time'].iloc[0]} to "
            f"{hist.runs['time'].iloc[-1]}.")


def speed_spread(hist: History) -> pd.DataFrame:
    """Per method, over the checked runs that judged its speed: runs, the smallest and
    largest speed growth against the reference (time ratio current / reference: the
    baseline's, or the recent runs') and how many runs judged it regressed; then one row
    `accuracy` counting the runs with a regressed cell: the false-alarm count when the code
    did not change."""
    v = hist.verdicts
    speed = v[(v["metric"] == TIME_RATIO) & v["difference"].notna()].assign(
        growth=lambda t: t["difference"] + 1)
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
<p class="note">Per series (the runs of one suite on one machine; ad-hoc runs are their
own), per cell: each run whose per-trial values differ from the cell's run before (a
status, or a value by more than a relative {rounding:g}); difference: mean paired change
of the error over the trials scored in both runs; relative: to the run before's mean. Per
method (dataset *, time_ratio): each run whose time ratio stepped beyond the speed
threshold against the median of the {k} runs before. commits: the range between the run
before and this one (+: uncommitted changes); culprit: the commit a bisection named.</p>
{changes}
<h2 id="culprits">Culprits</h2>
<p class="note">Per bisected run and cell, the first commit that moved its numbers
(python -m reports bisect RUN_FOLDER).</p>
{culprits}
<h2 id="speed">Speed against its reference</h2>
<p class="note">Per method over the checked runs that judged its speed: the smallest and
largest growth of its time ratio against the reference (the baseline's on its own machine,
else the recent runs'), and the runs that judged it regressed.</p>
{speed}
<h2 id="runs">Runs</h2>
{runs}
<h2 id="cells">Cells</h2>
<p class="note">Per series, the mean error (failures as inf; in the cell's metric:
shape_rms_mirror in the object's RMS radii, truth_px and fit_px in pixels) and time ratio (lower
quartile of the trials' seconds over that of the reference computation timed after each
trial) per run; the baseline dashed, change points in red.</p>
{cells}
</body></html>
"""


def _table(df: pd.DataFrame) -> str:
    return formatted(df).to_html(index=False, border=0, escape=True) if len(df) else \
        "<p>None.</p>"


def _compact(texts) -> list[str]:
    return [", ".join(f"{k} {v}" for k, v in json.loads(t or "{}").items()) for t in texts]


def _baseline_values(baseline: Baseline | None) -> tuple[dict, dict]:
    """Per cell, the baseline's mean error and time ratio."""
    if baseline is None:
        return {}, {}
    table = baseline.table
    err = {key: cell_mean(rows) for key, rows in
           table[table["metric"] != TIME_RATIO].groupby(["method", "dataset"])}
    speed = table[table["metric"] == TIME_RATIO]
    return err, dict(zip(zip(speed["method"], speed["dataset"]), speed["value"]))


def _series_section(hist: History, runs: pd.DataFrame, points: pd.DataFrame,
                    base_err: dict, base_time: dict, heading: str, key: str) -> str:
    """The charts of one series: per cell, its mean error and time ratio over the runs."""
    index = {run: i for i, run in enumerate(runs["id"])}
    labels = [f"{str(c or '?')[:7]}{'+' if d == 1 else ''} {str(t)[5:10]}"
              for c, d, t in zip(runs["commit_id"], runs["dirty"], runs["time"])]
    points = points[points["run"].isin(index)]
    cells = hist.cells[hist.cells["run"].isin(index)]
    out = [f"<h3>{html.escape(heading)}</h3>"]
    for (method, dataset), cell in cells.groupby(["method", "dataset"], sort=False):
        err, ratio = np.full(len(runs), np.nan), np.full(len(runs), np.nan)
        pos = cell["run"].map(index).to_numpy()
        err[pos] = cell["mean"].to_numpy(np.float64)
        ratio[pos] = cell[TIME_RATIO].to_numpy(np.float64)
        mine = points[(points["method"] == method) & (points["dataset"] == dataset)]
        steps = points[(points["method"] == method) & (points["dataset"] == ALL_DATASETS)]
        pair = (method, dataset)
        out.append(
            f'<div class="cell" id="{anchor("cell", key, method, dataset)}"><h4>'
            f'{html.escape(f"{method} on {dataset}")}</h4>'
            + _svg(err, labels, base_err.get(pair, np.nan), {index[r] for r in mine["run"]},
                   f"mean {cell['metric'].iloc[0]}")
            + " " + _svg(ratio, labels, base_time.get(pair, np.nan),
                         {index[r] for r in steps["run"]}, "time ratio")
            + "</div>")
    return "\n".join(out)


def history_html(hist: History, baseline: Baseline | None = None,
                 title: str = "Benchmark history") -> str:
    """The page of a store: change points, speed spread, runs, and per series and cell
    the mean error and time ratio over the runs (commit and date on the axis)."""
    runs = hist.runs
    points = change_points(hist)
    base_err, base_time = _baseline_values(baseline)
    sections, key_of = [], {}  # key_of: run -> the anchor key of its series section
    for n, ((series, machine_record), group) in enumerate(runs.groupby(
            ["series", "machine"], sort=False, dropna=False)):
        key = series if series not in key_of.values() else f"{series}-{n}"
        key_of.update(dict.fromkeys(group["id"], key))
        heading = f"{series} on {', '.join(_compact([machine_record]))}"
        sections.append(_series_section(hist, group, points[points["series"] == series],
                                        base_err, base_time, heading, key))
    shown = points.assign(
        cell=[f'<a href="#{anchor("cell", key_of[r], m, d)}">{html.escape(m)} on '
              f'{html.escape(d)}</a>' for r, m, d in
              zip(points["run"], points["method"], points["dataset"])],
        commits=[html.escape(f"{str(a)[:12]}..{str(b)[:12]}") for a, b in
                 zip(points["since"], points["commit"])],
        culprit=[html.escape(str(c)) for c in points["culprit"]])
    changes = shown[["cell", "metric", "series", "run", "previous", "commits", "changed",
                     "difference", "relative", "culprit", "note"]]
    changes_html = (formatted(changes).to_html(index=False, border=0, escape=False)
                    if len(changes) else "<p>No change points.</p>")
    about = (f"{holdings(hist)} Commits marked + had uncommitted changes.")
    shown_runs = runs.rename(columns={"commit_id": "commit"}).assign(
        versions=_compact(runs["versions"]), machine=_compact(runs["machine"]))
    return PAGE.format(title=html.escape(title), about=html.escape(about),
                       rounding=ROUNDING, k=K, changes=changes_html,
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
