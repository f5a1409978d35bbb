"""The leaderboard of a run folder: each method on each dataset scored on its own support
and on the common support, beside its coverage; and a ranking across the datasets.

    python -m reports leaderboard FOLDER [--out DIR]

- `score`: the dataset's main metric (results.metric_for: shape_rms_mirror with 3-D truth,
  truth_px with image truth, else fit_px) on what the method reconstructed, the median over
  its scored trials;
- `common_score`: the same metric on the common support: per trial, the frames and points
  that every method of the dataset which ran (ok or partial) reconstructed, read from the
  saved reconstructions (`save=true`: reconstructions/*.npz with `rec_images`);
  shape_rms_mirror after a similarity alignment on the common points, truth_px and fit_px
  over the common frames x points;
- `coverage`, `frame_coverage`, `completeness`, `auc`: the results' columns, the mean over
  the trials that were not skipped (a failed trial reconstructed nothing: 0);
- `rank`: per dataset, by common_score (by score where the folder has no saved
  reconstructions), failed and skipped methods last (tied ranks share their mean);
- performance profiles (Dolan and More, Math. Program. 91, 2002): for each method and
  factor tau, the share of the datasets on which its ranked score is within tau times the
  best one (a failure or a skip never is); and each method's mean rank with a bootstrap
  95% interval over the datasets.
"""
from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pandas as pd

from bench.kernel import file_name
from bench.scoring import align_rms, pixel_rms
from bench.types import DegenerateError
from reports import stats
from reports.results import SCORED, load_results, metric_for
from reports.tables import number

log = logging.getLogger(__name__)

FILES = {"csv": "leaderboard.csv", "md": "leaderboard.md", "profiles": "profiles.csv",
         "ranks": "ranks.csv", "plot": "profile.png"}
COLUMNS = ("dataset", "method", "metric", "status", "reason", "score", "points",
           "points_total", "coverage", "frame_coverage", "common_score", "common_points",
           "common_frames", "completeness", "auc", "mirror_ok", "submitted", "rank")
#: The profile plot's line styles, one after another per method (with the colour cycle).
LINE_STYLES = ("-", "--", "-.", ":")
SHARES = ("coverage", "frame_coverage", "completeness", "auc")
LEGEND = ("Lower is better; errors in the unit of the dataset's metric: shape_rms_mirror "
          "in the object's RMS radii, truth_px and fit_px in pixels. Each method is scored on "
          "the common support: the frames and points that every method of the dataset which "
          "ran reconstructed "
          "(`common`: points scored of the dataset's); in brackets its coverage, the share of "
          "the dataset's points it reconstructed (under 100%: `partial`, it left frames or "
          "points out). `failed`: it ran and gave no result (the reason is in the full "
          "table); `-`: skipped (it cannot run on these data) or no score; `mirrored`: "
          "mirror_ok is false, the reversal was not resolved (shape_rms_mirror scores its "
          "mirror image); `(submitted)`: a method that ran elsewhere, its reconstructions "
          "scored here (python -m reports submit).")


def saved_reconstructions(folder: str | Path) -> dict[str, list[Path]]:
    """The saved reconstructions below `folder` (every reconstructions/ folder: a run's,
    or a sweep's cells'), by file name."""
    found: dict[str, list[Path]] = {}
    for path in sorted(Path(folder).rglob("reconstructions/*.npz")):
        found.setdefault(path.name, []).append(path)
    return found


def _label(method: str) -> str:
    """The label a reconstruction was saved under (without split_identities' tag)."""
    return method.split(" (", 1)[0]


def cell_status(rows: pd.DataFrame) -> tuple[str, str]:
    """(status, reason) of one cell's trials: skipped when every trial was, failed when
    none was scored, partial when a scored one is, else ok; the reason is the first error,
    with the count of failed trials when some of them were scored."""
    status = rows["status"]
    errors = rows["error"].fillna("").astype(str)
    if (status == "skipped").all():
        return "skipped", errors.iloc[0]
    scored = status.isin(SCORED)
    failed = status == "failed"
    if not scored.any():
        return "failed", errors[failed].iloc[0]
    if failed.any():
        reason = (f"{int(failed.sum())} of {int((status != 'skipped').sum())} trials failed: "
                  f"{errors[failed].iloc[0]}")
    else:
        reason = errors[status == "partial"].iloc[0] if (status == "partial").any() else ""
    return ("partial" if (status == "partial").any() else "ok"), reason


