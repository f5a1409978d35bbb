"""Regression check of a results table against a baseline of per-cell statistics.

Accuracy, per cell (method, dataset), on the cell's summary metric (mean error with
bootstrap 95% interval, failures as inf; tables.summary_table). With half-widths
h = (ci95_high - ci95_low) / 2 of the baseline (b) and the current run (c):

    regressed  if  mean_c > mean_b + h_b + h_c + accuracy_tol
    improved   if  mean_c < mean_b - h_b - h_c - accuracy_tol

(the intervals do not overlap even when widened by the tolerance). A current mean of
inf (new failures) against a finite baseline is a regression; inf against inf is not
judged (both fail). A cell without a baseline is "new", a baseline cell without a
current one "missing"; neither is a regression.

Speed, per method: time_ratio of a cell = median seconds of its ok trials / median
ref_seconds (a fixed reference computation timed in the same run, so that a slower
machine is not a regression). A method regresses when the median over its cells of
current / baseline time_ratio exceeds `speed_ratio`.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from bench.types import InputError
from reports.tables import markdown_table, summary_table

log = logging.getLogger(__name__)

BASELINE_COLUMNS = ("method", "dataset", "metric", "mean", "ci_low", "ci_high", "trials",
                    "time_ratio")
ACCURACY_TOL = 0.005
SPEED_RATIO = 2.0


def baseline_table(results: pd.DataFrame) -> pd.DataFrame:
    """Per-cell statistics (BASELINE_COLUMNS) of a results table."""
    summary = summary_table(results)
    if "ref_seconds" in results.columns:
        ref = results.groupby(["method", "dataset"], sort=False)["ref_seconds"].median()
        ref = ref.reindex(pd.MultiIndex.from_frame(summary[["method", "dataset"]])).to_numpy()
    else:
        ref = np.full(len(summary), np.nan)
    ratio = summary["seconds"].to_numpy() / ref
    out = summary.rename(columns={"ci95_low": "ci_low", "ci95_high": "ci_high"})
    return out.assign(time_ratio=np.where(np.isfinite(ratio), ratio, np.nan))[
        list(BASELINE_COLUMNS)]


def write_baseline(current: pd.DataFrame, path: str | Path) -> Path:
    """Write the baseline (baseline_table) of results table `current` as CSV."""
    path = Path(path)
    baseline_table(current).to_csv(path, index=False)
    log.info("baseline written to %s", path)
    return path


def check_baseline(baseline: pd.DataFrame, where: str = "baseline") -> pd.DataFrame:
    """`baseline` if it has exactly BASELINE_COLUMNS, else InputError naming the difference."""
    missing = [c for c in BASELINE_COLUMNS if c not in baseline.columns]
    unknown = [c for c in baseline.columns if c not in BASELINE_COLUMNS]
    if missing or unknown:
        raise InputError(f"{where}: missing columns {', '.join(missing) or '-'}, unknown "
                         f"columns {', '.join(unknown) or '-'}; a baseline has "
                         f"{', '.join(BASELINE_COLUMNS)} (write it with write_baseline)")
    return baseline


def read_baseline(path: str | Path) -> pd.DataFrame:
    """Read a baseline CSV written by write_baseline; InputError on another layout."""
    try:
        baseline = pd.read_csv(path, dtype={"method": str, "dataset": str, "metric": str})
    except (OSError, UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise InputError(f"{path}: cannot read a baseline ({exc})") from None
    return check_baseline(baseline, str(path))


def _half(low: pd.Series, high: pd.Series) -> pd.Series:
    return (high - low) / 2


def _accuracy(current: pd.DataFrame, baseline: pd.DataFrame, tol: float) -> pd.DataFrame:
    cells = current.merge(baseline, on=["method", "dataset"], how="outer",
                          suffixes=("", "_base"), indicator=True, sort=False)
    # current cells in their order, then the missing ones (an outer merge sorts)
    order = pd.concat([current, baseline])[["method", "dataset"]].drop_duplicates()
    cells = order.merge(cells, on=["method", "dataset"], how="left")
    margin = (_half(cells["ci_low"], cells["ci_high"])
              + _half(cells["ci_low_base"], cells["ci_high_base"]) + tol)
    cur, base = cells["mean"], cells["mean_base"]
    both_inf = np.isinf(cur) & np.isinf(base)
    status = np.select(
        [cells["_merge"] == "left_only", cells["_merge"] == "right_only",
         cells["metric"] != cells["metric_base"], both_inf,
         np.isinf(cur) & np.isfinite(base), cur > base + margin, cur < base - margin],
        ["new", "missing", "metric changed", "ok", "regressed", "regressed", "improved"],
        default="ok")
    return pd.DataFrame({
        "method": cells["method"], "dataset": cells["dataset"],
        "metric": cells["metric"].fillna(cells["metric_base"]),
        "baseline": base, "current": cur, "margin": margin.where(~both_inf), "status": status})


def _speed(current: pd.DataFrame, baseline: pd.DataFrame, speed_ratio: float) -> pd.DataFrame:
    cells = current.merge(baseline, on=["method", "dataset"], suffixes=("", "_base"))
    cells = cells.assign(growth=cells["time_ratio"] / cells["time_ratio_base"])
    cells = cells[np.isfinite(cells["growth"]) & (cells["growth"] > 0)]
    speed = cells.groupby("method", sort=False)["growth"].agg(["size", "median"])
    speed = speed.reset_index().rename(columns={"size": "cells", "median": "time_growth"})
    return speed.assign(status=np.where(speed["time_growth"] > speed_ratio, "slower", "ok"))


@dataclass
class Verdict:
    """The outcome of `check`: per-cell accuracy and per-method speed tables."""

    accuracy: pd.DataFrame
    speed: pd.DataFrame
    accuracy_tol: float
    speed_ratio: float
    notes: list[str] = field(default_factory=list)

    @property
    def regressions(self) -> list[str]:
        """One line per regressed cell or method."""
        acc = self.accuracy[self.accuracy["status"] == "regressed"]
        slow = self.speed[self.speed["status"] == "slower"]
        return ([f"accuracy: {r.method} on {r.dataset} ({r.metric} mean {r.current:.4g}, "
                 f"baseline {r.baseline:.4g})" for r in acc.itertuples()]
                + [f"speed: {r.method} (time ratio x{r.time_growth:.3g} over its baseline, "
                   f"{r.cells} cells)" for r in slow.itertuples()])

    @property
    def regressed(self) -> bool:
        return bool(self.regressions)

    def markdown(self) -> str:
        """The summary: the verdict, the regressed cells, the accuracy and speed tables."""
        lines = [f"# Regression check: {'REGRESSED' if self.regressed else 'passed'}", ""]
        lines += [f"- {r}" for r in self.regressions] or ["No regression."]
        lines += ["", f"Accuracy: regressed when current mean > baseline mean + both "
                  f"interval half-widths + {self.accuracy_tol:g}.", "",
                  markdown_table(self.accuracy), "",
                  f"Speed: regressed when the median time ratio (seconds / ref_seconds) "
                  f"grew beyond x{self.speed_ratio:g}.", ""]
        lines += [markdown_table(self.speed)] if len(self.speed) else ["No timings compared."]
        lines += [""] + [f"Note: {n}" for n in self.notes]
        return "\n".join(lines).rstrip() + "\n"


def check(current: pd.DataFrame, baseline: pd.DataFrame, accuracy_tol: float = ACCURACY_TOL,
          speed_ratio: float = SPEED_RATIO) -> Verdict:
    """Compare results table `current` with `baseline` (read_baseline / baseline_table)."""
    baseline = check_baseline(baseline)
    now = baseline_table(current)
    notes = []
    if now["time_ratio"].isna().all():
        notes.append("the current results have no ref_seconds: speed not checked")
    accuracy = _accuracy(now, baseline, accuracy_tol)
    for r in accuracy[accuracy["status"].isin(["new", "missing", "metric changed"])].itertuples():
        notes.append(f"{r.method} on {r.dataset}: {r.status}, not judged")
    return Verdict(accuracy, _speed(now, baseline, speed_ratio), accuracy_tol, speed_ratio,
                   notes)
