"""Regression check of a results table against a per-trial baseline: paired verdicts.

The baseline (a CSV written by write_baseline) holds every trial's result: one row per
(method, dataset, trial) with its seed, status and the cell's error metric (value rounded
to 10 significant digits), and one `time_ratio` row per cell; '# key: value' lines at the
top record the commit, versions and machine it was made with.

Coverage. Every baseline cell must be judged: a baseline cell that did not run tonight is
`missing` (with the reason it did not run) and fails the check, unless it is absent on
purpose (`left out`: suite.recorded=false, suite.allow_missing); a cell whose metric
changed, or that shares no trial with the baseline, is `not comparable` and fails too.

Accuracy, per cell. The nightly's trials are seeded, so trial k of a cell sees the same
data in both runs: the runs are paired. Trials are matched by (trial, seed):

- a trial scored in the baseline but failed or skipped now is a new failure (regressed),
  the reverse a fixed failure (improved);
- over the trials scored in both, d_k = current_k - baseline_k with mean m; the one-sided
  95% bootstrap bounds of m (seeded): low (5th percentile of the resampled means) and high
  (95th); threshold t = `rel` x the baseline's mean over those trials + `floor`:
  regressed if m > t and low > 0 (relevant and significant), improved if m < -t and
  high < 0; mde = max(t, (high - low) / 2): the smallest mean change this cell calls;
- unchanged: every pair equal to rounding (and the same status); changed: numbers moved,
  not both relevant and significant;
- new: a cell only in the current run (named, not judged).

Speed, per method. A cell's time ratio is the lower quartile of its scored trials'
seconds over that of their ref_seconds (a fixed reference computation timed right after
each trial, so that the machine's speed and load cancel). The reference ratios are the
baseline's on the machine that made it, else (bench.suite) the recent runs of the same
suite on this machine from the history store. Over the method's cells with at least
MIN_TIMED timed trials and a reference, the growth G is the median over cells of current /
reference ratio; the interval is the bootstrap of that median over cells. With t = `speed`
(`speed_long` for a method whose reference time ratio is at least LONG): regressed if
G > 1 + t, improved if G < 1 / (1 + t), else unchanged; `not judged` without a reference.
"""
from __future__ import annotations

import fnmatch
import itertools
import logging
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from bench.types import InputError
from reports import stats
from reports.results import SCORED, cost, metric_for
from reports.tables import markdown_table
from reports.verdicts import (VERDICTS, equal_to_rounding, failed, notable, pair_trials,
                              any_regressed)

log = logging.getLogger(__name__)

#: The committed baselines (`suite.baseline` names a file here).
BASELINES = Path(__file__).resolve().parent / "baselines"
BASELINE_COLUMNS = ("method", "dataset", "trial", "seed", "status", "metric", "value")
VERDICT_COLUMNS = ("method", "dataset", "metric", "verdict", "baseline", "current",
                   "difference", "ci_low", "ci_high", "threshold", "pairs", "new_failures",
                   "fixed_failures", "mde", "note")
NUMBER_COLUMNS = ("baseline", "current", "difference", "ci_low", "ci_high", "threshold",
                  "pairs", "new_failures", "fixed_failures", "mde")
TIME_RATIO = "time_ratio"
ALL_DATASETS = "*"
#: Accuracy threshold: relative to the baseline mean, plus an absolute floor.
RELATIVE = 0.01
FLOOR = 1e-4
#: The one-sided bounds of the mean paired difference: 95% each (a two-sided 90% interval).
BOUNDS = 0.90
#: Speed threshold: a method's time ratio may grow by this share (0.3: 1.3x).
SPEED = 0.3
#: The quantile of a cell's trial times (and of its reference times) in its time ratio.
QUARTILE = 0.25
#: Speed threshold of methods whose trials take LONG reference calls or more (about 1 ms).
SPEED_LONG = 0.8
LONG = 10.0
#: Timed trials a cell needs to count for speed (a single timing is too noisy).
MIN_TIMED = 10
DIGITS = 10


def baseline_path(name: str) -> Path:
    """`suite.baseline`: a bare file name is one of BASELINES, a path is itself."""
    path = Path(name)
    return path if path.is_absolute() or path.parent != Path(".") else BASELINES / path


