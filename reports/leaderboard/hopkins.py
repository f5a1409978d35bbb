"""The real-data table of Hopkins 155: the median fit per category (the recorded
sequences' leaderboard is reports.leaderboard.board).

- `hopkins_table`: one row per category (checkerboard, traffic, articulated, then all),
  the number of motion groups and, per method, the median fit_px over them (a failed
  group counts as infinite; NaN for a method that skipped every group).

It holds numbers (NaN where a score does not apply or the method skipped; inf for a
failure); `markdown` prints them with 4 significant digits, '-' for NaN.
"""
from __future__ import annotations

import json

import pandas as pd

from bench.kernel import CATEGORIES
from reports import stats
from reports.pages.plots import params_frame
from reports.results import errors
from reports.tables import number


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


TABLES = {"hopkins155": hopkins_table}


def markdown(table: pd.DataFrame) -> str:
    """The table as Markdown, numbers to 4 significant digits ('-' for NaN)."""
    shown = table.apply(lambda col: col.map(lambda v: "-" if pd.isna(v) else number(v))
                        if col.dtype.kind == "f" else col)
    return shown.to_markdown(index=False, disable_numparse=True) + "\n"
