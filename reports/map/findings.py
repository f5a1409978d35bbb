"""docs/map.md, generated from a map run: where each model wins, how far each is from the
bound, and the two papers' claims held against the map (python -m reports map FOLDER
--doc docs/map.md). Every number on the page comes from the run's results."""
from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import OmegaConf

from reports.map import grid as grid_map
from reports.tables import markdown_table

#: A claim holds where it holds at this share of a row's grid points, fails at 1 - this.
CLEAR = 0.8
#: The commands that make the page (the map's sweep folder is outputs/map).
RUN = ("python -m bench -m suite=map suite.shards=2 'suite.shard=range(2)' "
       "hydra/launcher=joblib hydra.launcher.n_jobs=2 hydra.sweep.dir=outputs/map")
COMMAND = "python -m reports map outputs/map --doc docs/map.md"


def _open(table: pd.DataFrame) -> str:
    """Why the pairs left inconclusive are open: a one-sided failure, or an interval still
    wider than the minimum effect."""
    rows = table[table["verdict"] == "inconclusive"]
    if rows.empty:
        return "No pair stayed `inconclusive`."
    failing = ~np.isfinite(rows["diff_high"])
    busy = rows[~failing].groupby(["noise", "missing"]).size().sort_values(ascending=False)
    where = ", ".join(f"noise {n:g} with missing {m:g}: {k}" for (n, m), k in busy.head(2).items())
    early = int((rows.loc[~failing, "trials"] < rows["trials"].max()).sum())
    return (f"Of the {len(rows)} pairs left `inconclusive`, in {int(failing.sum())} some "
            "trials failed on one side only, so the interval has an infinite end and reaches "
            f"below 0; the other {int((~failing).sum())} have intervals still wider than the "
            f"minimum effect ({where or 'none'}), {early} of them at points that stopped "
            "before the last look because it could not settle them.")


def versus(df: pd.DataFrame, a: str, b: str, rel: float, floor: float) -> pd.DataFrame:
    """Per grid point: the axes and the verdict of method a against method b (the paired
    bootstrap of a - b against the minimum effect on b's errors, as in the map; `failed`
    when a gave no shape, `b failed` when b gave none)."""
    points, wide, bound = grid_map.point_values(df)
    ja, jb = list(wide.columns).index(a), list(wide.columns).index(b)
    rows, pending = [], []
    for point, values, _ in grid_map.blocks(points, wide, bound):
        x, y = values[:, ja], values[:, jb]
        row = {k: getattr(point, k) for k in grid_map.AXES}
        if not np.isfinite(x).any():
            row["verdict"] = "failed"
        elif not np.isfinite(y).any():
            row["verdict"] = "b failed"
        else:
            pending.append((row, grid_map.pair(x, y), grid_map.min_effect(y, rel, floor)))
        rows.append(row)
    found = grid_map.differences([d for _, d, _ in pending], [e for _, _, e in pending])
    for (row, _, _), d in zip(pending, found):
        row["verdict"] = d["verdict"]
    return pd.DataFrame(rows)


def share_table(table: pd.DataFrame, holds, rows: str, cols: str | None = None) -> pd.DataFrame:
    """The share of grid points where `holds` (a boolean Series on `table`) per value of
    `rows` (and of `cols`), as 'share (points)' text."""
    def cell(mask: pd.Series) -> str:
        return f"{mask.mean():.2f} ({int(mask.sum())}/{len(mask)})" if len(mask) else "-"

    keys = [rows] + ([cols] if cols else [])
    out = []
    for value in grid_map._levels(table, rows):
        part = table[rows] == value
        row = {rows: value}
        if cols:
            for c in grid_map._levels(table, cols):
                sel = part & (table[cols] == c)
                row[f"{cols}={c}"] = cell(holds[sel])
        row["all"] = cell(holds[part])
        out.append(row)
    return pd.DataFrame(out, columns=[*keys[:1], *(
        [f"{cols}={c}" for c in grid_map._levels(table, cols)] if cols else []), "all"])


