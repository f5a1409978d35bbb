"""Paired comparison of two methods (or of one method in two results tables).

Trials are paired by (dataset, trial, seed) where both sides ran (skipped trials are
not paired). A failed trial counts as an infinite error and is never dropped: with
the rule of reports.stats, a failure is worse than any finite error, a pair where
only one side failed is a loss for that side, and two failures of one pair tie. So
the mean difference (a - b) is +inf when a has more one-sided failures than b, -inf
when fewer, and the mean of the finite parts when the counts balance. The interval is
the percentile bootstrap of that mean (stratified by dataset for "overall"). All
metrics are lower-is-better, so with interval [low, high] and minimum effect e:

- better: high < -e;  worse: low > +e;
- equivalent: -e <= low and high <= +e;  inconclusive: anything else.
"""
from __future__ import annotations

import logging

import numpy as np
import pandas as pd

from bench.types import InputError
from reports import stats
from reports.results import METRICS, metric_for
from reports.tables import markdown_table
from reports.verdicts import TRIAL_KEY, pair_trials

log = logging.getLogger(__name__)

KEY = ["dataset", *TRIAL_KEY]
MIN_EFFECT = 0.005  # the default minimum effect (python -m reports compare --min-effect)
OVERALL = "overall"
COLUMNS = ["dataset", "pairs", "failed_a", "failed_b", "mean_a", "mean_b", "diff",
           "ci95_low", "ci95_high", "verdict"]


def verdict(low: float, high: float, min_effect: float) -> str:
    """better / worse / equivalent / inconclusive for interval [low, high] of a - b."""
    if high < -min_effect:
        return "better"
    if low > min_effect:
        return "worse"
    if low >= -min_effect and high <= min_effect:
        return "equivalent"
    return "inconclusive"


def _side(df: pd.DataFrame, method: str, metric: str, what: str) -> pd.DataFrame:
    """The non-skipped trials of `method`: KEY + 'value' (+inf when failed)."""
    rows = df[df["method"] == method]
    if rows.empty:
        names = ", ".join(dict.fromkeys(df["method"]))
        raise InputError(f"{what}: no method {method!r}; the table has: {names}")
    rows = rows[rows["status"] != "skipped"]
    dup = rows.duplicated(KEY, keep=False)
    if dup.any():
        first = rows[dup].iloc[0]
        raise InputError(f"{what}: method {method!r} has {int(dup.sum())} rows sharing "
                         f"(dataset, trial, seed), e.g. ({first['dataset']}, "
                         f"{first['trial']:g}, {first['seed']:g}); compare one run per side")
    value = np.where(rows["status"] == "failed", np.inf, rows[metric].to_numpy(np.float64))
    return rows[KEY].assign(value=value)


def pairs(a_rows: pd.DataFrame, b_rows: pd.DataFrame, a: str, b: str, metric: str,
          datasets: list[str] | None = None) -> pd.DataFrame:
    """The shared trials: KEY + 'a', 'b' (extended reals; ok trials with no score dropped)."""
    if metric not in METRICS:
        raise InputError(f"metric {metric!r} is not an error metric; valid: {', '.join(METRICS)}")
    sa = _side(a_rows, a, metric, "results A")
    sb = _side(b_rows, b, metric, "results B")
    joined = pair_trials(sa, sb, on=KEY)
    joined = joined.rename(columns={"value_a": "a", "value_b": "b"})
    if datasets:
        unknown = [d for d in datasets if d not in set(joined["dataset"])]
        if unknown:
            shared = ", ".join(dict.fromkeys(joined["dataset"])) or "none"
            raise InputError(f"dataset {', '.join(unknown)}: no shared trials of {a} and {b}; "
                             f"shared datasets: {shared}")
        joined = joined[joined["dataset"].isin(datasets)]
    unscored = joined["a"].isna() | joined["b"].isna()
    if unscored.any():
        log.warning("%d shared trials have no %s (not defined on %s); left out",
                    int(unscored.sum()), metric,
                    ", ".join(dict.fromkeys(joined.loc[unscored, "dataset"])))
    joined = joined[~unscored]
    if joined.empty:
        raise InputError(f"{a} and {b} share no scored trials (same dataset, trial and seed, "
                         f"not skipped, with a {metric})")
    return joined.reset_index(drop=True)


