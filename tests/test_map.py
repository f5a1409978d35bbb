"""The map (suite=map): the grid generator, the verdicts on a hand-made table, and the
physics of the small grid through the command line."""
import itertools
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from omegaconf import OmegaConf

from bench import scoring
from bench.runner import prepare
from bench.types import SCHEMA_VERSION, ConfigError
from datasets.synthetic import Grid
from methods.orthographic import Orthographic
from methods.para import Para
from methods.weak import Weak
from reports import stats
from reports.__main__ import main as reports_main
from reports.map.grid import COLUMNS, heat_figure, map_table, winner_figure
from reports.testing import COLUMNS as COLUMNS_OF_RESULTS, record

ROOT = Path(__file__).resolve().parents[1]
SUITE = OmegaConf.load(ROOT / "bench" / "conf" / "suite" / "map.yaml")
AXES = ("motion", "depth_ratio", "offset", "noise", "missing")


def points(grid: str) -> list[dict]:
    values = {k.split(".", 1)[1]: list(v) for k, v in SUITE.grids[grid].items()}
    return [dict(zip(values, p)) for p in itertools.product(*values.values())]


# --------------------------------------------------------------------------- generator
def corners() -> list[dict]:
    """The default grid's extremes in every axis but the noise."""
    grid = {k.split(".", 1)[1]: list(v) for k, v in SUITE.grids.default.items()}
    return [dict(motion=m, depth_ratio=d, offset=o, missing=x) for m, d, o, x in
            itertools.product(grid["motion"], grid["depth_ratio"][::len(grid["depth_ratio"]) - 1],
                              grid["offset"][::len(grid["offset"]) - 1],
                              grid["missing"][::len(grid["missing"]) - 1])]


@pytest.mark.parametrize(("model", "method"), [("orthographic", Orthographic()),
                                               ("weak", Weak()), ("para", Para())])
def test_a_models_own_method_is_exact_on_its_images_at_every_grid_point(model, method):
    for k, point in enumerate(points("small") + corners()):
        params = {**point, "noise": 0.0, "model": model}
        seq = Grid(**params).sequence(np.random.default_rng(k))
        prep = prepare(seq, method, "complete")  # as the map: completion where missing
        error = scoring.score(prep.scored, method.reconstruct(prep.given))["shape_rms_mirror"]
        assert error < 1e-8, (params, error)


def test_the_grid_parameters_mean_what_they_say():
    # depth_ratio 3 of a ball of radius 1: the closest centroid depth 6 (approach: from 12);
    # f = 2 * 0.2 * 300 * 3 = 360 px; the centroid's image at (0.25, -+0.4) half-widths
    g = Grid(motion="approach", depth_ratio=3.0, offset=0.25, noise=0.0)
    seq = g.sequence(np.random.default_rng(0))
    t = seq.truth.t
    assert t[-1, 2] == pytest.approx(6.0) and t[0, 2] == pytest.approx(12.0)
    assert seq.K[0, 0] == pytest.approx(360.0)
    centre = seq.K[0, 0] * t[:, :2] / t[:, 2:]  # the centroid's image from the principal point
    assert centre[0] == pytest.approx([75.0, -120.0]) and centre[-1] == pytest.approx([75.0, 120.0])
    lateral = Grid(motion="lateral", depth_ratio=3.0).sequence(np.random.default_rng(0))
    assert np.allclose(lateral.truth.t[:, 2], 6.0)
    orbit = Grid(motion="orbit", depth_ratio=3.0, offset=0.5).sequence(np.random.default_rng(0))
    assert np.allclose(orbit.K[0, 0] * orbit.truth.t[:, 0] / orbit.truth.t[:, 2], 150.0)
    assert Grid(f=500.0).sequence(np.random.default_rng(0)).K[0, 0] == 500.0


def test_missing_entries_are_the_share_asked_and_only_dropped():
    full = Grid(missing=0.0).sequence(np.random.default_rng(3)).tracks
    tracks = Grid(missing=0.3).sequence(np.random.default_rng(3)).tracks
    seen = ~np.isnan(tracks[..., 0])
    assert (~seen).sum() == round(0.3 * 11 * 50)  # 165 entries
    assert seen.sum(axis=0).min() >= 3
    runs = np.diff(seen.astype(int), axis=0)
    assert ((runs == 1).sum(axis=0) <= 1).all() and ((runs == -1).sum(axis=0) <= 1).all()
    assert np.array_equal(tracks[seen], full[seen])  # the same trial, entries dropped