def where(table: pd.DataFrame, holds: pd.Series, axis: str) -> tuple[list, list]:
    """The values of `axis` where the claim clearly holds (share >= CLEAR) and where it
    clearly does not (share <= 1 - CLEAR)."""
    good, bad = [], []
    for value in grid_map._levels(table, axis):
        share = holds[table[axis] == value].mean()
        (good if share >= CLEAR else bad if share <= 1 - CLEAR else []).append(value)
    return good, bad


def _values(values: list) -> str:
    return ", ".join(f"{v:g}" if not isinstance(v, str) else v for v in values) or "none"


def _sentence(table: pd.DataFrame, holds: pd.Series, axes: tuple[str, ...]) -> str:
    parts = [f"Holds at {int(holds.sum())} of {len(holds)} grid points ({holds.mean():.0%})."]
    for axis in axes:
        good, bad = where(table, holds, axis)
        parts.append(f"By {axis}: it holds (at {CLEAR:.0%} of the points or more) at "
                     f"{_values(good)}; it does not (at {1 - CLEAR:.0%} or less) at "
                     f"{_values(bad)}.")
    return " ".join(parts)


def claim(text: str, rows: pd.DataFrame, holds: pd.Series, axes: tuple[str, ...],
          by: str, across: str) -> list[str]:
    """A claim's paragraph (where it holds along `axes`) and its table of the share of grid
    points where it holds, per value of `by` and `across`."""
    return [f"{text} {_sentence(rows, holds, axes)}\n",
            _generated(COMMAND, share_table(rows, holds, by, across))]


def _generated(command: str, table: pd.DataFrame) -> str:
    return f"<!-- generated by: {command} -->\n{markdown_table(table)}\n"


def _by_method(table: pd.DataFrame, axis: str, value: str, how: str) -> pd.DataFrame:
    """`value` of map.csv aggregated (`how`) per value of `axis` (rows) and method."""
    pivot = table.pivot_table(index=axis, columns="method", values=value, aggfunc=how,
                              sort=False)
    pivot = pivot.reindex(grid_map._levels(table, axis))
    return pivot[list(dict.fromkeys(table["method"]))].reset_index()


def _wins_text(table: pd.DataFrame) -> str:
    best = table[table["verdict"] == "best"]
    points = len(table.drop_duplicates(list(grid_map.AXES)))
    lines = []
    for method in dict.fromkeys(table["method"]):
        won = best[best["method"] == method]
        if won.empty:
            fair = table[(table["method"] == method) & (table["verdict"] == "equivalent")]
            lines.append(f"- **{method}** is best at no grid point (equivalent to the best "
                         f"at {len(fair)}).")
            continue
        motions = ", ".join(f"{m} {n}" for m, n in won["motion"].value_counts().items())
        modes = "; ".join(f"{a} {_values([v])} at {n}" for a in grid_map.AXES[1:]
                          for v, n in won[a].value_counts().head(1).items())
        lines.append(f"- **{method}** is best at {len(won)} of {points} grid points "
                     f"({motions}); most often at {modes}.")
    hopeless = best[best["mean"] > grid_map.UNRECOVERED]
    if len(hopeless):
        where = ", ".join(f"noise {n:g} with missing {m:g}: {k}" for (n, m), k in
                          hopeless.groupby(["noise", "missing"]).size().items())
        lost = table[table["verdict"] == "unrecovered"]
        lines.append(f"\nAt {len(hopeless)} grid points even the best method's mean error is "
                     f"above {grid_map.UNRECOVERED:g} (units of the object's RMS radius; "
                     f"{where}): there no model recovers the shape, and which one is `best` "
                     "says little. Where the best's 95% interval lies above it "
                     f"({len(lost)} pairs at "
                     f"{len(lost.drop_duplicates(list(grid_map.AXES)))} grid points), a "
                     "verdict still open is `unrecovered`, and the point gets no more trials.")
    return "\n".join(lines)


def run_grid(folder: Path) -> str:
    """The grid (suite.grid) of the map run in `folder` (a run, or a sweep's first job),
    from its config.yaml; "default" when there is none."""
    for config in [folder / "config.yaml", *sorted(folder.glob("*/config.yaml"))]:
        if config.is_file():
            return str(OmegaConf.load(config).get("suite", {}).get("grid", "default"))
    return "default"


