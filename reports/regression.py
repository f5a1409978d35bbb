"""Regression check of a results table against a per-trial baseline: paired verdicts.

The baseline (a CSV written by write_baseline) holds every trial's result: one row per
(method, dataset, trial) with its seed, status and the cell's error metric (value rounded
to 10 significant digits), and one `time_ratio` row per cell; '# key: value' lines at the
top record the commit and versions it was made with.

Accuracy, per cell. The nightly's trials are seeded, so trial k of a cell sees the same
data in both runs: the runs are paired. Trials are matched by (trial, seed):

- a trial scored in the baseline but failed or skipped now is a new failure (regressed),
  the reverse a fixed failure (improved);
- over the trials scored in both, d_k = current_k - baseline_k; its mean with a
  percentile bootstrap 95% interval [low, high]; threshold t = `rel` x the baseline's mean
  over those trials + `floor`:
  regressed if low > t, improved if high < -t;
- unchanged: every pair equal to rounding (|d_k| <= 1e-9 relative, same status), the
  deterministic case; changed: numbers moved, within the threshold;
- new / missing: a cell only in the current run / only in the baseline; not comparable:
  the trials or seeds (or the metric) differ from the baseline's.

Speed, per method. A cell's time ratio is the lower quartile of its scored trials'
seconds over that of their ref_seconds (a fixed reference computation timed right after
each trial and about as long, so that the machine's speed and load cancel). Over the
method's cells with at least MIN_TIMED timed trials in both runs, the growth G is the
median over cells of current / baseline ratio (paired by cell: one cell hit by a burst of
load does not decide); the interval is the bootstrap of that median over cells. With
t = `speed` (`speed_long` for a method whose baseline time ratio is at least LONG: trials of
milliseconds, which lose time slices on a loaded machine in a way the reference does not
fully share): regressed if G > 1 + t, improved if G < 1 / (1 + t), else unchanged (timings
never repeat exactly).
"""
from __future__ import annotations

import itertools
import logging
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from bench.types import InputError
from reports import stats
from reports.results import SCORED, metric_for
from reports.tables import markdown_table

log = logging.getLogger(__name__)

#: The committed baselines (`suite.baseline` names a file here).
BASELINES = Path(__file__).resolve().parent / "baselines"
BASELINE_COLUMNS = ("method", "dataset", "trial", "seed", "status", "metric", "value")
VERDICT_COLUMNS = ("method", "dataset", "metric", "verdict", "baseline", "current",
                   "difference", "ci_low", "ci_high", "threshold", "pairs", "new_failures",
                   "fixed_failures")
VERDICTS = ("regressed", "improved", "changed", "new", "missing", "not comparable",
            "unchanged")