def paired_parts(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The paired differences a - b (n,) of extended reals as (c, f) parts (reports.stats):
    a failure of one side only is +-1 in c, a failure of both sides 0."""
    ca, fa = stats.parts(a)
    cb, fb = stats.parts(b)
    return ca - cb, fa - fb


def _row(name: str, groups: list[pd.DataFrame], min_effect: float, resamples: int,
         seed: int) -> dict:
    diffs = [paired_parts(g["a"].to_numpy(), g["b"].to_numpy()) for g in groups]
    low, high = stats.mean_ci(diffs, 0.95, resamples, seed)
    c = np.concatenate([d[0] for d in diffs])
    f = np.concatenate([d[1] for d in diffs])
    a = np.concatenate([g["a"].to_numpy() for g in groups])
    b = np.concatenate([g["b"].to_numpy() for g in groups])
    return {"dataset": name, "pairs": len(a), "failed_a": int(np.isinf(a).sum()),
            "failed_b": int(np.isinf(b).sum()), "mean_a": stats.mean(a),
            "mean_b": stats.mean(b), "diff": float(stats.limit(c.sum(), f.mean())),
            "ci95_low": low, "ci95_high": high, "verdict": verdict(low, high, min_effect)}


def compare(results: pd.DataFrame, a: str, b: str, *, results_b: pd.DataFrame | None = None,
            metric: str = "shape_rms_mirror", min_effect: float = MIN_EFFECT,
            datasets: list[str] | None = None, resamples: int = stats.RESAMPLES,
            seed: int = stats.SEED) -> pd.DataFrame:
    """Compare method `a` of `results` with method `b` of `results_b` (default: the same
    table), per dataset and overall; one row each (COLUMNS), diff = mean of a - b."""
    if not min_effect >= 0:
        raise InputError(f"min_effect: {min_effect}; give a number >= 0")
    joined = pairs(results, results if results_b is None else results_b, a, b, metric,
                   datasets)
    groups = [g for _, g in joined.groupby("dataset", sort=False)]
    rows = [_row(g["dataset"].iloc[0], [g], min_effect, resamples, seed) for g in groups]
    if len(groups) > 1:
        rows.append(_row(OVERALL, groups, min_effect, resamples, seed))
    return pd.DataFrame(rows, columns=COLUMNS)


def comparison_markdown(result: pd.DataFrame, a: str, b: str, metric: str,
                        min_effect: float) -> str:
    """A heading line and the Markdown table of a compare() result."""
    head = (f"**{a}** vs **{b}**: {metric}, lower is better; diff = mean of (a - b) over "
            f"paired trials, failures count as inf; 95% bootstrap interval; "
            f"minimum effect {min_effect:g}")
    return head + "\n\n" + markdown_table(result) + "\n"


def of_two_methods(results: pd.DataFrame) -> dict | None:
    """The comparison `python -m reports compare` gives for a table of exactly two methods
    (a comparison sweep, `-m method=A,B`), on the table's main metric (results.metric_for)
    with the default minimum effect: {"a", "b", "metric", "table"}; None for another
    number of methods, or when no trials pair."""
    methods = list(dict.fromkeys(results["method"]))
    if len(methods) != 2:
        return None
    metric = metric_for(results)
    try:
        table = compare(results, *methods, metric=metric)
    except InputError as exc:
        log.info("no paired comparison in the report: %s", exc)
        return None
    return {"a": methods[0], "b": methods[1], "metric": metric, "table": table}
