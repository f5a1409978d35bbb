"""The leaderboard of a run folder: each method on each dataset scored on its own support
and on the common support, beside its coverage; and a ranking across the datasets.

    python -m reports leaderboard FOLDER [--out DIR] [--own-support DATASET ...]

- `score`: the dataset's main metric (results.metric_for: shape_rms_mirror with 3-D truth,
  truth_px with image truth, else fit_px) on what the method reconstructed, the median over
  its scored trials;
- `common_score`: the same metric on the common support: per trial, the frames and points
  that every method of the dataset which ran (ok or partial) reconstructed, read from the
  saved reconstructions (`save=true`: reconstructions/*.npz with `rec_images`, named by
  bench.kernel.reconstruction_file); shape_rms_mirror after a similarity alignment on the
  common points, truth_px and fit_px over the common frames x points (truth_px on the
  entries whose true image is in the image, scoring.visible);
- `outside_px`, `outside_entries`: for truth_px, the RMS over the entries of that support
  whose true image lies outside the image (or behind the camera) and their number;
- `support`: `common`, or `own support` for a dataset named with --own-support, ranked on
  each method's own support (`score`): not like for like. Without it, a dataset whose
  common support cannot be formed (a method's reconstruction not saved, or two files of
  one name) is refused (InputError naming the file);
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
from pathlib import Path

import numpy as np
import pandas as pd

from bench.kernel import reconstruction_file
from bench.scoring import align_rms, pixel_rms, split_truth, visible
from bench.types import DegenerateError, InputError
from reports import stats
from reports.results import SCORED, load_results, metric_for
from reports.tables import number

FILES = {"csv": "leaderboard.csv", "md": "leaderboard.md", "profiles": "profiles.csv",
         "ranks": "ranks.csv", "plot": "profile.png"}
COLUMNS = ("dataset", "method", "metric", "support", "status", "reason", "score", "points",
           "points_total", "coverage", "frame_coverage", "common_score", "common_points",
           "common_frames", "outside_px", "outside_entries", "completeness", "auc",
           "mirror_ok", "submitted", "rank")
COMMON, OWN = "common", "own support"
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
          "scored here (python -m reports submit). truth_px counts the entries whose true "
          "image lies in the image; `outside`: the entries of the support whose true image "
          "does not (scored apart, outside_px in the full table). `own support`: a dataset "
          "ranked on each method's own support (--own-support), not like for like.")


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


def support_score(rec: dict, metric: str, points: np.ndarray,
                  frames: np.ndarray) -> tuple[float, float, float]:
    """(score, outside_px, outside_entries): `metric` of a saved reconstruction on the given
    points (N,) and frames (M,) masks: shape_rms_mirror after the similarity alignment on
    those points, truth_px / fit_px over those frames x points, truth_px on the entries
    whose true image is visible (scoring.visible) and the others' RMS and number apart
    (NaN for the other metrics); NaN where it cannot be had (fewer than 3 points to align,
    no model images)."""
    if metric == "shape_rms_mirror":
        try:
            return (align_rms(rec["points3d"][points], rec["rec_points3d"][points],
                              mirror=True), np.nan, np.nan)
        except DegenerateError:
            return np.nan, np.nan, np.nan
    images = rec.get("rec_images")
    target = rec.get("tracks_true" if metric == "truth_px" else "tracks")
    if images is None or target is None:
        return np.nan, np.nan, np.nan
    images, target = images[frames][:, points], target[frames][:, points]
    if metric != "truth_px":
        return pixel_rms(images, target), np.nan, np.nan
    truth = [rec.get(k) for k in ("points3d", "R", "t")]
    mask = visible(target, rec.get("image_size"), None if truth[0] is None else truth[0][points],
                   *(None if a is None else a[frames] for a in truth[1:]))
    inside, outside = split_truth(target, mask)
    entries = np.count_nonzero(np.isfinite(images[..., 0]) & ~mask)
    return pixel_rms(images, inside), pixel_rms(images, outside), float(entries)


def common_support(recs: dict[str, dict],
                   metric: str) -> dict[str, tuple[float, float, float, int, int]]:
    """{method: (score, outside_px, outside_entries, points, frames)} of one trial's
    reconstructions on their common support (the points and frames that all of them
    reconstructed): support_score's, then the support's size."""
    masks = [_support(r) for r in recs.values()]
    points = np.logical_and.reduce([p for p, _ in masks])
    frames = np.logical_and.reduce([f for _, f in masks])
    return {m: (*support_score(r, metric, points, frames), int(points.sum()),
                int(frames.sum())) for m, r in recs.items()}


def _load(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _common_scores(drows: pd.DataFrame, metric: str,
                   saved: dict[str, list[Path]]) -> dict[str, tuple]:
    """{method: the medians over the dataset's trials of common_support's values}; raises
    InputError naming the first reconstruction of a method that ran which is not saved,
    or saved in several files of its name (the common support cannot be formed)."""
    ran = drows[drows["status"].isin(SCORED)]
    per_method: dict[str, list[tuple]] = {}
    for trial, trows in ran.groupby("trial", sort=True):
        recs = {}
        for _, r in trows.iterrows():
            name = reconstruction_file(r["dataset"], _label(r["method"]), int(trial),
                                       str(r.get("config_digest", "")))
            paths = saved.get(name, [])
            if len(paths) != 1:
                dataset = r["dataset"]
                why = (f"is saved {len(paths)} times ({', '.join(map(str, paths))}): keep one "
                       "run of each cell in the folder" if paths else
                       "is not saved: rerun its cell with save=true")
                raise InputError(f"{dataset}: the common support cannot be formed: {name} of "
                                 f"{r['method']} (trial {int(trial)}) {why}, or rank the "
                                 f"dataset on each method's own support with --own-support "
                                 f"{dataset}")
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


def _median(rows: pd.DataFrame, column: str) -> float:
    values = rows[column].dropna()
    return float(values.median()) if len(values) else np.nan


def leaderboard(df: pd.DataFrame, saved: dict[str, list[Path]] | None = None,
                own_support: tuple[str, ...] = ()) -> pd.DataFrame:
    """One row per dataset and method (COLUMNS), datasets and methods in order of first
    appearance; `saved`: the saved reconstructions (saved_reconstructions), for the common
    support; `own_support`: datasets ranked on each method's own support instead
    (InputError for a name that is not a dataset of `df`, or, for any other dataset, from
    _common_scores)."""
    datasets = list(dict.fromkeys(df["dataset"]))
    unknown = [d for d in own_support if d not in datasets]
    if unknown:
        raise InputError(f"--own-support {unknown[0]}: no such dataset in the results; "
                         f"datasets: {', '.join(datasets)}")
    rows = []
    for dataset, drows in df.groupby("dataset", sort=False):
        metric = metric_for(drows)
        support = OWN if dataset in own_support else COMMON
        common = _common_scores(drows, metric, saved or {}) if support == COMMON else {}
        for method, cell in drows.groupby("method", sort=False):
            status, reason = cell_status(cell)
            scored = cell[cell["status"].isin(SCORED)]
            value, out_px, out_n, points, frames = common.get(method, (np.nan,) * 5)
            if support == OWN and metric == "truth_px":
                out_px, out_n = (_median(scored, c) for c in ("truth_px_outside",
                                                               "outside_entries"))
            rows.append({
                "dataset": dataset, "method": method, "metric": metric, "support": support,
                "status": status, "reason": reason, "score": _median(scored, metric),
                "points": scored["points"].median() if len(scored) else np.nan,
                "points_total": cell["points_total"].max(),
                **{c: _mean_share(cell, c) for c in SHARES},
                "common_score": value, "common_points": points, "common_frames": frames,
                "outside_px": out_px, "outside_entries": out_n,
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
    """The score each row is ranked on: common_score, or score on a dataset of its own
    support; +inf for a method that did not run or has no score."""
    value = board["common_score"].where(board["support"] == COMMON, board["score"])
    return value.where(board["status"].isin(SCORED) & value.notna(), np.inf)


def support_note(board: pd.DataFrame) -> str:
    """`common`, or which datasets are ranked on each method's own support."""
    own = list(dict.fromkeys(board.loc[board["support"] == OWN, "dataset"]))
    return f"not like for like: {OWN} on {', '.join(own)}" if own else COMMON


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
    an absence never is), and `support` (support_note). A best of 0 makes the ratio 1 for
    a 0 and inf otherwise."""
    table = value_table(board)
    v = table.to_numpy(np.float64)
    best = v.min(axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(best > 0, v / best, np.where(v == best, 1.0, np.inf))
    ratio[~np.isfinite(best[:, 0])] = np.inf  # no method has a score there
    taus = np.union1d([1.0], ratio[np.isfinite(ratio)])
    shares = (ratio[None, :, :] <= taus[:, None, None]).mean(axis=1)
    return pd.DataFrame(shares, columns=table.columns).assign(
        tau=taus, support=support_note(board))[["tau", *table.columns, "support"]]


def ranks(board: pd.DataFrame, resamples: int = stats.RESAMPLES,
          seed: int = stats.SEED) -> pd.DataFrame:
    """Each method's mean rank over the datasets (ranked per dataset on value_table, ties
    sharing their mean rank, so failures, skips and absences tie last) with a percentile
    bootstrap 95% interval (the datasets resampled, the same resamples for every method),
    best first; `best`: the datasets where it ranks first; `support`: support_note."""
    table = value_table(board).rank(axis=1, method="average")
    rows = []
    for m in table.columns:
        r = table[m].to_numpy(np.float64)
        low, high = stats.mean_ci([stats.parts(r)], 0.95, resamples, seed)
        rows.append({"method": m, "datasets": len(r), "mean_rank": r.mean(),
                     "ci95_low": low, "ci95_high": high, "best": int((r == 1).sum()),
                     "support": support_note(board)})
    return pd.DataFrame(rows).sort_values("mean_rank", kind="stable", ignore_index=True)


def profile_plot(table: pd.DataFrame, path: Path) -> Path:
    """The profiles (profiles: tau, a column per method, support) as step functions of tau
    (log axis); writes `path`."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.4), layout="constrained")
    ax = fig.subplots()
    taus = table["tau"].to_numpy()
    right = taus.max() * 2 if len(taus) > 1 else 10.0
    x = np.append(taus, right)
    for i, m in enumerate(table.columns[1:-1]):  # tau, the methods, support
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
    support = table["support"].iloc[0] if len(table) else COMMON
    ax.set_title("Performance profiles (common support; failures never within)"
                 if support == COMMON else
                 f"Performance profiles (failures never within)\n{support}", fontsize=10)
    ax.grid(alpha=0.3)
    fig.legend(loc="outside lower center", ncols=3, fontsize=7)
    fig.savefig(path, dpi=100)
    return path


