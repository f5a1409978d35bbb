"""The map (suite=map): which method wins at every grid point, and by how much.

A grid point is one dataset of the results (the `grid` generator at one choice of
motion, depth_ratio, offset, noise and missing, read from its dataset_params). At each,
every method ran on the same seeded trials, and so did COLMAP's bound (colmap with
mode=bound: bundle adjustment from the truth, the maximum-likelihood ceiling). Per grid
point and method (map.csv, COLUMNS):

- mean, ci_low, ci_high: the mean shape_rms_mirror over the trials and its bootstrap 95%
  interval, a failed trial counting as an infinite error (reports.stats);
- ml_ratio: the mean over the trials of the method's shape_rms_mirror over the bound's
  shape_rms on the same trial (what `ml_bound=true` adds to each record; here the bound
  runs once per trial, as its own cells, instead of once per method);
- verdict: `best` for the method with the lowest mean (fewest failures first, then the
  lowest mean), exactly one per grid point where any method gave a shape; every other
  method by the paired bootstrap interval (at LEVEL) of its difference to the best on
  the shared trials (reports.compare) and the minimum effect e = RELATIVE x the best's
  mean + FLOOR (decide): `equivalent` (the interval within +-e), else `worse` (the
  interval above 0), else `inconclusive`; `failed` when no trial of the method gave a
  shape; `unrecovered` instead of `inconclusive` where no method recovers the shape (the
  best's 95% interval of its mean above UNRECOVERED: which method is best there says
  little, and no number of trials changes that). A map run adds trials to a grid point
  while a verdict there is open and could be settled by its last look (bench.looks,
  open_verdicts).

The pictures (map.html): the winner maps (the best method per grid point over two axes,
small multiples over the others; lighter and hatched where another method is
equivalent, the letters naming them; dotted where no method recovers the shape), and
heat maps of each method's ml_ratio, failure rate and share of grid points left
inconclusive.
"""
from __future__ import annotations

import base64
import io
import itertools
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from bench.types import InputError
from reports import stats
from reports.compare import paired_parts
from reports.map.multiples import Multiples, cell_width
from reports.pages.plots import DPI, PNG
from reports.results import load_results

AXES = ("motion", "depth_ratio", "offset", "noise", "missing")
COLUMNS = [*AXES, "method", "trials", "failed", "mean", "ci_low", "ci_high", "diff",
           "diff_low", "diff_high", "min_effect", "ml_ratio", "verdict"]
METRIC = "shape_rms_mirror"
RELATIVE = 0.05
FLOOR = 0.0002
#: The error rate of a verdict (worse or equivalent where it is not so) that the map keeps:
#: a run may look at a grid point's trials up to LOOKS times (suite.looks, bench.looks),
#: so each difference interval is at LEVEL = 1 - ALPHA / LOOKS (a union bound: the chance
#: that any of the looks' intervals misses the true difference is at most ALPHA).
ALPHA = 0.05
#: A best mean shape_rms_mirror above this (units of the object's RMS radius) is no
#: shape: an aligned random shape is about 1 away.
UNRECOVERED = 0.3
LOOKS = 3
LEVEL = 1 - ALPHA / LOOKS
#: The bootstrap draws this many values at a time (samples x trials x resamples).
CHUNK = 4_000_000
MAP_FILE = "map.csv"
HTML_FILE = "map.html"
#: The winner maps' axis pairs (x, y); the other axes become the small multiples.
PAIRS = (("depth_ratio", "offset"), ("depth_ratio", "noise"), ("depth_ratio", "missing"))
#: One letter per method in the winner maps (others: their first letter).
LETTERS = {"orthographic": "O", "weak": "W", "para": "P", "symmetric": "S",
           "affine_iterative": "I", "colmap": "C"}
#: A winner map's cell where others are equivalent: the best's colour at this opacity.
LIGHT = 0.45
COLORS = ("tab:brown", "tab:orange", "tab:green", "tab:purple", "tab:blue", "tab:red",
          "tab:pink", "tab:olive", "tab:cyan", "tab:gray")


def _params(df: pd.DataFrame, column: str) -> list[dict]:
    """The parsed JSON of `column` per row (parsed once per distinct text)."""
    parsed = {text: json.loads(text) if text else {} for text in df[column].unique()}
    return [parsed[text] for text in df[column]]