TIME_RATIO = "time_ratio"
ALL_DATASETS = "*"
#: Accuracy threshold: relative to the baseline mean, plus an absolute floor.
RELATIVE = 0.01
FLOOR = 1e-4
#: Speed threshold: a method's time ratio may grow by this share (0.3: 1.3x).
SPEED = 0.3
#: The quantile of a cell's trial times (and of its reference times) in its time ratio.
QUARTILE = 0.25
#: Speed threshold of methods whose trials take LONG reference calls or more (about 1 ms).
SPEED_LONG = 0.8
LONG = 10.0
#: Timed trials a cell needs to count for speed (a single timing is too noisy).
MIN_TIMED = 10
#: Values equal to this relative precision are the same number (the baseline keeps 10
#: significant digits).
ROUNDING = 1e-9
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
    time_ratio: the lower quartile of their seconds over that of their ref_seconds (NaN
    without a reference). A quartile, not the mean, because on a loaded machine some
    timings lose time slices to other processes; the fastest three quarters are kept."""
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


def write_baseline(results: pd.DataFrame, path: str | Path, meta: dict | None = None) -> Path:
    """Write the baseline of results table `results` to `path`, with `meta` (e.g. commit,
    dirty, versions: reports.history.provenance) as '# key: value' lines."""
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


def _accuracy_row(method: str, dataset: str, cur: pd.DataFrame | None,
                  base: pd.DataFrame | None, rel: float, floor: float, resamples: int,
                  seed: int) -> dict:
    row = dict(method=method, dataset=dataset, pairs=0, new_failures=0, fixed_failures=0)
    if base is None or cur is None:
        rows = cur if base is None else base
        return dict(row, metric=rows["metric"].iloc[0],
                    verdict="new" if base is None else "missing",
                    **{"current" if base is None else "baseline": cell_mean(rows)})
    row.update(metric=cur["metric"].iloc[0], baseline=cell_mean(base),
               current=cell_mean(cur))
    keys = (lambda t: set(zip(t["trial"], t["seed"])))
    if cur["metric"].iloc[0] != base["metric"].iloc[0] or keys(cur) != keys(base):
        return dict(row, verdict="not comparable")
    p = cur.merge(base, on=["trial", "seed"], suffixes=("_c", "_b"))
    sc, sb = _scored(p, "c"), _scored(p, "b")
    new, fixed = int((sb & ~sc).sum()), int((sc & ~sb).sum())
    both = p[sc & sb]
    b, c = both["value_b"].to_numpy(np.float64), both["value_c"].to_numpy(np.float64)
    d = c - b
    same = ((np.abs(d) <= ROUNDING * np.maximum(np.abs(b), np.abs(c))).all()
            and (p["status_c"] == p["status_b"]).all())
    row.update(pairs=len(both), new_failures=new, fixed_failures=fixed)
    if len(both):
        low, high = stats.mean_ci([(np.zeros(len(d)), d)], 0.95, resamples, seed)
        threshold = rel * abs(b.mean()) + floor
        row.update(baseline=b.mean(), current=c.mean(), difference=d.mean(), ci_low=low,
                   ci_high=high, threshold=threshold)
    else:
        low = high = threshold = np.nan
    if new or low > threshold:
        verdict = "regressed"
    elif fixed or high < -threshold:
        verdict = "improved"
    else:
        verdict = "unchanged" if same else "changed"
    return dict(row, verdict=verdict)


def _accuracy(current: pd.DataFrame, baseline: pd.DataFrame, rel: float, floor: float,
              resamples: int, seed: int) -> list[dict]:
    cur = dict(tuple(current.groupby(["method", "dataset"], sort=False)))
    base = dict(tuple(baseline.groupby(["method", "dataset"], sort=False)))
    cells = list(dict.fromkeys([*cur, *base]))  # current cells in order, then the missing
    return [_accuracy_row(m, d, cur.get((m, d)), base.get((m, d)), rel, floor, resamples,
                          seed) for m, d in cells]


def _speed(current: pd.DataFrame, baseline: pd.DataFrame, speed: float, speed_long: float,
           resamples: int, seed: int) -> list[dict]:
    cur = time_ratios(current)
    base = baseline[baseline["metric"] == TIME_RATIO]
    cells = cur[cur["timed"] >= MIN_TIMED].merge(base, on=["method", "dataset"])
    cells = cells.assign(growth=np.log(cells[TIME_RATIO] / cells["value"]))
    cells = cells[np.isfinite(cells["growth"])]
    rows = []
    ran, timed = set(cur["method"]), set(base["method"])
    for method in dict.fromkeys([*cur["method"], *base["method"]]):
        one = cells[cells["method"] == method]
        row = dict(method=method, dataset=ALL_DATASETS, metric=TIME_RATIO, pairs=len(one))
        if one.empty:  # no cell timed in both runs
            verdict = ("missing" if method not in ran else "new" if method not in timed
                       else "not comparable")
            rows.append(dict(row, verdict=verdict))
            continue
        g = one["growth"].to_numpy()
        low, high = _median_ci(g, resamples, seed)
        growth = float(np.exp(np.median(g)))
        before = float(np.exp(np.median(np.log(one["value"]))))
        limit = speed if before < LONG else speed_long
        verdict = ("regressed" if growth > 1 + limit else
                   "improved" if growth < 1 / (1 + limit) else "unchanged")
        rows.append(dict(row, verdict=verdict, threshold=limit, baseline=before,
                         current=float(np.exp(np.median(np.log(one[TIME_RATIO])))),
                         difference=growth - 1, ci_low=np.exp(low) - 1,
                         ci_high=np.exp(high) - 1))
    return rows


def anchor(*names: str) -> str:
    """An HTML id made of names, e.g. anchor("ds", "christy[D=3]") -> "ds-christy-D-3"."""
    return re.sub(r"[^A-Za-z0-9]+", "-", "-".join(names)).strip("-")


def _median_ci(x: np.ndarray, resamples: int, seed: int) -> tuple[float, float]:
    """Percentile bootstrap 95% interval of the median of x (n,)."""
    idx = np.random.default_rng(seed).integers(0, len(x), size=(resamples, len(x)))
    return tuple(np.quantile(np.median(x[idx], axis=1), [0.025, 0.975]))


def notable(table: pd.DataFrame) -> pd.DataFrame:
    """The rows of a verdict table that are not `unchanged`, worst first (VERDICTS order)."""
    rows = table[table["verdict"] != "unchanged"]
    rank = rows["verdict"].map({v: i for i, v in enumerate(VERDICTS)})
    return rows.iloc[np.argsort(rank.to_numpy(), kind="stable")]


@dataclass
class Verdict:
    """The outcome of `check`: one row per judged cell and metric (VERDICT_COLUMNS)."""

    table: pd.DataFrame
    rel: float
    floor: float
    speed: float
    speed_long: float
    notes: list[str] = field(default_factory=list)

    @property
    def regressions(self) -> list[str]:
        """One line per regressed cell or method."""
        lines = []
        for r in self.table[self.table["verdict"] == "regressed"].itertuples():
            if r.metric == TIME_RATIO:
                lines.append(f"speed: {r.method} (time ratio x{r.difference + 1:.3g} over "
                             f"its baseline, {r.pairs:g} cells)")
            else:
                lines.append(f"accuracy: {r.method} on {r.dataset} ({r.metric} "
                             + (f"{r.new_failures:g} new failures" if r.new_failures else
                                f"{r.difference:+.3g} [{r.ci_low:+.3g}, {r.ci_high:+.3g}] "
                                f"over {r.pairs:g} paired trials, baseline {r.baseline:.4g}")
                             + ")")
        return lines

    @property
    def regressed(self) -> bool:
        return bool((self.table["verdict"] == "regressed").any())

    def markdown(self) -> str:
        """The summary: the verdict, the regressions, the counts and the notable rows."""
        acc = self.table[self.table["metric"] != TIME_RATIO]
        speed = self.table[self.table["metric"] == TIME_RATIO]
        counts = acc["verdict"].value_counts()
        lines = [f"# Regression check: {'REGRESSED' if self.regressed else 'passed'}", ""]
        lines += [f"- {r}" for r in self.regressions] or ["No regression."]
        lines += ["", f"Accuracy ({len(acc)} cells: "
                  + ", ".join(f"{counts[v]} {v}" for v in VERDICTS if v in counts)
                  + f"): paired by trial and seed; regressed when the bootstrap 95% interval "
                  f"of the mean paired difference lies above {self.rel:g} x the baseline "
                  f"mean + {self.floor:g}, or on a new failure.", ""]
        shown = notable(acc)
        lines += [markdown_table(shown), ""] if len(shown) else ["Every cell unchanged.", ""]
        lines += [f"Speed: regressed when a method's time ratio (lower quartile of seconds over "
                  f"that of ref_seconds) grew beyond x{1 + self.speed:g} against the "
                  f"baseline (median over its cells; x{1 + self.speed_long:g} for methods "
                  f"whose time ratio is {LONG:g} or more).", ""]
        lines += [markdown_table(speed)] if len(speed) else ["No timings compared."]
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
          resamples: int = stats.RESAMPLES,
          seed: int = stats.SEED) -> Verdict:
    """Compare results table `current` with `baseline` (read_baseline), cell by cell and
    trial by trial (see the module docstring)."""
    check_thresholds(rel=rel, floor=floor, speed=speed, speed_long=speed_long)
    base = check_baseline(baseline.table)
    rows = (_accuracy(trial_table(current), base[base["metric"] != TIME_RATIO], rel, floor,
                      resamples, seed)
            + _speed(current, base, speed, speed_long, resamples, seed))
    table = pd.DataFrame(rows, columns=list(VERDICT_COLUMNS))
    notes = []
    if current["ref_seconds"].isna().all():
        notes.append("the current results have no ref_seconds: speed not checked")
    for r in table[table["verdict"] == "not comparable"].itertuples():
        notes.append(f"{r.method} on {r.dataset}: not comparable (its trials, seeds or "
                     "metric differ from the baseline's); rewrite the baseline on purpose")
    return Verdict(table, rel, floor, speed, speed_long, notes)


def load_verdict(folder: str | Path) -> pd.DataFrame | None:
    """The regression.csv of a run folder (written by Verdict.write), or None."""
    path = Path(folder) / "regression.csv"
    if not path.is_file():
        return None
    try:
        return pd.read_csv(path, dtype={"method": str, "dataset": str, "metric": str,
                                        "verdict": str}, keep_default_na=False,
                           na_values={c: [""] for c in VERDICT_COLUMNS[4:]})
    except (OSError, UnicodeDecodeError, pd.errors.ParserError) as exc:
        raise InputError(f"{path}: cannot read a regression table ({exc})") from None