@pytest.mark.parametrize(("params", "words"), [
    (dict(motion="spiral"), ("motion", "approach, lateral, orbit")),
    (dict(depth_ratio=0.5), ("depth_ratio", "> 0.5")),
    (dict(missing=0.8), ("missing", "0.727")),
    (dict(offset=-0.1), ("offset", ">= 0")),
    (dict(offset=0.9, depth_ratio=1.25), ("leaves the 600x600 image", "depth_ratio")),
    (dict(model="affine"), ("camera model", "para")),
])
def test_bad_grid_parameters_are_config_errors_naming_them(params, words):
    with pytest.raises(ConfigError) as err:
        Grid(**params).sequence(np.random.default_rng(0))
    assert all(w in str(err.value) for w in words), str(err.value)


# --------------------------------------------------------------------------- verdicts
def results(errors: dict, bound: float = 0.5, point: dict | None = None) -> pd.DataFrame:
    """A results table of one grid point: errors {method: [per trial; inf = failed]}."""
    point = point or dict(motion="approach", depth_ratio=2.0, offset=0.1, noise=1.0,
                          missing=0.0)
    params = OmegaConf.to_container(OmegaConf.create(point))
    label = f"grid[{point['motion']},{point['depth_ratio']}]"
    rows = []
    for method, values in [*errors.items(), ("colmap[mode=bound]", [bound] * 6)]:
        for k, v in enumerate(values):
            rows.append({"method": method, "dataset": label, "trial": k, "seed": 0,
                         "status": "failed" if np.isinf(v) else "ok",
                         "shape_rms_mirror": np.nan if np.isinf(v) else v,
                         "shape_rms": np.nan if np.isinf(v) else v,
                         "method_params": '{"mode": "bound"}' if method.startswith("colmap")
                         else "{}", "dataset_params": pd.Series(params).to_json()})
    return pd.DataFrame(rows)


A = np.array([1.0, 1.1, 0.9, 1.0, 1.05, 0.95])


def test_verdicts_on_a_hand_made_table():
    df = results({
        "a": A,
        "b": A + [0.01, -0.01, 0.0, 0.01, -0.01, 0.0],   # within 0.05 x 1.0 + 0.0002
        "c": A + [0.5, 0.52, 0.48, 0.5, 0.5, 0.5],        # above it on every resample
        "d": A + [0.4, -0.3, 0.4, -0.3, 0.4, -0.3],       # resampled means -0.18 .. 0.28
        "e": [np.inf] * 6,                                 # no shape
        "f": [np.inf, *(A[1:] - 0.5)],                     # lower errors, one failure
    })
    table = map_table(df).set_index("method")
    assert list(table.columns) == [c for c in COLUMNS if c != "method"]
    # the best's errors are about 1 RMS radius, over UNRECOVERED: the open ones are
    # unrecovered (the same errors a tenth as large: inconclusive, below)
    assert table["verdict"].to_dict() == {"a": "best", "b": "equivalent", "c": "worse",
                                          "d": "unrecovered", "e": "failed",
                                          "f": "unrecovered"}
    assert table.loc["a", "min_effect"] == pytest.approx(0.05 * 1.0 + 0.0002)
    assert table.loc["a", "ml_ratio"] == pytest.approx(2.0)   # mean of A / 0.5
    assert table.loc["c", "ml_ratio"] == pytest.approx(3.0)   # mean of (A + 0.5) / 0.5
    assert table.loc["c", "mean"] == pytest.approx(1.5)
    assert table.loc["c", "diff"] == pytest.approx(0.5)
    assert table.loc["e", "failed"] == 6 and table.loc["f", "failed"] == 1
    assert table.loc["f", "diff_high"] == np.inf and table.loc["f", "diff_low"] == -0.5
    assert (table["trials"] == 6).all()


def test_an_open_verdict_where_the_shape_is_recovered_is_inconclusive():
    df = results({"a": 0.1 * A, "d": 0.1 * (A + [0.4, -0.3, 0.4, -0.3, 0.4, -0.3]),
                  "f": [np.inf, *(0.1 * A[1:] - 0.05)]})
    verdicts = map_table(df).set_index("method")["verdict"].to_dict()
    assert verdicts == {"a": "best", "d": "inconclusive", "f": "inconclusive"}


def test_no_best_where_every_method_failed_and_ties_go_to_the_first():
    failed = results({"a": [np.inf] * 6, "b": [np.inf] * 6})
    assert set(map_table(failed)["verdict"]) == {"failed"}
    tie = map_table(results({"a": A, "b": A.copy()}))
    assert tie["verdict"].tolist() == ["best", "equivalent"]
    assert tie.loc[1, ["diff", "diff_low", "diff_high"]].tolist() == [0.0, 0.0, 0.0]