def bound_rows(df: pd.DataFrame) -> pd.Series:
    """The rows of COLMAP's bound (a colmap method with mode=bound), judged once per
    distinct method and method_params."""
    first = df.drop_duplicates(["method", "method_params"])
    out = pd.Series(False, index=df.index)
    for m, text, p in zip(first["method"].tolist(), first["method_params"].tolist(),
                          _params(first, "method_params")):
        if is_bound(m, p):
            out |= (df["method"] == m) & (df["method_params"] == text)
    return out


def is_bound(method: str, params: dict) -> bool:
    """Whether a method label and its parameters are COLMAP's bound (colmap, mode=bound)."""
    return params.get("mode") == "bound" and method.split("[", 1)[0] == "colmap"


def grid_points(df: pd.DataFrame) -> pd.DataFrame:
    """One row per dataset of the results: the dataset label and its grid axes."""
    first = df.drop_duplicates("dataset")
    params = _params(first, "dataset_params")
    lacking = [a for a in AXES if any(a not in p for p in params)]
    if lacking:
        raise InputError(f"the results have datasets without {', '.join(lacking)}: not a map "
                         "run (python -m bench suite=map)")
    return pd.DataFrame([{"dataset": d, **{a: p[a] for a in AXES}}
                         for d, p in zip(first["dataset"], params)])


def _values(rows: pd.DataFrame, metric: str) -> pd.DataFrame:
    """dataset, method, trial, seed, value (inf when failed) of the non-skipped rows that
    have a score or failed."""
    rows = rows[rows["status"] != "skipped"]
    value = np.where(rows["status"] == "failed", np.inf, rows[metric].to_numpy(np.float64))
    out = rows[["dataset", "method", "trial", "seed"]].assign(value=value)
    out = out[~np.isnan(out["value"])]
    dup = out.duplicated(["dataset", "method", "trial", "seed"])
    if dup.any():
        r = out[dup].iloc[0]
        raise InputError(f"{r['method']} on {r['dataset']} has trial {r['trial']:g} twice; "
                         "a map is made of one run")
    return out