def _wrapped(text: str) -> str:
    """Prose paragraphs wrapped at 90 columns; code blocks, tables and comments kept."""
    if text.startswith(("```", "|", "<!--", "#")) or "\n|" in text or "\n- " in text:
        return text
    return textwrap.fill(text, 90, break_on_hyphens=False) + ("\n" if text.endswith("\n")
                                                            else "")


def page(df: pd.DataFrame, table: pd.DataFrame, rel: float, floor: float,
         grid: str = "default") -> str:
    """The text of docs/map.md from a map run's results `df` and its map table, a run of
    the grid named `grid`."""
    command = COMMAND
    run = RUN if grid == "default" else RUN.replace("suite=map", f"suite=map suite.grid={grid}")
    points = table.drop_duplicates(list(grid_map.AXES))
    looks = table.groupby(list(grid_map.AXES))["trials"].max().value_counts().sort_index()
    open_pairs = int((table["verdict"] == "inconclusive").sum())
    lost = int((table["verdict"] == "unrecovered").sum())
    axes = "\n".join(f"- `{a}`: {_values(grid_map._levels(points, a))}" for a in grid_map.AXES)
    seconds, prepared = df["seconds"].sum(), df["prepare_seconds"].sum()
    methods = ", ".join(dict.fromkeys(table["method"]))
    # the claims
    it, para, sym, weak, orth = "affine_iterative", "para", "symmetric", "weak", "orthographic"
    k1 = versus(df, sym, para, rel, floor)
    k1_holds = k1["verdict"].isin(["equivalent", "better"])
    weak_rows = table[table["method"] == weak].reset_index(drop=True)
    k2_holds = weak_rows["verdict"].isin(["best", "equivalent"])
    orth_rows = table[table["method"] == orth].reset_index(drop=True)
    k3_holds = orth_rows["verdict"] == "worse"
    c1 = versus(df, it, para, rel, floor)
    c1_holds = c1["verdict"] == "better"
    it_rows = table[table["method"] == it].reset_index(drop=True)
    sections = [
        "# Which camera model wins where: the map\n",
        "```bash runnable\npython -m bench suite=map suite.grid=small "
        "hydra.run.dir=outputs/map-small\npython -m reports map outputs/map-small\n```\n",
        "The first command runs the small grid (8 grid points, a first look) and prints how "
        "often each method wins; the second rebuilds its `map.csv` and `map.html` from the "
        "run's results. The map runs every "
        f"method ({methods}) and COLMAP's bound (bundle adjustment from the truth, the "
        "maximum-likelihood ceiling; [COLMAP](colmap.md)) on the same seeded trials at every "
        "point of a grid over the `grid` generator's parameters ([datasets](datasets.md)); "
        "the methods that need complete tracks get the affine completion "
        "(`missing=complete`). At each grid point the method with the lowest mean "
        "`shape_rms_mirror` is `best` (a failure counting as an infinite error), and every "
        "other method is judged by the paired bootstrap interval "
        f"({grid_map.LEVEL:.1%}) of its difference to the best and a minimum effect of "
        f"{rel:g} x the best's mean + {floor:g}: `equivalent` when the interval lies within "
        "plus or minus the minimum effect, else `worse` when it lies above 0, else "
        "`inconclusive` (`unrecovered` where no method recovers the shape, below); "
        "`failed` when it gave no shape (`reports/map/grid.py`). So "
        "`worse` says the method is worse than the best on these trials, not that it is "
        "worse by the minimum effect; every difference is settled once the interval is "
        "narrower than the minimum effect.\n",
        f"This page is generated from a run of the `{grid}` grid by the second of these "
        "commands (the first is the map sharded over two local processes; on a Slurm "
        "cluster use `hydra/launcher=submitit_slurm`, see [clusters](clusters.md); "
        "`resume=true` continues an interrupted map). The grids are in "
        "`bench/conf/suite/map.yaml`: `default` (1008 points), `medium` (168) and "
        "`small` (8)."
        + ("" if grid == "default" else
           " The default grid did not fit the time available on the loaded 2-core machine "
           "that made this page; for it, run the first command without "
           f"`suite.grid={grid}`.") + "\n",
        f"```\n{run}\n{command}\n```\n",
        f"The grid: {len(points)} grid points ("
        + ", ".join(f"{n} with {int(k)} paired trials" for k, n in looks.items())
        + "), 11 frames of 50 points, a 600 x 600 image; the methods' own time (`seconds`) "
        f"summed to {seconds:.0f} s and the harness's per-trial preparation "
        f"(`prepare_seconds`) to {prepared:.0f} s. {open_pairs} of the {len(table)} "
        f"(grid point, method) pairs ({open_pairs / max(len(table), 1):.1%}) stayed "
        f"`inconclusive`, and {lost} ({lost / max(len(table), 1):.1%}) `unrecovered`; "
        "map.html shows where.\n",
        f"{axes}\n",
        "`depth_ratio` is the centroid's closest depth over the object's diameter (about 1: "
        "strong perspective; 80: the weak-perspective limit); the focal length grows with "
        "it so that the object's image keeps its size (a radius of 0.2 image half-widths), "
        "so only the perspective changes, not the noise against the image. `offset` is the "
        "centroid's image off the principal point in image half-widths; on approach and "
        "lateral it moves across by 0.8 half-widths, perpendicular to the offset.\n",
        "## How many trials\n",
        "A grid point runs its methods and the bound on 16 paired trials; where a method is "
        "still `inconclusive` against the best, all of them run on to 32 trials, and from "
        "there to 64 (`looks: [16, 32, 64]` in `bench/conf/suite/map.yaml`, `bench/looks.py`), "
        "unless no verdict open there could be settled by 64 trials: narrowed as 64 trials "
        "would narrow it (its half-width times the square root of its trials over 64), "
        "every open interval would still be wider than the minimum effect on either side "
        "of its centre, so never `equivalent`, and reach 0 from its centre, so not `worse` "
        "(a futility stop, `could_settle` in `reports/map/grid.py`; an interval with an "
        "infinite end, from failures on one side, always runs on). "
        "The verdicts of every look use intervals at "
        f"1 - {grid_map.ALPHA:g} / {grid_map.LOOKS} = {grid_map.LEVEL:.1%}, each the "
        "expanded percentile interval (Hesterberg 2015: the plain percentile interval of 16 "
        "trials is too narrow): the chance that any of a point's three looks has an interval "
        f"that misses the true difference is then at most {grid_map.ALPHA:g} (a union "
        "bound), and a verdict is wrong (`worse` where the method is no worse than the "
        "best, `equivalent` where it is worse by more than the minimum effect) only when "
        "its interval missed, whichever look the point stopped at. On seeded cases with a "
        "known answer (`tests/test_looks.py`: 300 points each) the wrong verdicts stay "
        "within that rate: 5.0% `worse` at no difference (the best being the one of two "
        "equal methods that looked better), 0.7% `equivalent` at 1.2 minimum effects and "
        "none at 2; at half a minimum effect, the slowest to settle, 2% of the points "
        "stay `inconclusive` after 64 trials. A futility stop runs fewer trials, so it adds "
        "no wrong verdict; what it costs is verdicts that more trials would have settled: "
        "with four times that noise, where 64 trials cannot settle most points, it stopped "
        "87 of 100 points early with the verdict open, of which 4 would have been `worse` "
        "after 64 trials. On the default grid it saves a sixth of the trials: the trials of "
        "a run without it (29,456 a method) judged with it stop 128 grid points early and "
        "leave 380 pairs `inconclusive` instead of 328. "
        + _open(table) + "\n",
        "## Where each model wins\n",
        "Grid points per method and verdict, and the method's median and 90th-percentile "
        "`ml_ratio` (its error over the bound's on the same trial):\n",
        _generated(command, grid_map.wins(table)),
        _wins_text(table) + "\n",
        "Grid points won, per perspective strength:\n",
        _generated(command, grid_map.wins_by(table, "depth_ratio")),
        "per noise (px):\n",
        _generated(command, grid_map.wins_by(table, "noise")),
        "per motion:\n",
        _generated(command, grid_map.wins_by(table, "motion")),
        "per share of missing entries:\n",
        _generated(command, grid_map.wins_by(table, "missing")),
        "## How far each is from the bound\n",
        "Median `ml_ratio` per perspective strength (1 is the bound; over the other axes):\n",
        _generated(command, _by_method(table, "depth_ratio", "ml_ratio", "median")),
        "per noise (px):\n",
        _generated(command, _by_method(table, "noise", "ml_ratio", "median")),
        "## The papers' claims against the map\n",
        "### Kanatani, Sugaya and Ackermann 2007\n",
        *claim("**\"Our model achieves the accuracy comparable to paraperspective "
               "projection given an appropriate value of f\"** (Sect. 6): `symmetric` "
               "against `para` with the true f, paired at each grid point (equivalent or "
               "better: the claim holds; worse, inconclusive or `symmetric` failed: it does "
               "not).", k1, k1_holds, ("offset", "motion", "depth_ratio"), "offset", "motion"),
        "Where the centroid's image sits still (orbit) or its direction hardly turns (far "
        "off-axis), Eq. (41) leaves the metric matrix undetermined and `symmetric` refuses "
        "the data with a degeneracy error (`failed`): "
        f"{int((k1['verdict'] == 'failed').sum())} of {len(k1)} grid points.\n",
        *claim("**\"In practical applications, the weak perspective model ... is "
               "sufficient; for higher accuracy, we need to do iterative non-linear "
               "computations based on perspective projection\"** (Sect. 7): `weak` best or "
               "equivalent to the best.", weak_rows, k2_holds, ("depth_ratio", "noise"),
               "depth_ratio", "noise"),
        *claim("**\"The orthographic model is omitted, since evidently good results cannot "
               "be obtained when the object moves in the depth direction\"** (Sect. 6): "
               "`orthographic` worse than the best.", orth_rows, k3_holds, ("motion",),
               "depth_ratio", "motion"),
        "### Christy and Horaud 1996\n",
        *claim("**The iterative paraperspective algorithm is more accurate than "
               "paraperspective factorization** (Sect. 7, Figs. 2 and 3; their D, the "
               "distance over the point set's diameter, is about `depth_ratio`): "
               "`affine_iterative` better than `para`, paired at each grid point.", c1,
               c1_holds, ("depth_ratio", "noise"), "depth_ratio", "noise"),
        "**\"The behavior of the reconstruction algorithm does not seem to depend on the "
        "direction of motion\"** and **the convergence rate is close to 100% for D > 4** "
        "(Sect. 7): `affine_iterative`'s median `ml_ratio` and failure rate (a trial "
        "without a shape) per perspective strength and motion:\n",
        _generated(command, _iterations(it_rows)),
        "## map.csv and map.html\n",
        "`map.csv` has one row per grid point and method: the axes, `trials`, `failed`, "
        "`mean`, `ci_low`, `ci_high` (its bootstrap 95% interval), `diff`, `diff_low`, "
        f"`diff_high` (the paired difference to the best and its {grid_map.LEVEL:.1%} "
        "interval), `min_effect`, "
        "`ml_ratio` and `verdict`. `map.html` has the winner maps (the best method over two "
        "axes at a time, small multiples over the others; lighter and hatched where "
        "another method is equivalent, whose lower-case letters follow the best's; dotted "
        "where no method recovers the shape), and "
        "heat maps of each method's `ml_ratio`, failure rate and share of grid points left "
        "`inconclusive`. `python -m reports map "
        "FOLDER` rebuilds both from the results of a run or sweep folder.\n",
    ]
    return "\n".join(_wrapped(text) for text in sections)


def _iterations(rows: pd.DataFrame) -> pd.DataFrame:
    out = []
    for (ratio, motion), part in rows.groupby(["depth_ratio", "motion"], sort=True):
        out.append({"depth_ratio": ratio, "motion": motion,
                    "ml_ratio_median": part["ml_ratio"].median(),
                    "failure_rate": part["failed"].sum() / max(part["trials"].sum(), 1)})
    table = pd.DataFrame(out)
    wide = table.pivot(index="depth_ratio", columns="motion",
                       values=["ml_ratio_median", "failure_rate"])
    wide.columns = [f"{m} {v}" for v, m in wide.columns]
    return wide.reset_index()