# --------------------------------------------------------------------------- the suite
@pytest.mark.slow
def test_the_small_map_shows_the_physics(small_map):
    table = pd.read_csv(small_map / "map.csv")
    assert (small_map / "map.html").stat().st_size > 10_000
    assert {"motion", "depth_ratio", "offset", "noise", "missing", "method", "trials", "failed",
            "mean", "ci_low", "ci_high", "ml_ratio", "verdict"} <= set(table.columns)
    assert len(table) == len(points("small")) * 5
    assert (table.groupby(list(AXES))["verdict"].apply(lambda v: (v == "best").sum()) == 1).all()
    strongest = table[(table["motion"] == "approach")
                      & (table["depth_ratio"] == table["depth_ratio"].min())]
    verdicts = strongest.groupby("method")["verdict"].apply(set)
    assert verdicts["orthographic"] == {"worse"}
    assert verdicts["affine_iterative"] <= {"best", "equivalent"}
    # symmetric refuses orbit (the centroid's image stays put): no shape there
    assert set(table[(table["motion"] == "orbit") & (table["method"] == "symmetric")
                     & (table["missing"] == 0)]["verdict"]) == {"failed"}


@pytest.mark.slow
def test_the_map_prints_where_each_method_wins_not_a_row_per_cell(small_map):
    out = (small_map.parent / "stdout.txt").read_text()
    table = pd.read_csv(small_map / "map.csv")
    rows = [line.split("|") for line in out.splitlines()
            if line.startswith("| ") and not line.startswith("| method")]
    assert sorted(r[1].strip() for r in rows) == sorted(table["method"].unique())
    points = table[["motion", "depth_ratio", "offset", "noise", "missing"]].drop_duplicates()
    assert sum(int(r[2]) for r in rows) == len(points) == 8  # one best per grid point
    assert out.rstrip().endswith(f"map: {small_map / 'map.html'}")