def pair(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The paired differences a - b over the trials both have (NaN: no trial), as (c, f)
    parts (reports.stats)."""
    shared = ~np.isnan(a) & ~np.isnan(b)
    return paired_parts(a[shared], b[shared])


def _intervals(samples: list[tuple[np.ndarray, np.ndarray]], resamples: int,
               seed: int, level: float = 0.95) -> list[tuple[float, float]]:
    """The bootstrap interval (at `level`, expanded for the sample's size:
    stats.expanded_level) of the mean of each (c, f) sample, each as stats.mean_ci of it
    alone; the samples of one length are drawn together, CHUNK values at a time."""
    out = [(np.nan, np.nan)] * len(samples)
    lengths = np.array([len(c) for c, _ in samples], dtype=int)
    for n in np.unique(lengths[lengths > 0]):
        ks = np.flatnonzero(lengths == n)
        size = max(1, CHUNK // (n * resamples))
        for chunk in (ks[i:i + size] for i in range(0, len(ks), size)):
            c = np.stack([samples[k][0] for k in chunk])
            f = np.stack([samples[k][1] for k in chunk])
            low, high = stats.mean_ci([(c, f)], stats.expanded_level(level, n),
                                      resamples, seed)
            for k, lo, hi in zip(chunk, low, high):
                out[k] = (float(lo), float(hi))
    return out


def decide(low: float, high: float, min_effect: float) -> str:
    """The verdict of a - b from its interval [low, high]: `equivalent` when it lies within
    +-min_effect, else `worse` (a above b) or `better` when it excludes 0, else
    `inconclusive`. Unlike reports.compare.verdict, which asks for the whole interval
    beyond +-min_effect, every difference is settled once the interval is narrower than
    min_effect (a difference near min_effect never is by that rule, whatever the trials);
    `worse` then says the difference is above 0, not that it reaches min_effect."""
    if -min_effect <= low and high <= min_effect:
        return "equivalent"
    if low > 0:
        return "worse"
    if high < 0:
        return "better"
    return "inconclusive"


def differences(pairs: list[tuple[np.ndarray, np.ndarray]], min_effects: list[float],
                resamples: int = stats.RESAMPLES, seed: int = stats.SEED,
                level: float = LEVEL) -> list[dict]:
    """Per paired difference a - b ((c, f) parts, from `pair`): its mean, bootstrap
    interval (at `level`) and verdict (decide) against its minimum effect."""
    out = []
    for (c, f), (low, high), e in zip(pairs, _intervals(pairs, resamples, seed, level),
                                      min_effects):
        out.append({"diff": float(stats.limit(c.sum(), f.mean())) if len(c) else np.nan,
                    "diff_low": low, "diff_high": high, "verdict": decide(low, high, e)})
    return out


def min_effect(best: np.ndarray, rel: float, floor: float) -> float:
    """The minimum effect against a method's errors (rel x their finite mean + floor)."""
    return rel * float(np.mean(best[np.isfinite(best)])) + floor


def _point(values: np.ndarray, methods: list[str], bound: np.ndarray, rel: float,
           floor: float) -> tuple[list[dict], list[tuple], list[tuple]]:
    """One grid point, values (trials, methods) (NaN: no trial) and bound (trials,) the
    bound's errors (NaN where it has none): its rows but for the bootstrap intervals, each
    method's sample as (c, f) parts, and (row, (c, f) of its difference to the best) of
    every other method that gave a shape."""
    samples = [values[~np.isnan(v), j] for j, v in enumerate(values.T)]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = values / bound[:, None]
    rows, parts = [], []
    for m, x, ratio in zip(methods, samples, ratios.T):
        ratio = ratio[np.isfinite(ratio)]
        c, f = stats.parts(x)
        parts.append((c, f))
        rows.append({"method": m, "trials": len(x), "failed": int(c.sum()),
                     "mean": stats.mean(x),
                     "ml_ratio": float(ratio.mean()) if ratio.size else np.nan,
                     "verdict": None if np.isfinite(x).any() else "failed"})
    ran = [j for j, r in enumerate(rows) if r["verdict"] is None]
    if not ran:
        return rows, parts, []
    # fewest failures first, then the lowest mean; the first of equals: the methods' order
    best = min(ran, key=lambda j: (parts[j][0].mean(), parts[j][1].mean()))
    rows[best]["verdict"] = "best"
    e = min_effect(values[:, best], rel, floor)
    for r in rows:
        r["min_effect"] = e
    return rows, parts, [(rows[j], pair(values[:, j], values[:, best])) for j in ran
                         if j != best]


def point_verdicts(values: np.ndarray, rel: float = RELATIVE, floor: float = FLOOR,
                   resamples: int = stats.RESAMPLES, seed: int = stats.SEED) -> list[str]:
    """The verdict of each method of one grid point, as map_table gives it: values
    (trials, methods) of METRIC, inf for a failed trial, NaN where a method has no trial."""
    return [r["verdict"] for r in _verdict_rows(values, rel, floor, resamples, seed)]


def _verdict_rows(values: np.ndarray, rel: float, floor: float, resamples: int,
                  seed: int) -> list[dict]:
    """point_verdicts' rows: each method's verdict, and for those judged against the best
    their interval (diff_low, diff_high) and minimum effect."""
    rows, _, against = _point(values, list(range(values.shape[1])),
                              np.full(len(values), np.nan), rel, floor)
    found = differences([d for _, d in against], [r["min_effect"] for r, _ in against],
                        resamples, seed)
    for (r, _), d in zip(against, found):
        r.update(verdict=d["verdict"], diff_low=d["diff_low"], diff_high=d["diff_high"])
    best = next((j for j, r in enumerate(rows) if r["verdict"] == "best"), None)
    low = (np.nan if best is None else
           _intervals([stats.parts(values[~np.isnan(values[:, best]), best])], resamples,
                      seed, 0.95)[0][0])
    settle(rows, low)
    return rows


def settle(rows: list[dict], best_low: float) -> None:
    """The final verdicts of one grid point's rows: an open verdict (better than the best
    cannot be) is `inconclusive`, or `unrecovered` where the best's interval lies above
    UNRECOVERED (best_low, its lower end)."""
    for r in rows:
        if r["verdict"] not in ("best", "equivalent", "worse", "failed"):
            r["verdict"] = "unrecovered" if best_low > UNRECOVERED else "inconclusive"


def could_settle(low: float, high: float, min_effect: float, trials: int, last: int) -> bool:
    """Whether an open interval [low, high] of `trials` paired trials may be settled at
    `last` trials. Narrowed about its centre as the interval of a mean narrows (by
    sqrt(trials / last)), it could be `equivalent` when its half-width is then at most the
    minimum effect (the centre moves with more trials), or `worse` when it then lies above
    0; neither, and it stays open. An interval with an infinite end (failures on one side)
    could: more trials may move its other end past 0."""
    if not (np.isfinite(low) and np.isfinite(high)):
        return True
    centre, half = (low + high) / 2, (high - low) / 2 * math.sqrt(trials / last)
    return half <= min_effect or centre - half > 0


def open_verdicts(values: np.ndarray, last: int | None = None, rel: float = RELATIVE,
                  floor: float = FLOOR) -> int:
    """How many methods of one grid point are `inconclusive` (point_verdicts; not
    `unrecovered`: more trials would not make a shape) and, with `last` (the most trials
    the point may get), could still be settled by then (could_settle)."""
    return sum(r["verdict"] == "inconclusive" and (
        last is None or could_settle(r["diff_low"], r["diff_high"], r["min_effect"],
                                     len(values), last))
        for r in _verdict_rows(values, rel, floor, stats.RESAMPLES, stats.SEED))


def point_values(df: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame, pd.Series]:
    """(the grid points, the methods' values wide: index (dataset, trial, seed), a column
    per method, inf for a failed trial, the bound's shape_rms per (dataset, trial, seed))."""
    points = grid_points(df)
    is_bound = bound_rows(df)
    if not is_bound.any():
        raise InputError("the results have no rows of COLMAP's bound (colmap, mode=bound), "
                         "which ml_ratio divides by; run python -m bench suite=map")
    values = _values(df[~is_bound], METRIC)
    bound = _values(df[is_bound], "shape_rms").set_index(["dataset", "trial", "seed"])["value"]
    wide = values.pivot(index=["dataset", "trial", "seed"], columns="method", values="value")
    wide = wide.reindex(columns=list(dict.fromkeys(values["method"])))
    return points, wide, bound.where(np.isfinite(bound))  # a failed bound: no ratio


def blocks(points: pd.DataFrame, wide: pd.DataFrame, bound: pd.Series):
    """Per grid point that has trials (point_values): the point (a row of `points`), its
    values (trials, methods) and the bound's errors (trials,), the trials in wide's order."""
    rows = wide.groupby(level="dataset", sort=False).indices
    values = wide.to_numpy(np.float64)
    bounds = bound.reindex(wide.index).to_numpy(np.float64)
    for point in points.itertuples(index=False):
        if point.dataset in rows:
            k = rows[point.dataset]
            yield point, values[k], bounds[k]


def map_table(df: pd.DataFrame, rel: float = RELATIVE, floor: float = FLOOR,
              resamples: int = stats.RESAMPLES, seed: int = stats.SEED) -> pd.DataFrame:
    """The verdict table (COLUMNS) of a map run's results: one row per grid point and
    method (the bound's rows are only the ml_ratio's denominator)."""
    if not (rel >= 0 and floor >= 0):
        raise InputError(f"minimum effect: relative {rel}, floor {floor}; give numbers >= 0")
    points, wide, bound = point_values(df)
    methods = list(wide.columns)
    rows, samples, pending, groups = [], [], [], []
    for point, values, b in blocks(points, wide, bound):
        own, parts, against = _point(values, methods, b, rel, floor)
        for r in own:
            r.update({a: getattr(point, a) for a in AXES})
        rows += own
        samples += parts
        pending += against
        groups.append(own)
    for r, (low, high) in zip(rows, _intervals(samples, resamples, seed)):
        r["ci_low"], r["ci_high"] = low, high
    found = differences([d for _, d in pending], [r["min_effect"] for r, _ in pending],
                        resamples, seed)
    for (r, _), d in zip(pending, found):
        r.update(d)
    for own in groups:
        settle(own, next((r["ci_low"] for r in own if r["verdict"] == "best"), np.nan))
    return pd.DataFrame(rows, columns=COLUMNS).sort_values(list(AXES), kind="stable",
                                                           ignore_index=True)


# --------------------------------------------------------------------------- pictures
def _letter(method: str) -> str:
    base = method.split("[", 1)[0]
    return LETTERS.get(base, base[:1].upper())


def _levels(table: pd.DataFrame, axis: str) -> list:
    values = table[axis].unique().tolist()
    return values if axis == "motion" else sorted(values)


def _panels(table: pd.DataFrame, x: str, y: str) -> tuple[str | None, list, list[str], list]:
    """The small multiples of a picture over axes x, y: (the column axis, its levels, the
    row axes, the rows' level tuples); only axes with more than one value multiply."""
    others = [a for a in AXES if a not in (x, y) and table[a].nunique() > 1]
    col = others[0] if others else None
    cols = _levels(table, col) if col else [None]
    row_axes = others[1:]
    rows = list(itertools.product(*(_levels(table, a) for a in row_axes))) or [()]
    return col, cols, row_axes, rows


def _title(col, c, row_axes, r) -> str:
    parts = ([] if col is None else [f"{col}={c}"]) + [f"{a}={v}" for a, v in zip(row_axes, r)]
    return ", ".join(parts)


def _tick(value) -> str:
    return value if isinstance(value, str) else f"{value:g}"


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, pil_kwargs=PNG)
    return buf.getvalue()


