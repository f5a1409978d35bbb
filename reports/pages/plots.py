"""Plots of a results table (matplotlib, object interface: no pyplot state, Agg output).

- the error distribution per method, one figure per dataset (box plot of the finite
  errors with the trials as points; failures counted in the method's label); a table of
  more than MAX_DISTRIBUTIONS datasets gets one figure per dataset config instead, its
  datasets pooled (Hopkins 155's 420 sequence bodies: one figure, not 420);
- the error against every swept parameter, i.e. a key of the method_params or
  dataset_params JSON whose value differs between rows of the same method and dataset
  config (`-m dataset.noise=0.5,1,2`; not `frames` differing between two generators):
  mean and bootstrap 95% interval per value, one line per method / dataset combination,
  at most MAX_SERIES lines (a plot of more is left out: the summary has every number).

Each figure is laid out by fixed margins rather than a layout engine, which would draw it
twice, and written as a PNG with light compression: a figure costs about 0.1 s.
"""
from __future__ import annotations

import json
import logging
import re
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.ticker import LogFormatter

from reports import stats
from reports.results import errors, metric_for

log = logging.getLogger(__name__)

PARAM_KINDS = ("method", "dataset")
#: A ratio max / min beyond which an axis of positive values is drawn logarithmic.
LOG_RATIO = 20.0
#: More datasets than this: one distribution figure per dataset config (datasets pooled).
MAX_DISTRIBUTIONS = 30
#: A sweep plot of more lines than this is not drawn.
MAX_SERIES = 12
DPI = 100
#: PNG options: zlib level 1 writes these flat-coloured plots 3-4 times faster than the
#: default 6, for files about a third larger.
PNG = {"compress_level": 1}


class Plot(NamedTuple):
    """A written plot; `dataset` is set for a distribution plot, None for a sweep plot."""

    title: str
    path: Path
    dataset: str | None = None


def base_name(label: str) -> str:
    """The config name of a label: 'para[f=300]' -> 'para'."""
    return label.split("[", 1)[0]


def params_frame(df: pd.DataFrame) -> pd.DataFrame:
    """The method and dataset parameters as columns 'method.<key>' / 'dataset.<key>'.

    Values are kept as parsed from the JSON (numbers, strings, ...); missing as None.
    """
    columns = {}
    for kind in PARAM_KINDS:
        col = f"{kind}_params"
        if col not in df.columns:
            continue
        parsed = [json.loads(text) if isinstance(text, str) and text else {} for text in df[col]]
        for key in sorted({k for p in parsed for k in p}):
            columns[f"{kind}.{key}"] = [p.get(key) for p in parsed]
    return pd.DataFrame(columns, index=df.index, dtype=object)  # keeps None, ints as ints