def _cell(row) -> str:
    """A method's cell of the at-a-glance table."""
    if row.status == "failed":
        return "failed"
    value = row.common_score if row.support == COMMON else row.score
    if row.status == "skipped" or pd.isna(value):
        return "-"
    extra = ", mirrored" if row.mirror_ok == 0 else ""
    return f"{number(value)} ({row.coverage:.0%}{extra})"


def shown_methods(board: pd.DataFrame) -> pd.Series:
    """The methods' names as the tables show them: `NAME (submitted)` for a submission."""
    return board["method"].where(~board["submitted"].astype(bool),
                                 board["method"] + " (submitted)")


def at_a_glance(board: pd.DataFrame) -> pd.DataFrame:
    """One row per dataset: its metric, the common points of its points (or `own
    support`), the entries of the support whose true image is outside the image (truth_px)
    and, per method, the ranked score with the coverage (_cell)."""
    rows = []
    for dataset, drows in board.groupby("dataset", sort=False):
        ran = drows[drows["status"].isin(SCORED)]
        common = ran["common_points"].max() if len(ran) else np.nan
        total = drows["points_total"].max()
        outside = ran["outside_entries"].max() if len(ran) else np.nan
        if drows["support"].iloc[0] == OWN:
            common = OWN
        elif not pd.isna(common):
            common = f"{common:.0f}/{total:.0f}"
        rows.append({"dataset": dataset, "metric": drows["metric"].iloc[0],
                     "common": "-" if pd.isna(common) else common,
                     "outside": "-" if pd.isna(outside) else f"{outside:.0f}",
                     **dict(zip(shown_methods(drows), map(_cell, drows.itertuples())))})
    return pd.DataFrame(rows).fillna("-")


