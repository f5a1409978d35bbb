"""The advice's pages (suite=advise, docs/advice.md): advice.csv, advice.md and advice.html
from a run folder of bench.advise: its results.csv (every method scored against COLMAP,
run_params `scored_against` colmap, and against the truth where there is one), the saved
reconstructions (COLMAP's too), reference.npz (COLMAP's points as a sequence file's
truth), truth.npz (the truth, where there is one), advice.json (what the run knew of its
input), and the map kept in the repository (reports.advice.stored).

    python -m reports advice RUN_FOLDER ...  rebuilds the pages; prints a row per run
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from bench.kernel import file_name
from bench.types import InputError
from reports.advice import evidence, pages, position
from reports.advice.recommend import recommend
from reports.advice.stored import load_stored
from reports.map.grid import AXES
from reports.results import load_results

INPUT = "advice.json"
REFERENCE = "reference.npz"
TRUTH = "truth.npz"
CSV, MD, HTML = "advice.csv", "advice.md", "advice.html"
COLUMNS = ("method", "status", "colmap_distance", "measured", "diff_low", "diff_high",
           "fit_px", "map_mean", "map_verdict", "neighbours_best", "truth_shape_rms_mirror",
           "truth_verdict", "recommended")


def _against(df: pd.DataFrame, which: str) -> pd.DataFrame:
    scored = [json.loads(t).get("scored_against") if t else None for t in df["run_params"]]
    return df[[s == which for s in scored]]


def _shape(folder: Path, method: str) -> np.ndarray | None:
    path = folder / "reconstructions" / file_name(f"{method}-0", ".npz")
    if not path.is_file():
        return None
    with np.load(path, allow_pickle=False) as f:
        return f["rec_points3d"]


def advice_table(folder: Path) -> tuple[pd.DataFrame, dict]:
    """The table of advice.csv (COLUMNS, a row per method) and what the pages say besides."""
    about = json.loads((folder / INPUT).read_text())
    df = load_results(folder / "results.csv")
    rows = _against(df, "colmap")
    methods = list(dict.fromkeys(rows["method"]))
    shapes = {m: _shape(folder, m) for m in methods}
    ref = position.load_reference(folder / "reconstructions" / file_name("colmap-0", ".npz"))
    stored, grid = load_stored()
    where = position.estimate(ref, about["image_size"], grid["fixed"])
    point, outside = position.nearest(where, grid["axes"])
    at = _rows_at(stored, [point])
    # COLMAP's typical error at the nearest grid point (the map's bound), inside the grid
    bound = float(at["bound"].iloc[0]) if len(at) and not outside else 0.0
    with np.load(folder / REFERENCE, allow_pickle=False) as f:
        measured = evidence.distances(f["points3d"], shapes, margin=2 * bound)
    map_verdicts = None if outside or at.empty else {
        m: at[f"{m}_verdict"].iloc[0] for m in grid["methods"] if f"{m}_verdict" in at}
    around = _rows_at(stored, position.neighbours(where, grid["axes"]))
    truth = {}
    if (folder / TRUTH).is_file():
        with np.load(folder / TRUTH, allow_pickle=False) as f:
            truth = evidence.distances(f["points3d"], shapes)
    distance = {m: measured[m][0] for m in methods}
    truth.pop("min_effect", None)
    won, reasons = recommend({m: measured[m][1] for m in methods}, distance, map_verdicts)
    status = dict(zip(rows["method"], rows["status"]))
    table = pd.DataFrame([{
        "method": m, "status": status[m], "colmap_distance": measured[m][0],
        "measured": measured[m][1], "diff_low": measured[m][2], "diff_high": measured[m][3],
        "fit_px": rows.loc[rows["method"] == m, "fit_px"].iloc[0],
        "map_mean": at[m].iloc[0] if m in at and not at.empty else np.nan,
        "map_verdict": (at[f"{m}_verdict"].iloc[0] if f"{m}_verdict" in at and not at.empty
                        else ""),
        "neighbours_best": (int((around[f"{m}_verdict"] == "best").sum())
                            if f"{m}_verdict" in around else 0),
        "truth_shape_rms_mirror": truth[m][0] if m in truth else np.nan,
        "truth_verdict": ({"closest": "best", "farther": "worse"}.get(truth[m][1], truth[m][1])
                          if m in truth else ""),
        "recommended": m == won} for m in methods], columns=list(COLUMNS))
    extra = dict(about=about, position=where, point=point, outside=outside, reasons=reasons,
                 recommended=won, common=measured[None], truth_common=truth.get(None),
                 bound=bound, min_effect=measured.get("min_effect"),
                 neighbours=len(around), grid=grid,
                 colmap_truth=_colmap_truth(_against(df, "truth")))
    return table, extra


def _colmap_truth(rows: pd.DataFrame) -> dict | None:
    """COLMAP's own scores against the truth, where the run had a truth."""
    rows = rows[rows["method"] == "colmap"]
    if rows.empty:
        return None
    r = rows.iloc[0]
    return {k: r[k] for k in ("status", "shape_rms_mirror", "rot_err_deg", "fit_px", "points")}


