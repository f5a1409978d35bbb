"""The real-data tables: Hopkins 155's median fit per category, and the recorded leaderboard.

- `hopkins_table`: one row per category (checkerboard, traffic, articulated, then all),
  the number of motion groups and, per method, the median fit_px over them (a failed
  group counts as infinite; NaN for a method that skipped every group).
- `leaderboard`: one row per (dataset, method), COLMAP first as the reference:
  shape_rms_mirror where the dataset has 3-D truth, truth_px where it has image truth,
  fit_px everywhere, the points scored, and the dataset's main score (the first of those
  three it has) as a multiple of COLMAP's; `at_a_glance` shows that main score alone,
  one row per dataset.

Both are numbers (NaN where a score does not apply or the method skipped; inf for a
failure); `markdown` prints them with 4 significant digits, '-' for NaN.
"""
from __future__ import annotations

import json

import numpy as np
import pandas as pd

from bench.kernel import CATEGORIES
from reports import stats
from reports.plots import base_name, params_frame
from reports.results import SCORED, errors, metric_for
from reports.tables import number

REFERENCE = "colmap"
SCORES = ("shape_rms_mirror", "truth_px", "fit_px")


def _median(rows: pd.DataFrame, metric: str) -> float:
    """Median of `metric` over the non-skipped rows (failed = inf), NaN when there are none."""
    return stats.quantile(errors(rows, metric), 0.5)


def hopkins_table(df: pd.DataFrame) -> pd.DataFrame:
    """Median fit_px per category and method (columns in order of first appearance); a
    row's category is the one its run_params carry (rows without one count in "all")."""
    p = params_frame(df)
    df = df.assign(category=df["run_params"].map(_category),
                   group=p["dataset.sequence"].astype(str) + "/" + p["dataset.body"].astype(str))
    methods = list(dict.fromkeys(df["method"]))
    rows = []
    for name in CATEGORIES + ("all",):
        sel = df if name == "all" else df[df["category"] == name]
        row = {"category": name, "groups": sel["group"].nunique()}
        for m in methods:
            row[m] = _median(sel[sel["method"] == m], "fit_px")
        rows.append(row)
    return pd.DataFrame(rows)


def _category(text) -> str | None:
    """The category in a row's run_params (JSON text), None without one."""
    return json.loads(text).get("category") if isinstance(text, str) and text else None


def leaderboard(df: pd.DataFrame) -> pd.DataFrame:
    """One row per dataset and method, COLMAP first; see the module docstring."""
    rows = []
    for dataset, drows in df.groupby("dataset", sort=False):
        ok = drows[drows["status"].isin(SCORED)]
        present = [s for s in SCORES if ok[s].notna().any()]
        main = metric_for(drows)
        methods = sorted(dict.fromkeys(drows["method"]),
                         key=lambda m: base_name(m) != REFERENCE)  # stable: COLMAP first
        ref = None
        for m in methods:
            cell = drows[drows["method"] == m]
            status = ",".join(sorted(set(cell["status"])))
            row = {"dataset": dataset, "method": m, "status": status}
            for s in SCORES:
                row[s] = _median(cell, s) if s in present else np.nan
            done = cell[cell["status"].isin(SCORED)]
            row["points"] = done["points"].median() if len(done) else np.nan
            value = row[main]
            if base_name(m) == REFERENCE:
                ref = value
            row[f"/ {REFERENCE}"] = value / ref if ref is not None and 0 < ref < np.inf else np.nan
            rows.append(row)
    return pd.DataFrame(rows)


def at_a_glance(board: pd.DataFrame) -> pd.DataFrame:
    """The leaderboard in one row per dataset: its main score (the first of SCORES it has)
    per method, methods as columns (COLMAP first)."""
    rows = []
    for dataset, drows in board.groupby("dataset", sort=False):
        main = next((s for s in SCORES if drows[s].notna().any()), "fit_px")
        rows.append({"dataset": dataset, "score": main,
                     **dict(zip(drows["method"], drows[main]))})
    return pd.DataFrame(rows)


TABLES = {"hopkins155": hopkins_table, "recorded": leaderboard}


def markdown(table: pd.DataFrame) -> str:
    """The table as Markdown, numbers to 4 significant digits ('-' for NaN)."""
    shown = table.apply(lambda col: col.map(lambda v: "-" if pd.isna(v) else number(v))
                        if col.dtype.kind == "f" else col)
    return shown.to_markdown(index=False, disable_numparse=True) + "\n"