def _support(rec: dict) -> tuple[np.ndarray, np.ndarray]:
    """(points, frames) masks of what a saved reconstruction reconstructed: finite 3-D
    points; frames in which its model images have a point (all frames without them)."""
    points = np.isfinite(rec["rec_points3d"]).all(axis=1)
    images = rec.get("rec_images")
    frames = (np.ones(len(rec["tracks"]), bool) if images is None
              else np.isfinite(images[..., 0]).any(axis=1))
    return points, frames


def support_score(rec: dict, metric: str, points: np.ndarray, frames: np.ndarray) -> float:
    """`metric` of a saved reconstruction on the given points (N,) and frames (M,) masks:
    shape_rms_mirror after the similarity alignment on those points, truth_px / fit_px
    over those frames x points; NaN where it cannot be had (fewer than 3 points to align,
    no model images)."""
    if metric == "shape_rms_mirror":
        try:
            return align_rms(rec["points3d"][points], rec["rec_points3d"][points], mirror=True)
        except DegenerateError:
            return np.nan
    images = rec.get("rec_images")
    target = rec.get("tracks_true" if metric == "truth_px" else "tracks")
    if images is None or target is None:
        return np.nan
    return pixel_rms(images[frames][:, points], target[frames][:, points])


def common_support(recs: dict[str, dict], metric: str) -> dict[str, tuple[float, int, int]]:
    """{method: (score, points, frames)} of one trial's reconstructions on their common
    support (the points and frames that all of them reconstructed)."""
    masks = [_support(r) for r in recs.values()]
    points = np.logical_and.reduce([p for p, _ in masks])
    frames = np.logical_and.reduce([f for _, f in masks])
    return {m: (support_score(r, metric, points, frames), int(points.sum()), int(frames.sum()))
            for m, r in recs.items()}