def _winners(table: pd.DataFrame) -> tuple[dict, dict, set]:
    """({grid point's axes (AXES order): its best method}, {...: the methods equivalent
    to the best}, {the points where no method recovers the shape: the best's interval
    above UNRECOVERED})."""
    best, equal, lost = {}, {}, set()
    keys = zip(*(table[a].tolist() for a in AXES))
    for key, m, v, b in zip(keys, table["method"].tolist(), table["verdict"].tolist(),
                            table["ci_low"].tolist()):
        if v == "best":
            best[key] = m
            if b > UNRECOVERED:
                lost.add(key)
        elif v == "equivalent":
            equal.setdefault(key, []).append(m)
    return best, equal, lost


def winner_figure(table: pd.DataFrame, x: str, y: str) -> Multiples:
    """The winner map over axes x (columns of each panel) and y (rows)."""
    from matplotlib.colors import to_rgb
    from matplotlib.patches import Patch

    methods = list(dict.fromkeys(table["method"]))
    color = {m: np.array(to_rgb(COLORS[i % len(COLORS)])) for i, m in enumerate(methods)}
    best, equal, lost = _winners(table)
    col, cols, row_axes, rows = _panels(table, x, y)
    xs, ys = _levels(table, x), _levels(table, y)
    fixed = {a: table[a].iloc[0] for a in AXES}  # (an axis of one level)
    titles = [_title(col, c, row_axes, r) for r in rows for c in cols]
    grid = Multiples(len(rows), len(cols), len(xs), len(ys),
                     (cell_width(0.5, len(xs), titles), 0.32), (0.55, 0.6),
                     (0.75, 0.2, 1.05, 0.75), min_width=7.0)
    centres, faces, letters, hatched, crossed, dotted = [], [], [], [], [], []
    for (i, r), (j, c) in itertools.product(enumerate(rows), enumerate(cols)):
        x0, y0 = grid.origin(i, j)
        point = {**fixed, **({} if col is None else {col: c}), **dict(zip(row_axes, r))}
        for (xi, xv), (yi, yv) in itertools.product(enumerate(xs), enumerate(ys)):
            key, at = tuple({**point, x: xv, y: yv}[a] for a in AXES), (x0 + xi, y0 + yi)
            if key not in best:
                crossed.append(at)
                continue
            m, equals = best[key], equal.get(key, [])
            centres.append(at)
            faces.append(color[m] * LIGHT + (1 - LIGHT) if equals else color[m])
            letters.append(_letter(m) + "".join(_letter(e).lower() for e in equals))
            if equals:
                hatched.append(at)
            if key in lost:
                dotted.append(at)
    grid.cells(centres, facecolors=faces, edgecolors="white", linewidths=0.5)
    grid.cells(hatched, facecolors="none", edgecolors="white", linewidths=0, hatch="//")
    grid.cells(dotted, facecolors="none", edgecolors="black", linewidths=0, hatch="..")
    grid.cells(crossed, facecolors="white", edgecolors="0.5", linewidths=0, hatch="xx")
    grid.labels(centres, letters, 7)
    grid.frames(titles, [_tick(v) for v in xs], [_tick(v) for v in ys], x, y)
    grid.fig.legend([Patch(color=color[m]) for m in methods],
                    [f"{_letter(m)} {m}" for m in methods], loc="upper center",
                    ncols=min(len(methods), 3), fontsize=8,
                    title="the best method (its letter); lighter and hatched: others "
                          "equivalent\n(their lower-case letters); dotted: no method "
                          f"recovers the shape (the best's\n95% interval above "
                          f"{UNRECOVERED:g} RMS radii); crossed: every method failed",
                    title_fontsize=8)
    return grid


