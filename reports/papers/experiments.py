"""The two papers' experiments as tables and figures, from a suite's results table.

- `kanatani2007`: Kanatani, Sugaya and Ackermann (2007), Fig. 5: shape_rms_mirror of weak
  perspective, paraperspective at an assumed focal length f, and the symmetric affine
  camera, against 1/f, one panel per sequence.
- `christy1996`: Christy and Horaud (1996), Figs. 2-5: mean and maximum error, mean
  iterations, convergence rate and rate of correct reversal against the relative
  distance D, per motion, for paraperspective factorization and the affine iterations.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from reports import stats
from reports.pages.plots import base_name, params_frame
from reports.results import errors

METRIC = "shape_rms_mirror"
KINDS = ("kanatani2007", "christy1996")  # the paper experiments, as `paper:` of a suite


def _cell_stats(rows: pd.DataFrame) -> dict:
    x = errors(rows, METRIC)
    d = stats.describe(x)
    finite = x[np.isfinite(x)]
    d["max"] = float(x.max()) if len(x) else np.nan
    d["trials"] = len(x)
    d["failed"] = int(np.isinf(x).sum())
    d["finite_max"] = float(finite.max()) if len(finite) else np.nan
    return d


def kanatani_table(df: pd.DataFrame) -> pd.DataFrame:
    """One row per sequence: mean error of weak, symmetric, para at every f, the best
    para, and symmetric / best para."""
    p = params_frame(df)
    df = df.assign(base=df["method"].map(base_name), f=p.get("method.f"),
                   seq=df["dataset"].map(base_name))
    rows = []
    for seq, g in df.groupby("seq", sort=False):
        row = {"dataset": seq}
        for name in ("weak", "symmetric"):
            sel = g[g["base"] == name]
            row[name] = _cell_stats(sel)["mean"] if len(sel) else np.nan
        paras = g[(g["base"] == "para") & g["f"].notna()]
        best = np.inf
        for f, sel in sorted(paras.groupby("f"), key=lambda kv: float(kv[0])):
            row[f"para f={float(f):g}"] = m = _cell_stats(sel)["mean"]
            best = min(best, m)
        row["best para"] = best if np.isfinite(best) else np.nan
        row["symmetric / best para"] = row["symmetric"] / row["best para"]
        rows.append(row)
    return pd.DataFrame(rows)


def kanatani_figure(df: pd.DataFrame, path: Path) -> Path:
    """Fig. 5: error against 1/f (para) with weak and symmetric as flat bands."""
    p = params_frame(df)
    df = df.assign(base=df["method"].map(base_name), f=p.get("method.f"),
                   seq=df["dataset"].map(base_name))
    seqs = list(dict.fromkeys(df["seq"]))
    fig = Figure(figsize=(4.0 * len(seqs), 3.4), layout="constrained")
    axes = fig.subplots(1, len(seqs), squeeze=False)[0]
    for ax, seq in zip(axes, seqs):
        g = df[df["seq"] == seq]
        paras = g[(g["base"] == "para") & g["f"].notna()]
        pts = sorted((1.0 / float(f), _cell_stats(sel)) for f, sel in paras.groupby("f"))
        if pts:
            x = np.array([q for q, _ in pts])
            ax.errorbar(x, [s["mean"] for _, s in pts],
                        yerr=np.abs(np.array([[s["mean"] - s["ci95_low"],
                                               s["ci95_high"] - s["mean"]] for _, s in pts]).T),
                        marker="o", lw=1, capsize=2, label="para (assumed f)")
            xr = (x.min() * 0.9, x.max() * 1.1)
        else:
            xr = (0, 1)
        for name, style in (("weak", "--"), ("symmetric", "-")):
            sel = g[g["base"] == name]
            if len(sel):
                s = _cell_stats(sel)
                ax.hlines(s["mean"], *xr, linestyles=style, lw=2 if name == "symmetric" else 1,
                          colors="k" if name == "symmetric" else "gray", label=name)
                ax.axhspan(s["ci95_low"], s["ci95_high"], color="gray", alpha=0.15)
        ax.set_title(seq)
        ax.set_xlabel("1 / f  (1/px)")
        ax.set_ylabel(METRIC)
        ax.legend(fontsize=7)
    fig.savefig(path, dpi=90)
    return path


def christy_table(df: pd.DataFrame) -> pd.DataFrame:
    """Per motion, D and method: mean and max error, mean iterations, convergence rate,
    rate of correct reversal (mirror_ok)."""
    p = params_frame(df)
    df = df.assign(D=p.get("dataset.D"), motion=p.get("dataset.motion"))
    rows = []
    for (motion, D, method), g in df.groupby(["motion", "D", "method"], sort=True):
        s = _cell_stats(g)
        ok = g[g["status"] == "ok"]
        rows.append({"motion": motion, "D": float(D), "method": method, "trials": s["trials"],
                     "mean": s["mean"], "max": s["max"],
                     "iterations": ok["iterations"].mean(),
                     "converged": ok["converged"].mean(),
                     "reversal_ok": ok["mirror_ok"].mean()})
    return pd.DataFrame(rows)


def christy_figure(table: pd.DataFrame, path: Path) -> Path:
    """Figs. 2-5: mean error, max error, iterations and convergence rate against D."""
    motions = list(dict.fromkeys(table["motion"]))
    cols = (("mean", "mean error"), ("max", "max error"), ("iterations", "mean iterations"),
            ("converged", "convergence rate"), ("reversal_ok", "correct reversal"))
    fig = Figure(figsize=(3.2 * len(cols), 3.0 * len(motions)), layout="constrained")
    axes = fig.subplots(len(motions), len(cols), squeeze=False)
    for r, motion in enumerate(motions):
        t = table[table["motion"] == motion]
        for c, (col, name) in enumerate(cols):
            ax = axes[r, c]
            for method, g in t.groupby("method", sort=False):
                if g[col].notna().any():
                    ax.plot(g["D"], g[col], marker="o", lw=1, label=method)
            ax.set_title(f"{name} ({motion})", fontsize=9)
            ax.set_xlabel("relative distance D")
            if col in ("mean", "max"):
                ax.set_yscale("log")
            ax.legend(fontsize=6)
    fig.savefig(path, dpi=90)
    return path


def write_paper(kind: str, df: pd.DataFrame, folder: Path) -> dict[str, Path]:
    """Write the tables (.md, .csv) and the figure (.png) of experiment `kind`; the real-data
    suite hopkins155 (reports.leaderboard.hopkins) has a table and no figure."""
    from reports.leaderboard import hopkins

    folder = Path(folder)
    fig = text = None
    if kind in hopkins.TABLES:
        table = hopkins.TABLES[kind](df)
        text = hopkins.markdown(table)
    elif kind == "kanatani2007":
        table = kanatani_table(df)
        fig = kanatani_figure(df, folder / f"{kind}.png")
    elif kind == "christy1996":
        table = christy_table(df)
        fig = christy_figure(table, folder / f"{kind}.png")
    else:
        raise ValueError(f"unknown paper experiment {kind!r}; valid: "
                         f"{', '.join(KINDS + tuple(hopkins.TABLES))}")
    md = folder / f"{kind}.md"
    md.write_text(text or table.to_markdown(index=False, floatfmt=".4g") + "\n",
                  encoding="utf-8")
    table.to_csv(folder / f"{kind}.csv", index=False)
    out = {"md": md, "csv": folder / f"{kind}.csv"}
    return out if fig is None else {**out, "png": fig}
