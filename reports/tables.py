"""Summary tables of a results table, and their Markdown, CSV, LaTeX and HTML forms.

Numbers are shown with 4 significant digits, failures as 'inf'. CSV and HTML go through
pandas (to_csv, to_html). Markdown and LaTeX are written here, in the layouts of pandas'
to_markdown (tabulate's "pipe" format) and to_latex (booktabs): those import tabulate
and pandas' Styler, and compile its templates, which costs about 0.1 s per process, as
much as the rest of a run's report (docs/performance.md, the main job).
"""
from __future__ import annotations

import logging
import re
from pathlib import Path

import numpy as np
import pandas as pd

from reports import stats
from reports.results import SCORED, cost, metric_for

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
    mirror_ok is the share of them with mirror_ok, iterations their mean, seconds the
    median of what they cost the method (results.cost: with the completion's time).
    """
    # plain arrays and row numbers per cell: a pandas selection per cell costs a
    # millisecond, which a suite of a thousand cells pays many times over
    status = df["status"].to_numpy()
    scored, failed = np.isin(status, SCORED), status == "failed"
    skipped = status == "skipped"
    column = {c: df[c].to_numpy(dtype=np.float64, na_value=np.nan)
              for c in ("mirror_ok", "iterations", *METRICS) if c in df.columns}
    column["seconds"] = cost(df).to_numpy(dtype=np.float64, na_value=np.nan)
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
    header = [str(c) for c in text.columns]
    rows = [["" if v is None else str(v) for v in row] for row in text.itertuples(index=False)]
    if not all(_plain(t) for t in header + [v for row in rows for v in row]):
        # tabulate measures the display width of wide characters, and breaks lines
        return text.to_markdown(index=False, disable_numparse=True, colalign=align)
    return pipe_table(header, rows, align)


def _plain(text: str) -> bool:
    """Printable ASCII: one character one column, no line breaks or control codes."""
    return text.isascii() and text.isprintable()


def pipe_table(header: list[str], rows: list[list[str]], align: list[str]) -> str:
    """tabulate's "pipe" table (as pandas' to_markdown writes it) of one-line text cells,
    `align` "left" or "right" per column: each column as wide as its widest cell or its
    header plus 2, cells stripped. A table without rows has its header left aligned and
    no colons, as tabulate's."""
    rows = [[v.strip() for v in row] for row in rows]
    widths = [max([len(h) + 2] + [len(row[i]) for row in rows]) for i, h in enumerate(header)]
    align = align if rows else [""] * len(header)

    def line(cells: list[str]) -> str:
        return "| " + " | ".join(c.rjust(w) if a == "right" else c.ljust(w)
                                 for c, w, a in zip(cells, widths, align)) + " |"

    rule = {"left": ":{}", "right": "{}:", "": "-{}"}
    below = "|" + "|".join(rule[a].format("-" * (w + 1)) for a, w in zip(align, widths)) + "|"
    return "\n".join([line(header), below] + [line(row) for row in rows])


def summary_markdown(table: pd.DataFrame) -> str:
    """summary.md: a section and a table per dataset."""
    parts = ["# Summary", "", NOTE, ""]
    for dataset, rows in table.groupby("dataset", sort=False):
        parts += [f"## {dataset}", "", f"metric: {rows['metric'].iloc[0]}", "",
                  markdown_table(rows.drop(columns=["dataset", "metric"])), ""]
    return "\n".join(parts)


#: LaTeX's special characters in text, escaped as pandas' to_latex(escape=True) does.
LATEX_ESCAPES = {**{c: "\\" + c for c in "&%$#_{}"}, "~": r"\textasciitilde ",
                 "^": r"\textasciicircum ", "\\": r"\textbackslash "}
_LATEX_SPECIAL = re.compile(r"[&%$#_{}]|([~^\\])( ?)")


def latex_escape(text: str) -> str:
    r"""`text` with LaTeX's special characters escaped; a control word that a space follows
    gets `\space`, or it would swallow the space."""
    return _LATEX_SPECIAL.sub(
        lambda m: LATEX_ESCAPES[m[0][0]] + ("\\space " if m[2] else ""), text)


def latex_table(header: list[str], rows: list[list[str]], align: str) -> str:
    """A booktabs tabular (as pandas' to_latex writes it) of text cells, escaped;
    `align`: the column format ("llr")."""
    lines = [f"\\begin{{tabular}}{{{align}}}", "\\toprule",
             " & ".join(map(latex_escape, header)) + " \\\\", "\\midrule"]
    lines += [" & ".join(map(latex_escape, row)) + " \\\\" for row in rows]
    return "\n".join(lines + ["\\bottomrule", "\\end{tabular}", ""])


def summary_latex(table: pd.DataFrame) -> str:
    """summary.tex: one tabular with a dataset column (LaTeX special characters escaped)."""
    align = "".join("r" if pd.api.types.is_numeric_dtype(table[c]) else "l" for c in table)
    text = formatted(table)
    return latex_table([str(c) for c in text.columns],
                       [[str(v) for v in row] for row in text.itertuples(index=False)], align)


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