def _heat_values(table: pd.DataFrame, column: str, x: str, y: str) -> pd.Series:
    """Each method's `column` per (method, motion, y, x), pooled over the other axes:
    ml_ratio's geometric mean over its positive values, the failure rate (failed trials
    over trials), or (inconclusive) the share of the grid points where it is inconclusive."""
    keys = [table[k] for k in ("method", "motion", y, x)]
    if column == "ml_ratio":
        v = table["ml_ratio"]
        return np.exp(np.log(v.where(np.isfinite(v) & (v > 0))).groupby(keys).mean())
    if column == "inconclusive":
        return (table["verdict"] == "inconclusive").groupby(keys).mean()
    sums = table[["failed", "trials"]].groupby(keys).sum()
    return (sums["failed"] / sums["trials"]).where(sums["trials"] > 0)


def heat_figure(table: pd.DataFrame, column: str, x: str = "depth_ratio",
                y: str = "noise") -> Multiples:
    """Each method's `column` (ml_ratio: geometric mean; failed: the failure rate;
    inconclusive: the share of grid points with that verdict) over axes x and y, a panel
    per method (columns) and motion (rows), pooled over the other axes."""
    from matplotlib.colors import LogNorm, Normalize

    methods = list(dict.fromkeys(table["method"]))
    motions = _levels(table, "motion")
    xs, ys = _levels(table, x), _levels(table, y)
    ratio = column == "ml_ratio"
    values = _heat_values(table, column, x, y)
    right = 1.3  # for the colour bar
    titles = [f"{m}, {motion}" for motion in motions for m in methods]
    grid = Multiples(len(motions), len(methods), len(xs), len(ys),
                     (cell_width(0.3, len(xs), titles), max(0.36, 1.45 / len(ys))),
                     (0.4, 0.45), (0.6, right, 0.3, 0.65))
    centres, shown = [], []
    for (i, motion), (j, m) in itertools.product(enumerate(motions), enumerate(methods)):
        x0, y0 = grid.origin(i, j)
        for (xi, xv), (yi, yv) in itertools.product(enumerate(xs), enumerate(ys)):
            v = values.get((m, motion, yv, xv), np.nan)
            if np.isfinite(v):
                centres.append((x0 + xi, y0 + yi))
                shown.append(v)
    shown = np.array(shown)
    faces = grid.cells(centres, array=shown, cmap="viridis" if ratio else "Reds",
                       norm=LogNorm(1.0, 10.0) if ratio else Normalize(0, 1),
                       edgecolors="face", linewidths=0.3)
    light = (shown < 3) if ratio else (shown > 0.5)  # on the dark end of the colour map
    grid.labels(centres, [f"{v:.2g}" if ratio else f"{v:.0%}" for v in shown], 5.5,
                colors=np.where(light, "white", "black").tolist())
    grid.frames(titles, [_tick(v) for v in xs], [_tick(v) for v in ys], x, y)
    width, height = grid.fig.get_size_inches()
    bar = grid.fig.add_axes((1 - (right - 0.35) / width, 0.2, 0.15 / width, 0.6))
    grid.fig.colorbar(faces, cax=bar, label={"ml_ratio": "ml_ratio (geometric mean)",
                                             "failed": "failure rate"}.get(
                                                 column, "share of grid points inconclusive"))
    return grid