def _load(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _common_scores(drows: pd.DataFrame, metric: str,
                   saved: dict[str, list[Path]]) -> dict[str, tuple[float, float, float]]:
    """{method: (median common score, median common points, median common frames)} over
    the dataset's trials; {} when a method that ran has no (single) saved reconstruction."""
    ran = drows[drows["status"].isin(SCORED)]
    per_method: dict[str, list[tuple[float, int, int]]] = {}
    for trial, trows in ran.groupby("trial", sort=True):
        recs = {}
        for _, r in trows.iterrows():
            name = file_name(f"{r['dataset']}-{_label(r['method'])}-{int(trial)}", ".npz")
            paths = saved.get(name, [])
            if len(paths) != 1:
                log.info("%s: %s", name, "several files of that name: common support not "
                            "scored" if paths else "not saved (save=true keeps it): common "
                            "support not scored")
                return {}
            recs[r["method"]] = _load(paths[0])
        for m, value in common_support(recs, metric).items():
            per_method.setdefault(m, []).append(value)
    return {m: tuple(float(np.median(col)) for col in zip(*values))
            for m, values in per_method.items()}


def _mean_share(rows: pd.DataFrame, column: str) -> float:
    """Mean of a share over the trials not skipped, a failed trial counting 0."""
    kept = rows[rows["status"] != "skipped"]
    if kept.empty:
        return np.nan
    return float(np.where(kept["status"] == "failed", 0.0, kept[column]).mean())


def leaderboard(df: pd.DataFrame, saved: dict[str, list[Path]] | None = None) -> pd.DataFrame:
    """One row per dataset and method (COLUMNS), datasets and methods in order of first
    appearance; `saved`: the saved reconstructions (saved_reconstructions), for the common
    support."""
    rows = []
    for dataset, drows in df.groupby("dataset", sort=False):
        metric = metric_for(drows)
        common = _common_scores(drows, metric, saved or {})
        for method, cell in drows.groupby("method", sort=False):
            status, reason = cell_status(cell)
            scored = cell[cell["status"].isin(SCORED)]
            own = scored[metric].dropna()
            value, points, frames = common.get(method, (np.nan,) * 3)
            rows.append({
                "dataset": dataset, "method": method, "metric": metric, "status": status,
                "reason": reason, "score": own.median() if len(own) else np.nan,
                "points": scored["points"].median() if len(scored) else np.nan,
                "points_total": cell["points_total"].max(),
                **{c: _mean_share(cell, c) for c in SHARES},
                "common_score": value, "common_points": points, "common_frames": frames,
                "mirror_ok": scored["mirror_ok"].mean() if len(scored) else np.nan,
                "submitted": "run_params" in cell and bool(cell["run_params"].map(
                    _submitted).any())})
    board = pd.DataFrame(rows, columns=list(COLUMNS))
    return board.assign(rank=ranked_values(board).groupby(board["dataset"], sort=False)
                        .rank(method="average"))


def _submitted(run_params) -> bool:
    """Whether a row's run_params (JSON text) mark it as a submission
    (reports.travel.submit)."""
    return isinstance(run_params, str) and '"submitted"' in run_params and bool(
        json.loads(run_params).get("submitted"))


def ranked_values(board: pd.DataFrame) -> pd.Series:
    """The score each row is ranked on: common_score where its dataset has common scores,
    else score; +inf for a method that did not run or has no score."""
    has_common = board.groupby("dataset")["common_score"].transform(lambda s: s.notna().any())
    value = board["common_score"].where(has_common, board["score"])
    return value.where(board["status"].isin(SCORED) & value.notna(), np.inf)


def value_table(board: pd.DataFrame) -> pd.DataFrame:
    """The ranked values (ranked_values) as a table, a row per dataset and a column per
    method, both in order of first appearance; +inf for a method absent from a dataset."""
    table = board.assign(value=ranked_values(board)).pivot_table(
        index="dataset", columns="method", values="value", aggfunc="first", sort=False)
    return table.reindex(columns=list(dict.fromkeys(board["method"]))).fillna(np.inf)


def profiles(board: pd.DataFrame) -> pd.DataFrame:
    """Performance profiles: a row per factor tau >= 1 at which some profile steps (the
    ratios that occur, and 1), a column per method: the share of the datasets on which its
    ranked value is at most tau times the dataset's best (value_table: a failure, a skip or
    an absence never is). A best of 0 makes the ratio 1 for a 0 and inf otherwise."""
    table = value_table(board)
    v = table.to_numpy(np.float64)
    best = v.min(axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(best > 0, v / best, np.where(v == best, 1.0, np.inf))
    ratio[~np.isfinite(best[:, 0])] = np.inf  # no method has a score there
    taus = np.union1d([1.0], ratio[np.isfinite(ratio)])
    shares = (ratio[None, :, :] <= taus[:, None, None]).mean(axis=1)
    return pd.DataFrame(shares, columns=table.columns).assign(tau=taus)[
        ["tau", *table.columns]]


def ranks(board: pd.DataFrame, resamples: int = stats.RESAMPLES,
          seed: int = stats.SEED) -> pd.DataFrame:
    """Each method's mean rank over the datasets (ranked per dataset on value_table, ties
    sharing their mean rank, so failures, skips and absences tie last) with a percentile
    bootstrap 95% interval (the datasets resampled, the same resamples for every method),
    best first; `best`: the datasets where it ranks first."""
    table = value_table(board).rank(axis=1, method="average")
    rows = []
    for m in table.columns:
        r = table[m].to_numpy(np.float64)
        low, high = stats.mean_ci([stats.parts(r)], 0.95, resamples, seed)
        rows.append({"method": m, "datasets": len(r), "mean_rank": r.mean(),
                     "ci95_low": low, "ci95_high": high, "best": int((r == 1).sum())})
    return pd.DataFrame(rows).sort_values("mean_rank", kind="stable", ignore_index=True)


def profile_plot(table: pd.DataFrame, path: Path) -> Path:
    """The profiles as step functions of tau (log axis); writes `path`."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.4), layout="constrained")
    ax = fig.subplots()
    taus = table["tau"].to_numpy()
    right = taus.max() * 2 if len(taus) > 1 else 10.0
    x = np.append(taus, right)
    for i, m in enumerate(table.columns[1:]):
        y = table[m].to_numpy()
        # a line style as well as a colour: profiles often run on top of each other, and
        # the methods stay apart in grey print and for readers who do not tell colours apart
        ax.step(x, np.append(y, y[-1]), where="post", label=m,
                linestyle=LINE_STYLES[i % len(LINE_STYLES)], linewidth=1.6)
    ax.set_xscale("log")
    ax.set_xlim(1, right)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("tau: within tau x the best score of the dataset")
    ax.set_ylabel("share of datasets")
    ax.set_title("Performance profiles (common support; failures never within)", fontsize=10)
    ax.grid(alpha=0.3)
    fig.legend(loc="outside lower center", ncols=3, fontsize=7)
    fig.savefig(path, dpi=100)
    return path


def _cell(row) -> str:
    """A method's cell of the at-a-glance table."""
    if row.status == "failed":
        return "failed"
    if row.status == "skipped" or pd.isna(row.common_score):
        return "-"
    extra = ", mirrored" if row.mirror_ok == 0 else ""
    return f"{number(row.common_score)} ({row.coverage:.0%}{extra})"


def shown_methods(board: pd.DataFrame) -> pd.Series:
    """The methods' names as the tables show them: `NAME (submitted)` for a submission."""
    return board["method"].where(~board["submitted"].astype(bool),
                                 board["method"] + " (submitted)")


def at_a_glance(board: pd.DataFrame) -> pd.DataFrame:
    """One row per dataset: its metric, the common points of its points and, per method,
    the common score with the coverage (_cell)."""
    rows = []
    for dataset, drows in board.groupby("dataset", sort=False):
        ran = drows[drows["status"].isin(SCORED)]
        common = ran["common_points"].max() if len(ran) else np.nan
        total = drows["points_total"].max()
        rows.append({"dataset": dataset, "metric": drows["metric"].iloc[0],
                     "common": "-" if pd.isna(common) else f"{common:.0f}/{total:.0f}",
                     **dict(zip(shown_methods(drows), map(_cell, drows.itertuples())))})
    return pd.DataFrame(rows).fillna("-")


def full_table(board: pd.DataFrame) -> pd.DataFrame:
    """The leaderboard for reading: numbers to 4 digits, shares in percent, `failed` in the
    score of a failed method, `-` where nothing applies."""
    out = board.drop(columns=["points_total", "common_frames", "submitted"]).copy()
    out["method"] = shown_methods(board)
    for col in ("score", "common_score", "mirror_ok"):
        out[col] = board[col].map(lambda v: "-" if pd.isna(v) else number(v))
    for col in ("points", "common_points", "rank"):
        out[col] = board[col].map(lambda v: "-" if pd.isna(v) else f"{v:g}")
    for col in SHARES:
        out[col] = board[col].map(lambda v: "-" if pd.isna(v) else f"{v:.0%}")
    failed = board["status"] == "failed"
    out.loc[failed, ["score", "common_score"]] = "failed"
    out["reason"] = out["reason"].replace("", "-")
    return out


def markdown(board: pd.DataFrame, rank_table: pd.DataFrame) -> str:
    """leaderboard.md: the legend, the at-a-glance table, the full table, the ranks."""
    ranks_shown = rank_table.assign(**{c: rank_table[c].map(lambda v: f"{v:.2f}")
                                       for c in ("mean_rank", "ci95_low", "ci95_high")})
    md = (lambda t: t.astype(str).to_markdown(index=False, disable_numparse=True))
    return "\n\n".join([
        "# Leaderboard", LEGEND, md(at_a_glance(board)),
        "Every score: `score` on the method's own support, `common_score` on the common "
        "support (`common_points` points), coverage and completeness in percent of the "
        "dataset's points, `auc` the mean completeness over tolerances up to its maximum; "
        "`rank` per dataset by common_score.", md(full_table(board)),
        "Mean rank over the datasets (bootstrap 95% interval; failed and skipped ranked "
        "last; `best`: datasets where it ranks first):", md(ranks_shown)]) + "\n"


def write_leaderboard(folder: str | Path, out: str | Path | None = None,
                      df: pd.DataFrame | None = None) -> dict[str, Path]:
    """Write FILES into `out` (default: `folder`, a run, sweep or suite folder) from its
    results (`df`, else read from `folder`) and saved reconstructions."""
    folder = Path(folder)
    out = Path(out) if out is not None else (folder if folder.is_dir() else folder.parent)
    out.mkdir(parents=True, exist_ok=True)
    df = load_results(folder) if df is None else df
    saved = saved_reconstructions(folder if folder.is_dir() else folder.parent)
    board = leaderboard(df, saved)
    if board["common_score"].isna().all():
        log.warning("%s: no saved reconstructions to score the common support on (run with "
                    "save=true); ranked on each method's own support", folder)
    rank_table = ranks(board)
    prof = profiles(board)
    paths = {k: out / name for k, name in FILES.items()}
    board.to_csv(paths["csv"], index=False)
    prof.to_csv(paths["profiles"], index=False)
    rank_table.to_csv(paths["ranks"], index=False)
    paths["md"].write_text(markdown(board, rank_table), encoding="utf-8")
    profile_plot(prof, paths["plot"])
    return paths


def load_outputs(folder: str | Path) -> dict | None:
    """The leaderboard files of `folder` as tables (board, ranks) and the plot's path, for
    report.html; None when the folder has no leaderboard.csv."""
    folder = Path(folder)
    if not (folder / FILES["csv"]).is_file():
        return None
    board = pd.read_csv(folder / FILES["csv"], keep_default_na=True).fillna({"reason": ""})
    return {"board": board, "ranks": pd.read_csv(folder / FILES["ranks"]),
            "plot": folder / FILES["plot"]}
