"""The map kept in the repository for the advice: the verdicts of a map run at every grid
point, small (map.csv here: one row per grid point, each method's mean shape_rms_mirror and
verdict, and `bound`, the mean shape_rms of COLMAP's bound: how far a perspective
maximum-likelihood estimate such as COLMAP's typically lies from the truth there), and the
grid's fixed parameters (map.json: the frames, points, image size and image radius of the
`grid` generator, and the values of each axis).

    python -m reports advice-map MAP_FOLDER     rewrites both from a map run (suite=map)
                                                (--out DIR: write them there instead)

Written from the default grid's run (docs/advice.md says which); the advice reads it at
advice time, so it needs no map run of its own.
"""
from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from bench.types import InputError
from reports.map.grid import AXES, _params, bound_rows, grid_points, map_table
from reports.results import load_results

HERE = Path(__file__).parent
MAP_CSV = HERE / "map.csv"
MAP_JSON = HERE / "map.json"
#: The grid generator's parameters that stay fixed over a map (map.json).
FIXED = ("frames", "points", "image_size", "image_radius", "radius", "drift", "arc",
         "elevation", "rotation")
DIGITS = 4


def summarize(df: pd.DataFrame) -> tuple[pd.DataFrame, dict]:
    """(the wide table: the axes, then per method its mean and verdict; map.json's dict) of
    a map run's results."""
    table = map_table(df)
    methods = list(dict.fromkeys(table["method"]))
    wide = table.pivot_table(index=list(AXES), columns="method", values=["mean", "verdict"],
                             aggfunc="first", sort=False)
    out = wide.index.to_frame(index=False)
    bound = df[bound_rows(df)].groupby("dataset")["shape_rms"].mean()
    at = grid_points(df).assign(bound=lambda p: p["dataset"].map(bound))
    out = out.merge(at.drop(columns="dataset"), on=list(AXES), how="left")
    for m in methods:
        out[m] = wide[("mean", m)].to_numpy()
        out[f"{m}_verdict"] = wide[("verdict", m)].to_numpy()
    params = _params(df.drop_duplicates("dataset").head(1), "dataset_params")[0]
    about = {"methods": methods, "fixed": {k: params[k] for k in FIXED if k in params},
             "axes": {a: sorted(out[a].unique().tolist()) if a != "motion"
                      else list(dict.fromkeys(out[a])) for a in AXES},
             "trials": int(table["trials"].max()), "grid_points": len(out)}
    return out, about


def write_stored(folder: str | Path, out: Path = HERE) -> Path:
    """map.csv and map.json from the map run in `folder`, into `out` (here: the map the
    advice reads)."""
    table, info = summarize(load_results(folder))
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / MAP_CSV.name, index=False, float_format=f"%.{DIGITS}g")
    (out / MAP_JSON.name).write_text(json.dumps(info, indent=1) + "\n")
    return out / MAP_CSV.name


def load_stored(csv: Path = MAP_CSV, about: Path = MAP_JSON) -> tuple[pd.DataFrame, dict]:
    """The stored map (summarize's parts)."""
    if not csv.is_file() or not about.is_file():
        raise InputError(f"the stored map {csv} is missing; write it with python -m reports "
                         "advice-map MAP_FOLDER (a suite=map run)")
    return pd.read_csv(csv), json.loads(about.read_text())