# --------------------------------------------------------------------------- findings
def wins(table: pd.DataFrame) -> pd.DataFrame:
    """Per method: grid points where it is best, best or equivalent, worse, inconclusive,
    unrecovered, failed, and its median ml_ratio; as counts over the grid points."""
    counts = pd.crosstab(table["method"], table["verdict"]).reindex(
        columns=["best", "equivalent", "worse", "inconclusive", "unrecovered", "failed"],
        fill_value=0)
    out = pd.DataFrame({"method": counts.index, "best": counts["best"].to_numpy(),
                        "best_or_equivalent": (counts["best"] + counts["equivalent"]).to_numpy(),
                        **{v: counts[v].to_numpy()
                           for v in ("worse", "inconclusive", "unrecovered", "failed")}})
    ratio = table.groupby("method")["ml_ratio"]
    out["ml_ratio_median"] = ratio.median().reindex(out["method"]).to_numpy()
    out["ml_ratio_p90"] = ratio.quantile(0.9).reindex(out["method"]).to_numpy()
    order = list(dict.fromkeys(table["method"]))
    return out.set_index("method").reindex(order).reset_index()


def wins_by(table: pd.DataFrame, axis: str) -> pd.DataFrame:
    """Grid points won (best) per method and value of `axis`."""
    best = table[table["verdict"] == "best"]
    counts = pd.crosstab(best[axis], best["method"]).reindex(
        columns=list(dict.fromkeys(table["method"])), fill_value=0)
    counts = counts.reindex(_levels(table, axis), fill_value=0)
    return counts.reset_index()