def _numeric(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def varying(params: pd.DataFrame) -> list[str]:
    """Parameters whose value differs between the rows that have them."""
    return [c for c in params
            if len({json.dumps(v) for v in params[c] if v is not None}) > 1]


def swept_parameters(df: pd.DataFrame, params: pd.DataFrame | None = None) -> list[str]:
    """Numeric parameters whose value differs between rows of the same method and dataset
    config (the x axis of a sweep plot). `params`: params_frame(df), if already made."""
    params = params_frame(df) if params is None else params
    configs = df["method"].map(base_name) + "\0" + df["dataset"].map(base_name)
    out = []
    for c in params:
        values = [(k, json.dumps(v)) for k, v in zip(configs, params[c]) if v is not None]
        seen: dict[str, str] = {}
        if (all(_numeric(v) for v in params[c] if v is not None)
                and any(seen.setdefault(k, v) != v for k, v in values)):
            out.append(c)
    return out


def _series_labels(df: pd.DataFrame, params: pd.DataFrame, param: str) -> pd.Series:
    """'method / dataset' with the other varying parameters in brackets."""
    others = [c for c in varying(params) if c != param]
    columns = {c: params[c].tolist() for c in others}
    names = {kind: [base_name(v) for v in df[kind]] for kind in PARAM_KINDS}
    labels = []
    for i in range(len(df)):
        parts = []
        for kind in PARAM_KINDS:
            keys = [f"{c.split('.', 1)[1]}={columns[c][i]}" for c in others
                    if c.startswith(kind + ".") and columns[c][i] is not None]
            name = names[kind][i]
            parts.append(f"{name}[{','.join(keys)}]" if keys else name)
        labels.append(" / ".join(parts))
    return pd.Series(labels, index=df.index)


def _margins(fig: Figure, left: float = 0.75, right: float = 0.2, top: float = 0.35,
             bottom: float = 0.55) -> None:
    """Fixed margins in inches (a layout engine would draw the figure twice)."""
    width, height = fig.get_size_inches()
    fig.subplots_adjust(left=left / width, right=1 - right / width, top=1 - top / height,
                        bottom=bottom / height)


class PlainLog(LogFormatter):
    """A log axis's labels as plain numbers (0.03, 0.1, 2) where LogFormatter puts one: the
    default form, 10^-2 in mathtext, is parsed anew for every figure, a quarter of the
    drawing of a plot with a log axis."""

    def __call__(self, x, pos=None):
        return f"{x:g}" if super().__call__(x, pos) else ""


def log_axis(ax, which: str) -> None:
    """Make the x or y axis of `ax` logarithmic, labelled by PlainLog."""
    getattr(ax, f"set_{which}scale")("log")
    axis = getattr(ax, f"{which}axis")
    axis.set_major_formatter(PlainLog())
    axis.set_minor_formatter(PlainLog(labelOnlyBase=False))


def _log_scale(values: np.ndarray) -> bool:
    v = values[np.isfinite(values)]
    return v.size > 1 and v.min() > 0 and v.max() / v.min() > LOG_RATIO


def distribution_plot(rows: pd.DataFrame, metric: str, title: str, path: Path) -> Path:
    """Box and strip plot of `metric` per method for one dataset's rows; writes `path`."""
    fig = Figure(figsize=(max(5.0, 1.1 * rows["method"].nunique() + 1.5), 3.6))
    ax = fig.subplots()
    jitter = np.random.default_rng(0)  # fixed, so that a rebuilt plot is identical
    labels, everything, at = [], [], []
    for i, (method, cell) in enumerate(rows.groupby("method", sort=False)):
        x = errors(cell, metric)
        finite = x[np.isfinite(x)]
        failed = int(np.isinf(x).sum())
        labels.append(method + (f"\n{failed} failed" if failed else ""))
        everything.append(finite)
        if finite.size:
            at.append(i)
    if at:  # one box plot and one strip of points for all methods: each call costs
        ax.boxplot([everything[i] for i in at], positions=at, widths=0.5, showfliers=False)
        ax.plot(np.concatenate([i + jitter.uniform(-0.15, 0.15, everything[i].size)
                                for i in at]),
                np.concatenate([everything[i] for i in at]), ".", color="tab:blue",
                alpha=0.5, markersize=4)
    rotate = len(labels) > 4
    ax.set_xticks(range(len(labels)), labels, rotation=30 if rotate else 0)
    ax.set_ylabel(metric)
    ax.set_title(title, fontsize=10)
    if everything and _log_scale(np.concatenate(everything)):
        log_axis(ax, "y")
    ax.grid(axis="y", alpha=0.3)
    longest = max((len(label.split("\n")[0]) for label in labels), default=0)
    _margins(fig, left=0.95, bottom=(0.15 + 0.04 * longest if rotate else 0.45)
             + (0.18 if any("\n" in label for label in labels) else 0.0))
    fig.savefig(path, dpi=DPI, pil_kwargs=PNG)
    return path


def sweep_plot(df: pd.DataFrame, param: str, path: Path,
               params: pd.DataFrame | None = None) -> Path | None:
    """Mean `metric` with bootstrap 95% interval against parameter `param`
    ('dataset.noise', 'method.f', ...); a mean that is inf (failures) is drawn as an x
    on the top edge, an interval reaching inf as a bar up to the edge. None (and no
    file) when no trial has a score or there would be more than MAX_SERIES lines.
    `params`: params_frame(df), if already made."""
    params = params_frame(df) if params is None else params
    have = params[param].notna()
    rows, params = df[have], params[have]
    metric = metric_for(rows)
    x = params[param].astype(np.float64)
    series = _series_labels(rows, params, param)
    if series.nunique() > MAX_SERIES:
        log.info("no plot against %s: %d lines (at most %d)", param, series.nunique(),
                 MAX_SERIES)
        return None
    points = []
    for label in series.unique():
        for value in np.sort(x[series == label].unique()):
            d = stats.describe(errors(rows[(series == label) & (x == value)], metric))
            points.append({"series": label, "x": value, **d})
    table = pd.DataFrame(points, columns=["series", "x", "mean", "ci95_low", "ci95_high"])
    table = table.dropna(subset=["mean"])  # no scored trial at that value
    if table.empty:
        return None
    finite = table[["mean", "ci95_low", "ci95_high"]].to_numpy().ravel()
    finite = finite[np.isfinite(finite)]
    log_y = _log_scale(finite)
    top = (finite.max() * 1.5 if log_y else finite.max() * 1.1) if finite.size else 1.0

    rows_of_legend = -(-table["series"].nunique() // 2)
    fig = Figure(figsize=(6.4, 4.0 + 0.2 * rows_of_legend))
    ax = fig.subplots()
    for label, s in table.groupby("series", sort=False):
        ok = np.isfinite(s["mean"])
        high = np.minimum(s["ci95_high"][ok], top)
        bars = ax.errorbar(s["x"][ok], s["mean"][ok], capsize=3, marker="o", label=label,
                           # clipped at 0: a one-trial interval may miss its mean by an ulp
                           yerr=np.maximum([s["mean"][ok] - s["ci95_low"][ok],
                                            high - s["mean"][ok]], 0.0))
        if (~ok).any():
            ax.plot(s["x"][~ok], np.full((~ok).sum(), top), "x", markersize=9,
                    color=bars[0].get_color(), clip_on=False)
    if log_y:
        log_axis(ax, "y")
    ax.set_ylim(top=top)
    xs = x.to_numpy()
    if xs.min() > 0 and xs.max() / xs.min() > LOG_RATIO:
        log_axis(ax, "x")
    ax.set_xlabel(param)
    ax.set_ylabel(f"{metric} (mean, 95% interval)")
    ax.set_title(f"{metric} against {param} (x on the top edge: failures, mean inf)",
                 fontsize=9)
    ax.grid(alpha=0.3)
    fig.legend(loc="lower center", ncols=2, fontsize=7)  # below: many series fit
    _margins(fig, left=0.95, bottom=0.6 + 0.15 * rows_of_legend)
    fig.savefig(path, dpi=DPI, pil_kwargs=PNG)
    return path


def slug(text: str) -> str:
    """A file-name-safe form of a label: 'christy[D=3]' -> 'christy_D_3'."""
    return re.sub(r"[^A-Za-z0-9.-]+", "_", text).strip("_") or "x"


def write_plots(df: pd.DataFrame, folder: str | Path) -> list[Plot]:
    """Write every plot of a results table as PNG into `folder`."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    plots = []
    scored = df[df["status"] != "skipped"]
    groups = list(scored.groupby("dataset", sort=False))
    if len(groups) > MAX_DISTRIBUTIONS:  # pooled: one figure per dataset config
        first = {}
        for dataset, _ in groups:
            first.setdefault(base_name(dataset), dataset)
        groups = [(first[name], rows) for name, rows in
                  scored.groupby(scored["dataset"].map(base_name), sort=False)]
    for dataset, rows in groups:
        metric = metric_for(rows)
        pooled = rows["dataset"].nunique()
        name = base_name(dataset) if pooled > 1 else dataset
        title = f"{name}{f' ({pooled} datasets pooled)' if pooled > 1 else ''}: {metric} per method"
        path = distribution_plot(rows, metric, title, folder / f"dist-{slug(name)}.png")
        plots.append(Plot(title, path, dataset))
    params = params_frame(scored)
    for param in swept_parameters(scored, params):
        path = sweep_plot(scored, param, folder / f"sweep-{slug(param)}.png", params)
        if path is not None:
            plots.append(Plot(f"error against {param}", path))
    log.debug("%d plots written to %s", len(plots), folder)
    return plots