def trial_table(results: pd.DataFrame) -> pd.DataFrame:
    """Per-trial accuracy rows (BASELINE_COLUMNS) of a results table: the cell's error
    metric (results.metric_for, per dataset), empty unless the trial was scored."""
    parts = []
    for _, rows in results.groupby("dataset", sort=False):
        metric = metric_for(rows)
        value = rows[metric].where(rows["status"].isin(SCORED))
        parts.append(rows[["method", "dataset", "trial", "seed", "status"]].assign(
            metric=metric, value=value))
    if not parts:
        return pd.DataFrame(columns=list(BASELINE_COLUMNS))
    return pd.concat(parts)[list(BASELINE_COLUMNS)]  # the rows keep the results' index


def time_ratios(results: pd.DataFrame) -> pd.DataFrame:
    """Per cell: method, dataset, timed (scored trials with a time and a reference) and
    time_ratio: the lower quartile of what they cost the method (results.cost: seconds
    and the completion's) over that of their ref_seconds (NaN without a reference). A
    quartile, not the mean, because on a loaded machine some
    timings lose time slices to other processes; the fastest three quarters are kept."""
    results = results.assign(seconds=cost(results))
    ok = results[results["status"].isin(SCORED) & (results["seconds"] > 0)
                 & (results["ref_seconds"] > 0)]
    cells = results[["method", "dataset"]].drop_duplicates()
    agg = ok.groupby(["method", "dataset"], sort=False).agg(
        timed=("seconds", "size"), seconds=("seconds", lambda s: s.quantile(QUARTILE)),
        ref=("ref_seconds", lambda s: s.quantile(QUARTILE))).reset_index()
    out = cells.merge(agg.assign(**{TIME_RATIO: agg["seconds"] / agg["ref"]})[
        ["method", "dataset", "timed", TIME_RATIO]], on=["method", "dataset"], how="left")
    return out.assign(timed=out["timed"].fillna(0).astype(int))


def baseline_table(results: pd.DataFrame) -> pd.DataFrame:
    """The baseline rows of a results table: every trial, then each cell's time ratio
    (trial, seed and status empty); values rounded to DIGITS significant digits."""
    speed = time_ratios(results)
    speed = speed[speed["timed"] > 0]
    speed = pd.DataFrame({"method": speed["method"], "dataset": speed["dataset"],
                          "trial": np.nan, "seed": np.nan, "status": "",
                          "metric": TIME_RATIO, "value": speed[TIME_RATIO]})
    table = pd.concat([trial_table(results), speed], ignore_index=True)
    return table.assign(value=table["value"].map(_rounded))


def _rounded(v: float) -> float:
    return float(f"{v:.{DIGITS}g}") if pd.notna(v) else np.nan


@dataclass
class Baseline:
    """A baseline: its rows (BASELINE_COLUMNS) and the provenance of its header."""

    table: pd.DataFrame
    meta: dict = field(default_factory=dict)

    def cells(self) -> list[tuple[str, str]]:
        """Its accuracy cells (method, dataset), in order."""
        acc = self.table[self.table["metric"] != TIME_RATIO]
        return list(dict.fromkeys(zip(acc["method"], acc["dataset"])))


def write_baseline(results: pd.DataFrame, path: str | Path, meta: dict | None = None) -> Path:
    """Write the baseline of results table `results` to `path`, with `meta` (e.g. commit,
    dirty, versions, machine: reports.nightly.history.provenance) as '# key: value' lines."""
    path = Path(path)
    lines = [f"# {k}: {' '.join(str(v).split())}\n" for k, v in (meta or {}).items()]
    text = baseline_table(results).to_csv(index=False, float_format=f"%.{DIGITS}g")
    tmp = path.with_suffix(".tmp")
    tmp.write_text("".join(lines) + text, encoding="utf-8")
    tmp.replace(path)  # never a half-written baseline
    log.info("baseline written to %s", path)
    return path