# --------------------------------------------------------------------------- the page
def _html(table: pd.DataFrame, figures: list[tuple[str, bytes]], rel: float, floor: float,
          title: str) -> str:
    from html import escape

    points = table.drop_duplicates(list(AXES)).shape[0]
    trials = int(table["trials"].max()) if len(table) else 0
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>"
             f"{escape(title)}</title><style>body{{font-family:sans-serif;margin:2em;"
             "max-width:95em}table{border-collapse:collapse;font-size:.9em;margin:.5em 0 1.5em}"
             "th,td{border:1px solid #ccc;padding:.2em .6em;text-align:right}"
             "th{background:#f0f0f0}img{max-width:100%}.note{color:#555}</style></head><body>",
             f"<h1>{escape(title)}</h1>",
             f"<p class='note'>{points} grid points, up to {trials} paired trials each; "
             f"shape_rms_mirror (in the object's RMS radii), lower is better; verdicts against "
             f"the best by paired bootstrap with a minimum effect of {rel:g} x the best's mean "
             f"+ {floor:g} (see map.csv, one row per grid point and method).</p>",
             "<h2>Where each method wins</h2>",
             wins(table).to_html(index=False, border=0, float_format=lambda v: f"{v:.3g}")]
    for name, png in figures:
        data = base64.b64encode(png).decode("ascii")
        parts.append(f"<h2>{escape(name)}</h2><figure><img alt='{escape(name)}' "
                     f"src='data:image/png;base64,{data}'></figure>")
    return "\n".join(parts + ["</body></html>\n"])


def figures(table: pd.DataFrame) -> list[tuple[str, bytes]]:
    """(title, PNG) of every picture of the map."""
    out = [(f"Winner map: {x} x {y}", _png(winner_figure(table, x, y).fig)) for x, y in PAIRS
           if table[x].nunique() > 1 or table[y].nunique() > 1]
    out.append(("ml_ratio: each method's error over the ML bound's",
                _png(heat_figure(table, "ml_ratio").fig)))
    out.append(("Failure rate", _png(heat_figure(table, "failed").fig)))
    out.append(("Where a verdict stayed inconclusive (after the last look)",
                _png(heat_figure(table, "inconclusive").fig)))
    return out


def write_map(df: pd.DataFrame, folder: str | Path, rel: float = RELATIVE,
              floor: float = FLOOR, doc: str | Path | None = None) -> dict[str, Path]:
    """map.csv and map.html of a map run's results into `folder` (and the findings page
    `doc`); everything is computed before the first file is written."""
    folder = Path(folder)
    table = map_table(df, rel, floor)
    texts = {folder / MAP_FILE: table.to_csv(index=False),
             folder / HTML_FILE: _html(table, figures(table), rel, floor,
                                       f"Which camera model wins where: {folder.resolve().name}")}
    if doc is not None:
        from reports.map.findings import page, run_grid

        texts[Path(doc)] = page(df, table, rel, floor, run_grid(folder))
    folder.mkdir(parents=True, exist_ok=True)
    for path, text in texts.items():
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
    return {"csv": folder / MAP_FILE, "html": folder / HTML_FILE,
            **({} if doc is None else {"doc": Path(doc)})}


def build_map(path: str | Path, doc: str | Path | None = None,
              out: str | Path | None = None) -> dict[str, Path]:
    """map.csv and map.html (and the page `doc`) rebuilt from the results of a run or
    sweep folder, into `out` (default: that folder)."""
    path = Path(path)
    folder = Path(out) if out is not None else path if path.is_dir() else path.parent
    return write_map(load_results(path), folder, doc=doc)


