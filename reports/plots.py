"""Plots of a results table (matplotlib, object interface: no pyplot state, Agg output).

- the error distribution per method, one figure per dataset (box plot of the finite
  errors with the trials as points; failures counted in the method's label);
- the error against every swept parameter, i.e. a key of the method_params or
  dataset_params JSON whose value differs between rows: mean and bootstrap 95%
  interval per value, one line per method / dataset combination.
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

from reports import stats
from reports.results import errors, metric_for

log = logging.getLogger(__name__)

PARAM_KINDS = ("method", "dataset")
#: A ratio max / min beyond which an axis of positive values is drawn logarithmic.
LOG_RATIO = 20.0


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


def swept_parameters(df: pd.DataFrame) -> list[str]:
    """Varying parameters with numeric values (the x axis of a sweep plot)."""
    params = params_frame(df)
    return [c for c in varying(params)
            if all(_numeric(v) for v in params[c] if v is not None)]


def _series_labels(df: pd.DataFrame, params: pd.DataFrame, param: str) -> pd.Series:
    """'method / dataset' with the other varying parameters in brackets."""
    others = [c for c in varying(params) if c != param]

    def label(i) -> str:
        parts = []
        for kind in PARAM_KINDS:
            keys = [f"{c.split('.', 1)[1]}={params.at[i, c]}" for c in others
                    if c.startswith(kind + ".") and params.at[i, c] is not None]
            name = base_name(df.at[i, kind])
            parts.append(f"{name}[{','.join(keys)}]" if keys else name)
        return " / ".join(parts)

    return pd.Series([label(i) for i in df.index], index=df.index)


def _log_scale(values: np.ndarray) -> bool:
    v = values[np.isfinite(values)]
    return v.size > 1 and v.min() > 0 and v.max() / v.min() > LOG_RATIO


def distribution_plot(rows: pd.DataFrame, metric: str, title: str, path: Path) -> Path:
    """Box and strip plot of `metric` per method for one dataset's rows; writes `path`."""
    fig = Figure(figsize=(max(5.0, 1.1 * rows["method"].nunique() + 1.5), 3.6),
                 layout="constrained")
    ax = fig.subplots()
    jitter = np.random.default_rng(0)  # fixed, so that a rebuilt plot is identical
    labels, everything = [], []
    for i, (method, cell) in enumerate(rows.groupby("method", sort=False)):
        x = errors(cell, metric)
        finite = x[np.isfinite(x)]
        failed = int(np.isinf(x).sum())
        labels.append(method + (f"\n{failed} failed" if failed else ""))
        everything.append(finite)
        if finite.size:
            ax.boxplot([finite], positions=[i], widths=0.5, showfliers=False)
            ax.plot(i + jitter.uniform(-0.15, 0.15, finite.size), finite, ".",
                    color="tab:blue", alpha=0.5, markersize=4)
    ax.set_xticks(range(len(labels)), labels, rotation=30 if len(labels) > 4 else 0)
    ax.set_ylabel(metric)
    ax.set_title(title, fontsize=10)
    if everything and _log_scale(np.concatenate(everything)):
        ax.set_yscale("log")
    ax.grid(axis="y", alpha=0.3)
    fig.savefig(path, dpi=100)
    return path


def sweep_plot(df: pd.DataFrame, param: str, path: Path) -> Path | None:
    """Mean `metric` with bootstrap 95% interval against parameter `param`
    ('dataset.noise', 'method.f', ...); a mean that is inf (failures) is drawn as an x
    on the top edge, an interval reaching inf as a bar up to the edge. None (and no
    file) when no trial has a score."""
    params = params_frame(df)
    have = params[param].notna()
    rows, params = df[have], params[have]
    metric = metric_for(rows)
    x = params[param].astype(np.float64)
    series = _series_labels(rows, params, param)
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
    fig = Figure(figsize=(6.4, 4.0 + 0.2 * rows_of_legend), layout="constrained")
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
        ax.set_yscale("log")
    ax.set_ylim(top=top)
    xs = x.to_numpy()
    if xs.min() > 0 and xs.max() / xs.min() > LOG_RATIO:
        ax.set_xscale("log")
    ax.set_xlabel(param)
    ax.set_ylabel(f"{metric} (mean, 95% interval)")
    ax.set_title(f"{metric} against {param} (x on the top edge: failures, mean inf)",
                 fontsize=9)
    ax.grid(alpha=0.3)
    fig.legend(loc="outside lower center", ncols=2, fontsize=7)  # below: many series fit
    fig.savefig(path, dpi=100)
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
    for dataset, rows in scored.groupby("dataset", sort=False):
        metric = metric_for(rows)
        title = f"{dataset}: {metric} per method"
        path = distribution_plot(rows, metric, title, folder / f"dist-{slug(dataset)}.png")
        plots.append(Plot(title, path, dataset))
    for param in swept_parameters(scored):
        path = sweep_plot(scored, param, folder / f"sweep-{slug(param)}.png")
        if path is not None:
            plots.append(Plot(f"error against {param}", path))
    log.debug("%d plots written to %s", len(plots), folder)
    return plots