def read_baseline(path: str | Path) -> Baseline:
    """Read a baseline written by write_baseline; InputError on another layout."""
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
        header = list(itertools.takewhile(lambda ln: ln.startswith("#"), lines))
        table = pd.read_csv(path, skiprows=len(header),
                            dtype={"method": str, "dataset": str, "status": str,
                                   "metric": str}, keep_default_na=False,
                            na_values={"trial": [""], "seed": [""], "value": [""]})
    except (OSError, UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise InputError(f"{path}: cannot read a baseline ({exc}); write one on purpose with "
                         "suite.update_baseline=true") from None
    meta = dict(ln[1:].strip().split(": ", 1) for ln in header if ": " in ln)
    return Baseline(check_baseline(table, str(path)), meta)


def check_baseline(table: pd.DataFrame, where: str = "baseline") -> pd.DataFrame:
    """`table` if it has exactly BASELINE_COLUMNS with numbers where numbers belong, else
    InputError naming the difference."""
    missing = [c for c in BASELINE_COLUMNS if c not in table.columns]
    unknown = [c for c in table.columns if c not in BASELINE_COLUMNS]
    if missing or unknown:
        raise InputError(f"{where}: missing columns {', '.join(missing) or '-'}, unknown "
                         f"columns {', '.join(unknown) or '-'}; a baseline has "
                         f"{', '.join(BASELINE_COLUMNS)} (write it with suite.update_baseline"
                         "=true or python -m reports check --write-baseline)")
    for col in ("trial", "seed", "value"):
        if not pd.api.types.is_numeric_dtype(table[col]):
            raise InputError(f"{where}: column {col} holds text that is not a number")
    return table


def _scored(rows: pd.DataFrame, side: str) -> pd.Series:
    return rows[f"status_{side}"].isin(SCORED) & rows[f"value_{side}"].notna()


def cell_mean(rows: pd.DataFrame) -> float:
    """Mean of a cell's trial values, failures as inf, skipped trials left out."""
    kept = rows[rows["status"] != "skipped"]
    values = np.where(kept["status"] == "failed", np.inf, kept["value"].to_numpy(np.float64))
    return stats.mean(values[~np.isnan(values)])


def cell_name(method: str, dataset: str) -> str:
    return f"{method} on {dataset}"


@dataclass
class Coverage:
    """Why baseline cells may be absent from a run: `not_run` (cell -> the reason it did
    not run: a failure of the check) and `left_out` (cell -> why it is absent on purpose)."""

    not_run: dict = field(default_factory=dict)
    left_out: dict = field(default_factory=dict)


def allowed_missing(patterns, cells: list[tuple[str, str]], what: str) -> dict:
    """The cells (method, dataset) that the patterns of suite.allow_missing name, each
    with the pattern: a pattern (fnmatch: *, ?) matches a cell's `METHOD on DATASET`, its
    method or its dataset. InputError for a pattern that matches no cell (a typo)."""
    found = {}
    for pattern in patterns or []:
        pattern = str(pattern)
        hits = [c for c in cells if any(fnmatch.fnmatchcase(name, pattern) for name in
                                        (cell_name(*c), c[0], c[1]))]
        if not hits:
            example = f", e.g. {cell_name(*cells[0])!r}" if cells else ""
            raise InputError(f"{what}: {pattern!r} names no cell of the suite; give a "
                             "method, a dataset or 'METHOD on DATASET' (wildcards * and ?)"
                             + example)
        found.update({c: f"{what}: {pattern}" for c in hits})
    return found


def _accuracy_row(method: str, dataset: str, cur: pd.DataFrame | None,
                  base: pd.DataFrame | None, rel: float, floor: float, resamples: int,
                  seed: int, coverage: Coverage) -> dict:
    row = dict(method=method, dataset=dataset, pairs=0, new_failures=0, fixed_failures=0,
               note="")
    if base is None:
        return dict(row, metric=cur["metric"].iloc[0], verdict="new", current=cell_mean(cur),
                    note="not in the baseline")
    if cur is None:
        key = (method, dataset)
        left = coverage.left_out.get(key)
        return dict(row, metric=base["metric"].iloc[0], baseline=cell_mean(base),
                    verdict="left out" if left else "missing",
                    note=left or coverage.not_run.get(key, "not in the results"))
    was, now = base["metric"].iloc[0], cur["metric"].iloc[0]
    row.update(metric=now, baseline=cell_mean(base), current=cell_mean(cur))
    if was != now:
        return dict(row, verdict="not comparable",
                    note=f"its metric was {was} in the baseline and is {now} now")
    p = pair_trials(cur, base, suffixes=("_c", "_b"))
    if p.empty:
        return dict(row, verdict="not comparable",
                    note="no trial shares (trial, seed) with the baseline's")
    if len(p) < max(len(cur), len(base)):
        row["note"] = f"judged on the {len(p)} of {len(base)} baseline trials that ran"
    sc, sb = _scored(p, "c"), _scored(p, "b")
    new, fixed = int((sb & ~sc).sum()), int((sc & ~sb).sum())
    both = p[sc & sb]
    b, c = both["value_b"].to_numpy(np.float64), both["value_c"].to_numpy(np.float64)
    d = c - b
    same = equal_to_rounding(b, c).all() and (p["status_c"] == p["status_b"]).all()
    row.update(pairs=len(both), new_failures=new, fixed_failures=fixed)
    mean = low = high = threshold = np.nan
    if len(both):
        low, high = stats.mean_ci([(np.zeros(len(d)), d)], BOUNDS, resamples, seed)
        mean, threshold = d.mean(), rel * abs(b.mean()) + floor
        row.update(baseline=b.mean(), current=c.mean(), difference=mean, ci_low=low,
                   ci_high=high, threshold=threshold, mde=max(threshold, (high - low) / 2))
    if new or (mean > threshold and low > 0):
        verdict = "regressed"
    elif fixed or (mean < -threshold and high < 0):
        verdict = "improved"
    else:
        verdict = "unchanged" if same else "changed"
    return dict(row, verdict=verdict)


def _accuracy(current: pd.DataFrame, baseline: pd.DataFrame, rel: float, floor: float,
              resamples: int, seed: int, coverage: Coverage) -> list[dict]:
    cur = dict(tuple(current.groupby(["method", "dataset"], sort=False)))
    base = dict(tuple(baseline.groupby(["method", "dataset"], sort=False)))
    cells = list(dict.fromkeys([*cur, *base]))  # current cells in order, then the missing
    return [_accuracy_row(m, d, cur.get((m, d)), base.get((m, d)), rel, floor, resamples,
                          seed, coverage) for m, d in cells]


@dataclass
class SpeedReference:
    """What speed is judged against: per cell time ratios (method, dataset, value), or
    None when nothing here can judge it; `about` says which, in a sentence."""

    ratios: pd.DataFrame | None
    about: str


def baseline_speed(baseline: Baseline, about: str = "the baseline's time ratios") \
        -> SpeedReference:
    table = baseline.table
    return SpeedReference(table.loc[table["metric"] == TIME_RATIO,
                                    ["method", "dataset", "value"]], about)


def speed_rows(cur: pd.DataFrame, reference: SpeedReference, speed: float,
               speed_long: float, resamples: int, seed: int) -> list[dict]:
    """One row per method of `cur` (time_ratios: method, dataset, timed, time_ratio)
    against the reference's ratios (see the module docstring); resamples=0: no interval
    (ci_low, ci_high NaN), which the verdict does not use."""
    ref = reference.ratios
    note = f"reference: {reference.about}"
    rows = []
    if ref is None:
        return [dict(method=m, dataset=ALL_DATASETS, metric=TIME_RATIO, pairs=0,
                     verdict="not judged", note=note) for m in dict.fromkeys(cur["method"])]
    cells = cur[cur["timed"] >= MIN_TIMED].merge(ref, on=["method", "dataset"])
    cells = cells.assign(growth=np.log(cells[TIME_RATIO] / cells["value"]))
    cells = cells[np.isfinite(cells["growth"])]
    for method in dict.fromkeys(cur["method"]):
        one = cells[cells["method"] == method]
        row = dict(method=method, dataset=ALL_DATASETS, metric=TIME_RATIO, pairs=len(one),
                   note=note)
        if one.empty:
            rows.append(dict(row, verdict="new" if method not in set(ref["method"]) else
                             "not judged",
                             note=f"{note}; no cell with {MIN_TIMED} timed trials and a "
                                  "reference ratio"))
            continue
        g = one["growth"].to_numpy()
        low, high = _median_ci(g, resamples, seed) if resamples else (np.nan, np.nan)
        verdict, growth, before, limit = speed_step(g, one["value"].to_numpy(), speed,
                                                    speed_long)
        rows.append(dict(row, verdict=verdict, threshold=limit, mde=limit, baseline=before,
                         current=float(np.exp(np.median(np.log(one[TIME_RATIO])))),
                         difference=growth - 1, ci_low=np.exp(low) - 1,
                         ci_high=np.exp(high) - 1))
    return rows


def speed_step(growth: np.ndarray, before: np.ndarray, speed: float,
               speed_long: float) -> tuple[str, float, float, float]:
    """One method's speed verdict from its cells' log growths (finite) and time ratios
    before: (verdict, the median growth factor, the median ratio before, its threshold)."""
    factor = float(np.exp(np.median(growth)))
    level = float(np.exp(np.median(np.log(before))))
    limit = speed if level < LONG else speed_long
    verdict = ("regressed" if factor > 1 + limit else
               "improved" if factor < 1 / (1 + limit) else "unchanged")
    return verdict, factor, level, limit


def anchor(*names: str) -> str:
    """An HTML id made of names, e.g. anchor("ds", "christy[D=3]") -> "ds-christy-D-3"."""
    return re.sub(r"[^A-Za-z0-9]+", "-", "-".join(names)).strip("-")


def _median_ci(x: np.ndarray, resamples: int, seed: int) -> tuple[float, float]:
    """Percentile bootstrap 95% interval of the median of x (n,)."""
    idx = np.random.default_rng(seed).integers(0, len(x), size=(resamples, len(x)))
    return tuple(np.quantile(np.median(x[idx], axis=1), [0.025, 0.975]))


def coverage_line(table: pd.DataFrame) -> str | None:
    """'N of M cells did not run: why' for a verdict table with missing cells, else None.
    M counts the baseline cells the run had to judge (not the new or left-out ones)."""
    acc = table[table["metric"] != TIME_RATIO]
    missing = acc[acc["verdict"] == "missing"]
    if missing.empty:
        return None
    expected = int((~acc["verdict"].isin(("new", "left out"))).sum())
    reasons = missing["note"].fillna("").value_counts()
    why = "; ".join(reason if len(reasons) == 1 else f"{reason} ({n} cells)"
                    for reason, n in reasons.iloc[:2].items())
    if len(reasons) > 2:
        why += f"; and {len(reasons) - 2} more reasons (below)"
    return f"{len(missing)} of {expected} cells did not run: {why}"


def headline(table: pd.DataFrame) -> str:
    """The verdict word: REGRESSED (a row regressed), FAILED (a cell did not run or could
    not be paired) or passed."""
    return "REGRESSED" if any_regressed(table) else "FAILED" if failed(table) else "passed"


@dataclass
class Verdict:
    """The outcome of `check`: one row per judged cell and metric (VERDICT_COLUMNS)."""

    table: pd.DataFrame
    rel: float
    floor: float
    speed: float
    speed_long: float
    speed_about: str = "the baseline's time ratios"
    notes: list[str] = field(default_factory=list)

    @property
    def regressions(self) -> list[str]:
        """One line per regressed cell or method."""
        lines = []
        for r in self.table[self.table["verdict"] == "regressed"].itertuples():
            if r.metric == TIME_RATIO:
                lines.append(f"speed: {r.method} (time ratio x{r.difference + 1:.3g} over "
                             f"its reference, {r.pairs:g} cells)")
            else:
                lines.append(f"accuracy: {r.method} on {r.dataset} ({r.metric} "
                             + (f"{r.new_failures:g} new failures" if r.new_failures else
                                f"{r.difference:+.3g}, one-sided 95% bounds [{r.ci_low:+.3g}, "
                                f"{r.ci_high:+.3g}] over {r.pairs:g} paired trials, "
                                f"baseline {r.baseline:.4g}")
                             + ")")
        return lines

    @property
    def regressed(self) -> bool:
        return any_regressed(self.table)

    @property
    def failed(self) -> bool:
        """Not passed: a regression, a cell that did not run, or one that could not be
        paired."""
        return failed(self.table)

    def markdown(self) -> str:
        """The summary: coverage first, the verdict, the regressions, the counts and the
        notable rows, then speed and what it was judged against."""
        table = self.table
        acc = table[table["metric"] != TIME_RATIO]
        speed = table[table["metric"] == TIME_RATIO]
        counts = acc["verdict"].value_counts()
        word = headline(table)
        coverage = coverage_line(table)
        if coverage:
            ran = int((~acc["verdict"].isin(("missing", "left out"))).sum())
            lines = [f"# {coverage}", "", f"Regression check: {word}; of the {ran} cells "
                     f"that ran: {'REGRESSED' if self.regressed else 'no regression'}.", ""]
        else:
            lines = [f"# Regression check: {word}", ""]
        lines += [f"- {r}" for r in self.regressions] or ["No regression."]
        unpaired = acc[acc["verdict"] == "not comparable"]
        lines += [f"- not comparable: {cell_name(r.method, r.dataset)} ({r.note})"
                  for r in unpaired.itertuples()]
        left = acc[acc["verdict"] == "left out"]
        if len(left):
            lines += ["", f"Left out on purpose, not judged: {len(left)} baseline "
                      f"cell{'s' * (len(left) != 1)}."]
            lines += [f"- {why}: " + ", ".join(map(cell_name, rows["method"], rows["dataset"]))
                      for why, rows in left.groupby("note", sort=False)]
        lines += ["", f"Accuracy ({len(acc)} cells: "
                  + ", ".join(f"{counts[v]} {v}" for v in VERDICTS if v in counts)
                  + f"): paired by trial and seed; regressed when the mean paired difference "
                  f"exceeds {self.rel:g} x the baseline mean + {self.floor:g} and its one-sided "
                  "95% bootstrap lower bound is above 0, or on a new failure; a baseline cell "
                  "that did not run, or could not be paired, fails the check; mde: the "
                  "smallest mean change the cell calls.", ""]
        shown = notable(acc)
        lines += [markdown_table(shown), ""] if len(shown) else ["Every cell unchanged.", ""]
        lines += [f"Speed, against {self.speed_about}: regressed when a method's time ratio "
                  f"(lower quartile of seconds over that of ref_seconds) grew beyond "
                  f"x{1 + self.speed:g} (median over its cells; x{1 + self.speed_long:g} for "
                  f"methods whose reference time ratio is {LONG:g} or more).", ""]
        lines += [markdown_table(speed.drop(columns=["new_failures", "fixed_failures",
                                                     "note"]))] if len(speed) else [
            "No timings compared."]
        lines += [""] + [f"Note: {n}" for n in self.notes]
        return "\n".join(lines).rstrip() + "\n"

    def write(self, folder: str | Path) -> dict[str, Path]:
        """regression.csv (the table, full precision) and regression.md into `folder`."""
        folder = Path(folder)
        paths = {"csv": folder / "regression.csv", "md": folder / "regression.md"}
        self.table.to_csv(paths["csv"], index=False)
        paths["md"].write_text(self.markdown(), encoding="utf-8")
        return paths


def check_thresholds(**values) -> None:
    """InputError unless every value is a number >= 0 (the thresholds of `check`)."""
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
            raise InputError(f"regression threshold {name}={value!r}; give a number >= 0")


def check(current: pd.DataFrame, baseline: Baseline, rel: float = RELATIVE,
          floor: float = FLOOR, speed: float = SPEED, speed_long: float = SPEED_LONG,
          resamples: int = stats.RESAMPLES, seed: int = stats.SEED, *,
          coverage: Coverage | None = None,
          speed_reference: SpeedReference | None = None) -> Verdict:
    """Compare results table `current` with `baseline` (read_baseline), cell by cell and
    trial by trial (see the module docstring); `coverage`: why absent cells are absent;
    `speed_reference`: what speed is judged against (default: the baseline's ratios)."""
    check_thresholds(rel=rel, floor=floor, speed=speed, speed_long=speed_long)
    base = check_baseline(baseline.table)
    reference = speed_reference or baseline_speed(baseline)
    if current["ref_seconds"].isna().all():
        reference = SpeedReference(None, "nothing: the current results have no ref_seconds")
    rows = (_accuracy(trial_table(current), base[base["metric"] != TIME_RATIO], rel, floor,
                      resamples, seed, coverage or Coverage())
            + speed_rows(time_ratios(current), reference, speed, speed_long, resamples, seed))
    table = pd.DataFrame(rows, columns=list(VERDICT_COLUMNS))
    missing = table[table["verdict"] == "missing"]
    notes = [f"did not run: {', '.join(map(cell_name, rows['method'], rows['dataset']))} "
             f"({reason})" for reason, rows in missing.groupby("note", sort=False)]
    return Verdict(table, rel, floor, speed, speed_long, reference.about, notes)


def load_verdict(folder: str | Path) -> pd.DataFrame | None:
    """The regression.csv of a run folder (written by Verdict.write), or None; columns
    this version has and the file lacks are empty."""
    path = Path(folder) / "regression.csv"
    if not path.is_file():
        return None
    try:
        table = pd.read_csv(path, dtype={"method": str, "dataset": str, "metric": str,
                                         "verdict": str, "note": str}, keep_default_na=False,
                            na_values={c: [""] for c in NUMBER_COLUMNS})
    except (OSError, UnicodeDecodeError, pd.errors.ParserError) as exc:
        raise InputError(f"{path}: cannot read a regression table ({exc})") from None
    extra = [c for c in table.columns if c not in VERDICT_COLUMNS]  # e.g. a culprit column
    return table.reindex(columns=list(VERDICT_COLUMNS) + extra).assign(
        note=lambda t: t["note"].fillna(""))