def _rows_at(stored: pd.DataFrame, points: list[dict]) -> pd.DataFrame:
    """The stored map's rows at the grid points `points` ({axis: value})."""
    keep = np.zeros(len(stored), bool)
    for p in points:
        hit = np.ones(len(stored), bool)
        for axis, value in p.items():
            col = stored[axis]
            hit &= (col == value).to_numpy() if axis == "motion" else np.isclose(col, value)
        keep |= hit
    return stored[keep]


def write_advice(folder: str | Path) -> dict[str, Path]:
    """advice.csv, advice.md and advice.html in `folder` (a bench.advise run folder)."""
    folder = Path(folder)
    if not (folder / INPUT).is_file():
        raise InputError(f"{folder}: no {INPUT}; not an advice run (python -m bench "
                         "suite=advise dataset=...)")
    table, extra = advice_table(folder)
    paths = {"csv": folder / CSV, "md": folder / MD, "html": folder / HTML}
    table.to_csv(paths["csv"], index=False)
    paths["md"].write_text(pages.markdown(table, extra))
    paths["html"].write_text(pages.html(table, extra))
    return paths


def summary(folders: list[Path]) -> pd.DataFrame:
    """A row per advice run (its pages rebuilt): the sequence, where it sits on the map, the
    recommendation, and with a truth the recommended's verdict by it and the truth's best."""
    rows = []
    for folder in map(Path, folders):
        write_advice(folder)
        table, extra = advice_table(folder)
        pos, won = extra["position"], extra["recommended"]
        row = {"dataset": _short(extra["about"]["dataset"]), "frames x tracks":
               f"{pos['frames']} x {pos['tracks']}",
               **{a: pos[a] if a == "motion" else round(pos[a], 3) for a in AXES},
               "grid": "outside" if extra["outside"] else "inside",
               "map's best": ", ".join(table.loc[table["map_verdict"] == "best", "method"])
               or "-", "recommended": won or "-"}
        if extra["truth_common"] is not None:
            best = table.loc[table["truth_verdict"] == "best", "method"]
            row["by the truth"] = (table.loc[table["recommended"], "truth_verdict"].iloc[0]
                                   if won else "-")
            row["truth's best"] = best.iloc[0] if len(best) else "-"
        rows.append(row)
    return pd.DataFrame(rows).fillna("-")


def _short(label: str) -> str:
    """A dataset label without its cache folder, a path by its file name."""
    name, _, rest = label.partition("[")
    items = [i for i in rest.rstrip("]").split(",") if i and not i.startswith("cache=")]
    items = [f"path={Path(i[5:]).name}" if i.startswith("path=") else i for i in items]
    return f"{name}[{','.join(items)}]" if items else name