def full_table(board: pd.DataFrame) -> pd.DataFrame:
    """The leaderboard for reading: numbers to 4 digits, shares in percent, `failed` in the
    score of a failed method, `-` where nothing applies."""
    out = board.drop(columns=["points_total", "common_frames", "submitted"]).copy()
    out["method"] = shown_methods(board)
    for col in ("score", "common_score", "outside_px", "mirror_ok"):
        out[col] = board[col].map(lambda v: "-" if pd.isna(v) else number(v))
    for col in ("points", "common_points", "outside_entries", "rank"):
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
        "`outside_px`, `outside_entries`: for truth_px, the RMS over the entries of the "
        "support whose true image is outside the image or behind the camera, and their "
        "number; `rank` per dataset by common_score (by score on a dataset of its own "
        "support).", md(full_table(board)),
        "Mean rank over the datasets (bootstrap 95% interval; failed and skipped ranked "
        f"last; `best`: datasets where it ranks first; support: {support_note(board)}):",
        md(ranks_shown)]) + "\n"


def write_leaderboard(folder: str | Path, out: str | Path | None = None,
                      df: pd.DataFrame | None = None,
                      own_support: tuple[str, ...] = ()) -> dict[str, Path]:
    """Write FILES into `out` (default: `folder`, a run, sweep or suite folder) from its
    results (`df`, else read from `folder`) and saved reconstructions; `own_support`: as
    for leaderboard. Nothing is written when the board cannot be made (InputError)."""
    folder = Path(folder)
    out = Path(out) if out is not None else (folder if folder.is_dir() else folder.parent)
    df = load_results(folder) if df is None else df
    saved = saved_reconstructions(folder if folder.is_dir() else folder.parent)
    board = leaderboard(df, saved, tuple(own_support))
    out.mkdir(parents=True, exist_ok=True)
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