def test_the_map_rebuilds_from_its_results_and_its_ml_ratio_is_the_runners(small_map,
                                                                           tmp_path):
    before = (small_map / "map.csv").read_bytes()
    r = subprocess.run([sys.executable, "-m", "reports", "map", str(small_map)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert (small_map / "map.csv").read_bytes() == before
    point = ["dataset.motion=approach", "dataset.depth_ratio=1.25", "dataset.offset=0.1",
             "dataset.noise=0.5", "dataset.missing=0.25"]
    r = subprocess.run([sys.executable, "-m", "bench", "method=weak", "dataset=grid", *point,
                        "missing=complete", "ml_bound=true", "trials=4", "progress=false",
                        f"out_root={tmp_path}", f"hydra.run.dir={tmp_path / 'run'}"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    runner = pd.read_csv(tmp_path / "run" / "results.csv")["ml_ratio"].mean()
    table = pd.read_csv(small_map / "map.csv")
    row = table[(table["method"] == "weak") & (table["motion"] == "approach")
                & (table["depth_ratio"] == 1.25) & (table["missing"] == 0.25)]
    assert row["ml_ratio"].item() == pytest.approx(runner, rel=1e-9)


# --------------------------------------------------------------------------- statistics
@pytest.mark.parametrize("n", [5, 8, 20])
def test_intervals_drawn_together_are_each_samples_own(n):
    # the map draws the bootstrap of all its samples of one length at once; each row must
    # get the interval of its sample alone, to the last bit (map.csv does not change)
    rng = np.random.default_rng(n)
    x = rng.lognormal(size=(7, n))
    x[2, 1] = x[5, :2] = np.inf  # failed trials
    low, high = stats.mean_ci([stats.parts(x)], 0.95, 500, 3)
    for row, lo, hi in zip(x, low, high):
        assert (lo, hi) == stats.mean_ci([stats.parts(row)], 0.95, 500, 3)
    # and that interval is the percentile bootstrap: the same seeded draws, plain numpy
    idx = np.random.default_rng(3).integers(0, n, size=(500, n))
    means = x[0][idx].mean(axis=1)
    assert (low[0], high[0]) == pytest.approx(tuple(np.quantile(means, [0.025, 0.975])),
                                             abs=1e-12)
    assert high[5] == np.inf and np.isfinite(low[2])


# --------------------------------------------------------------------------- pictures
PICTURE_METHODS = ["orthographic", "weak", "para"]
PICTURE_GRID = [dict(motion=m, depth_ratio=d, offset=0.1, noise=n, missing=0.0)
                for m in ("approach", "orbit") for d in (2.0, 20.0) for n in (0.5, 2.0)]


def picture_table(best: dict, equivalent: dict) -> pd.DataFrame:
    """A map table over PICTURE_GRID: best {point index: method} (absent: every method
    failed), equivalent {point index: [methods]}; the others worse."""
    rows = []
    for k, point in enumerate(PICTURE_GRID):
        for m in PICTURE_METHODS:
            verdict = ("failed" if k not in best else "best" if best[k] == m else
                       "equivalent" if m in equivalent.get(k, []) else "worse")
            rows.append({**point, "method": m, "trials": 8, "failed": 0, "ml_ratio": 2.0,
                         "ci_low": 0.1, "verdict": verdict})
    return pd.DataFrame(rows)


def colours(grid):
    """colour(i, j, x, y): the RGB (0..1) drawn at (x, y) in cells from the centre of cell
    (0, 0) of panel (i, j)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(grid.fig)
    canvas.draw()
    image = np.asarray(canvas.buffer_rgba())

    def colour(i, j, x, y):
        x0, y0 = grid.origin(i, j)
        px, py = grid.ax.transData.transform((x0 + x, y0 + y))
        return image[image.shape[0] - 1 - int(py), int(px), :3] / 255

    return colour


@pytest.mark.parametrize("motions", [("approach", "orbit"), ("orbit",)])
def test_the_winner_map_shows_every_grid_point_in_its_best_methods_colour(motions):
    from matplotlib.colors import to_rgb

    best = {k: PICTURE_METHODS[k % 3] for k in range(len(PICTURE_GRID)) if k != 6}
    table = picture_table(best, {3: ["para"]})
    table = table[table["motion"].isin(motions)]  # one motion: one panel, no title
    grid = winner_figure(table, "depth_ratio", "noise")
    colour = colours(grid)
    rgb = {m: np.array(to_rgb(c)) for m, c in zip(PICTURE_METHODS, ["tab:brown",
                                                                    "tab:orange", "tab:green"])}
    for k, point in enumerate(PICTURE_GRID):
        if point["motion"] not in motions:
            continue
        # a panel per motion (the one axis left that varies); cells depth_ratio x noise
        at = (0, motions.index(point["motion"]),
              [2.0, 20.0].index(point["depth_ratio"]), [0.5, 2.0].index(point["noise"]))
        corner = colour(*at[:2], at[2] - 0.3, at[3] - 0.3)  # off the letters
        centre = [colour(*at[:2], at[2] + dx, at[3] + dy) for dx in np.linspace(-0.1, 0.1, 9)
                  for dy in np.linspace(-0.1, 0.1, 5)]
        assert (k != 6) == (min(c.sum() for c in centre) < 0.5), (k, point)  # a letter
        if k == 6:  # every method failed: no method's colour
            assert not any(np.allclose(corner, c, atol=0.02) for c in rgb.values())
        elif k == 3:  # lighter where another is equivalent (hatch lines cross some pixels)
            lighter = 0.45 * rgb[best[k]] + 0.55
            seen = [colour(*at[:2], at[2] + dx, at[3] + dy) for dx in (-0.3, 0.3)
                    for dy in (-0.3, 0.3)]
            assert any(np.allclose(s, lighter, atol=0.02) for s in seen), (k, seen)
        else:
            assert np.allclose(corner, rgb[best[k]], atol=0.02), (k, point, corner)
    legend = [t.get_text() for t in grid.fig.legends[0].get_texts()]
    assert legend == ["O orthographic", "W weak", "P para"]


def test_the_winner_map_dots_the_points_where_no_method_recovers_the_shape():
    best = {k: "weak" for k in range(len(PICTURE_GRID))}
    table = picture_table(best, {})
    table = table[table["motion"] == "orbit"].reset_index(drop=True)
    # the best's 95% interval: above UNRECOVERED (0.3) at the first point only
    table["ci_low"] = np.where(table.index < len(PICTURE_METHODS), 0.31, 0.29)
    grid = winner_figure(table, "depth_ratio", "noise")
    colour = colours(grid)
    points = table.drop_duplicates(["depth_ratio", "noise"])
    darkest = []
    for point in points.itertuples():
        at = [2.0, 20.0].index(point.depth_ratio), [0.5, 2.0].index(point.noise)
        # a quadrant of the cell, off the letter
        darkest.append(min(colour(0, 0, at[0] + dx, at[1] + dy).sum()
                           for dx in np.linspace(-0.45, -0.15, 13)
                           for dy in np.linspace(-0.45, -0.15, 13)))
    weak = sum(np.array([1.0, 0.498, 0.055]))  # tab:orange, the best's colour
    assert darkest[0] < 0.6 * weak and all(d > 0.95 * weak for d in darkest[1:]), darkest
    assert "dotted: no method recovers the shape" in grid.fig.legends[0].get_title().get_text()


def test_the_heat_maps_pool_each_method_and_motion_over_the_other_axes():
    from matplotlib import colormaps
    from matplotlib.colors import LogNorm

    table = picture_table({k: "weak" for k in range(len(PICTURE_GRID))}, {})
    twice = pd.concat([table, table.assign(offset=0.5)], ignore_index=True)
    # per method and cell the ratios 2 and 8 (geometric mean 4); failures 1 and 3 of 8
    twice["ml_ratio"] = np.where(twice["offset"] == 0.5, 8.0, 2.0)
    twice["failed"] = np.where(twice["offset"] == 0.5, 3, 1)
    for column, expected in [("ml_ratio", colormaps["viridis"](LogNorm(1, 10)(4.0))[:3]),
                             ("failed", colormaps["Reds"](0.25)[:3])]:
        colour = colours(heat_figure(twice, column))
        for i, j, x, y in itertools.product(range(2), range(3), range(2), range(2)):
            assert np.allclose(colour(i, j, x - 0.35, y - 0.35), expected, atol=0.02), (
                column, i, j, x, y)


# --------------------------------------------------------------------------- command line
def saved(folder: Path, df: pd.DataFrame) -> Path:
    """`df` as the results.csv of a run folder (every column, those not given empty)."""
    folder.mkdir(parents=True, exist_ok=True)
    rows = [record(**{"version": "0.1.0", "commit": "0123abc", "schema": SCHEMA_VERSION,
                      "frames": 11, "points": 50, "seconds": 0.5, **r})
            for r in df.to_dict("records")]
    pd.DataFrame(rows, columns=list(COLUMNS_OF_RESULTS)).to_csv(folder / "results.csv",
                                                                index=False)
    return folder


def not_a_map(df):
    return df.assign(dataset_params='{"motion": "approach"}')


def twice(df):
    return pd.concat([df, df[df["method"] == "a"].head(1)], ignore_index=True)


@pytest.mark.parametrize("damage, words", [
    (not_a_map, "the results have datasets without depth_ratio, offset, noise, missing: not "
                "a map run (python -m bench suite=map)"),
    (lambda df: df[~df["method"].str.startswith("colmap")],
     "the results have no rows of COLMAP's bound (colmap, mode=bound), which ml_ratio "
     "divides by; run python -m bench suite=map"),
    (twice, "a on grid[approach,2.0] has trial 0 twice; a map is made of one run"),
])
def test_the_map_command_refuses_what_is_not_one_map_run(tmp_path, capsys, damage, words):
    folder = saved(tmp_path / "run", damage(results({"a": A, "b": A + 0.5})))
    doc = tmp_path / "map.md"
    assert reports_main(["map", str(folder), "--doc", str(doc)]) == 2
    err = capsys.readouterr().err
    assert err == f"error: {words}\n"
    assert sorted(p.name for p in folder.iterdir()) == ["results.csv"] and not doc.exists()


def test_the_map_command_writes_the_findings_page_of_its_run(tmp_path, capsys):
    from test_findings import results as four_points, weak_everywhere

    folder = saved(tmp_path / "run", four_points(weak_everywhere))
    (folder / "config.yaml").write_text("suite:\n  grid: small\n")
    doc = tmp_path / "docs" / "map.md"
    doc.parent.mkdir()
    assert reports_main(["map", str(folder), "--doc", str(doc)]) == 0
    assert capsys.readouterr().out.split() == [str(folder / "map.csv"),
                                               str(folder / "map.html"), str(doc)]
    table = pd.read_csv(folder / "map.csv")
    assert set(table.loc[table["method"] == "weak", "verdict"]) == {"best"}
    text = " ".join(doc.read_text().split())
    assert "generated from a run of the `small` grid" in text
    assert "- **weak** is best at 4 of 4 grid points (approach 2, lateral 2)" in text
    assert "python -m bench -m suite=map suite.grid=small suite.shards=2" in text


def test_the_map_writes_into_the_folder_out_names(small_map, tmp_path):
    r = subprocess.run([sys.executable, "-m", "reports", "map", str(small_map), "--out",
                        str(tmp_path / "elsewhere")], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert (tmp_path / "elsewhere" / "map.csv").read_bytes() == (
        small_map / "map.csv").read_bytes()
    assert (tmp_path / "elsewhere" / "map.html").is_file()
