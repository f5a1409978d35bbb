"""Summary tables of a results table, and their Markdown, CSV, LaTeX and HTML forms.

All formatting goes through pandas (to_markdown via tabulate, to_csv, to_latex,
to_html); numbers are shown with 4 significant digits, failures as 'inf'.
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pandas as pd

from reports import stats
from reports.results import SCORED, metric_for

log = logging.getLogger(__name__)

SUMMARY_COLUMNS = ("dataset", "method", "metric", "trials", "ok", "failed", "skipped",
                   "mean", "median", "p90", "ci95_low", "ci95_high", "mirror_ok",
                   "iterations", "seconds")
COUNTS = ("trials", "ok", "failed", "skipped")
#: The error metrics a summary may use (results.metric_for).
METRICS = ("shape_rms_mirror", "truth_px", "fit_px")
NOTE = ("ok: scored trials (partial ones included); failed trials count as infinite error "
        "(inf); skipped trials are counted but not in the statistics; ci95: bootstrap 95% "
        "interval of the mean")


def summary_table(df: pd.DataFrame, resamples: int = stats.RESAMPLES,
                  seed: int = stats.SEED) -> pd.DataFrame:
    """One row per (dataset, method), in order of first appearance.

    df: a results table as load_results returns it. The error metric is chosen per
    dataset (results.metric_for); `ok` counts the scored trials (ok and partial),
    mirror_ok is the share of them with mirror_ok, iterations their mean, seconds their
    median.
    """
    # plain arrays and row numbers per cell: a pandas selection per cell costs a
    # millisecond, which a suite of a thousand cells pays many times over
    status = df["status"].to_numpy()
    scored, failed = np.isin(status, SCORED), status == "failed"
    skipped = status == "skipped"
    column = {c: df[c].to_numpy(dtype=np.float64, na_value=np.nan)
              for c in ("mirror_ok", "iterations", "seconds", *METRICS) if c in df.columns}
    cells: dict = {}
    for i, (dataset, method) in enumerate(zip(df["dataset"], df["method"])):
        cells.setdefault(dataset, {}).setdefault(method, []).append(i)
    rows = []
    for dataset, methods in cells.items():
        metric = metric_for(df.iloc[[i for at in methods.values() for i in at]])
        for method, at in methods.items():
            at = np.asarray(at)
            ok = at[scored[at]]
            values = column[metric][ok]
            errors = np.concatenate([values[~np.isnan(values)],
                                     np.full(int(failed[at].sum()), np.inf)])
            rows.append({
                "dataset": dataset, "method": method, "metric": metric,
                "trials": len(at), "ok": len(ok), "failed": int(failed[at].sum()),
                "skipped": int(skipped[at].sum()),
                **stats.describe(errors, resamples, seed),
                "mirror_ok": _mean(column["mirror_ok"][ok]),
                "iterations": _mean(column["iterations"][ok]),
                "seconds": _median(column["seconds"][ok]),
            })
    return pd.DataFrame(rows, columns=list(SUMMARY_COLUMNS))


def _mean(x: np.ndarray) -> float:
    """pandas' Series.mean: NaN left out (summed as 0, as pandas does), NaN when none left."""
    count = int((~np.isnan(x)).sum())
    return float(np.where(np.isnan(x), 0.0, x).sum() / count) if count else np.nan


def _median(x: np.ndarray) -> float:
    """pandas' Series.median: NaN left out, NaN when none left."""
    x = x[~np.isnan(x)]
    return float(np.median(x)) if x.size else np.nan


def number(value: float) -> str:
    """4 significant digits; 'inf' as such; empty for NaN."""
    if pd.isna(value):
        return ""
    return f"{value:.4g}"


def formatted(table: pd.DataFrame) -> pd.DataFrame:
    """The table with every number as display text."""
    out = table.copy()
    for col in out.columns:
        if col in COUNTS:
            out[col] = out[col].map(lambda v: "" if pd.isna(v) else str(int(v)))
        elif pd.api.types.is_numeric_dtype(out[col]):
            out[col] = out[col].map(number)
    return out


def markdown_table(table: pd.DataFrame) -> str:
    """A GitHub Markdown table of display text, text left and numbers right aligned."""
    text = formatted(table)
    align = ["right" if pd.api.types.is_numeric_dtype(table[c]) else "left" for c in table]
    return text.to_markdown(index=False, disable_numparse=True, colalign=align)


def summary_markdown(table: pd.DataFrame) -> str:
    """summary.md: a section and a table per dataset."""
    parts = ["# Summary", "", NOTE, ""]
    for dataset, rows in table.groupby("dataset", sort=False):
        parts += [f"## {dataset}", "", f"metric: {rows['metric'].iloc[0]}", "",
                  markdown_table(rows.drop(columns=["dataset", "metric"])), ""]
    return "\n".join(parts)


def summary_latex(table: pd.DataFrame) -> str:
    """summary.tex: one tabular with a dataset column (LaTeX special characters escaped)."""
    align = "".join("r" if pd.api.types.is_numeric_dtype(table[c]) else "l" for c in table)
    return formatted(table).to_latex(index=False, escape=True, column_format=align)


def write_tables(table: pd.DataFrame, folder: str | Path) -> dict[str, Path]:
    """Write summary.md, summary.csv (full precision) and summary.tex into `folder`."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = {"md": folder / "summary.md", "csv": folder / "summary.csv",
             "tex": folder / "summary.tex"}
    paths["md"].write_text(summary_markdown(table), encoding="utf-8")
    table.to_csv(paths["csv"], index=False)
    paths["tex"].write_text(summary_latex(table), encoding="utf-8")
    log.debug("summary tables written to %s", folder)
    return paths


def write_summary(df: pd.DataFrame, folder: str | Path) -> dict[str, Path]:
    """Summarise a results table (see summary_table) and write its tables into `folder`."""
    return write_tables(summary_table(df), folder)


def failures_table(df: pd.DataFrame) -> pd.DataFrame:
    """Failed, skipped and partial trials grouped by (dataset, method, status, error),
    with their counts."""
    bad = df[df["status"] != "ok"]
    keys = ["dataset", "method", "status", "error"]
    return bad.groupby(keys, sort=False).size().reset_index(name="trials")
