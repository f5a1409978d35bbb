"""The advice (suite=advise): where a reconstruction sits on the map, on hand-made exact
scenes; the evidence against a reference; the recommendation rule; and the whole command
on a generated sequence written to a file without its truth."""
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from datasets.seqfile import save_sequence
from datasets.synthetic import Grid
from reports.advice import evidence, position
from reports.advice.recommend import recommend
from reports.advice.stored import load_stored

FIXED = {"image_radius": 0.2, "image_size": [600, 600]}
AXES = {"motion": ["approach", "lateral", "orbit"], "depth_ratio": [1.25, 2.5, 5, 10],
        "offset": [0, 0.1, 0.25, 0.5], "noise": [0.1, 0.5, 2, 6], "missing": [0, 0.25, 0.5]}


def octahedron(r: float) -> np.ndarray:
    """6 points at distance r on the axes: centroid 0, RMS radius r."""
    return np.vstack([np.eye(3) * r, -np.eye(3) * r])


def scene(t: np.ndarray, f: float = 600.0, c: float = 300.0) -> dict:
    """A reference of the octahedron of RMS radius sqrt(3/5) (the ball of radius 1's),
    seen without noise by cameras R = I at translations t (M, 3), K = (f, c)."""
    X = octahedron(math.sqrt(3 / 5))
    K = np.array([[f, 0, c], [0, f, c], [0, 0, 1.0]])
    x = (X[None] + t[:, None]) @ K.T
    tracks = x[..., :2] / x[..., 2:]
    return {"tracks": tracks, "K": K, "points3d": X, "R": np.tile(np.eye(3), (len(t), 1, 1)),
            "t": t}


def test_depth_ratio_offset_and_noise_free_scores_are_exact():
    # the centroid at depth 10 in every frame, x = 1.5: image x = 600 * 1.5 / 10 = 90 px off
    # the principal point = 0.3 half-widths; the ball's diameter 2: depth_ratio 5
    t = np.tile([1.5, 0.0, 10.0], (4, 1))
    where = position.estimate(scene(t), [600, 600], FIXED)
    assert where["depth_ratio"] == pytest.approx(5.0, abs=1e-12)
    assert where["offset"] == pytest.approx(0.3, abs=1e-12)
    assert where["noise"] == pytest.approx(0.0, abs=1e-9)
    assert where["missing"] == 0.0
    assert where["motion"] == "orbit"  # neither its depth nor its image moves
    # the object's image radius f r / depth = 600 / 10 = 60 px, the map's own
    assert where["image_radius_px"] == pytest.approx(60.0)


def test_the_motion_family_follows_the_depth_change_and_the_drift():
    z = np.linspace(20.0, 10.0, 5)  # depth halves: approach
    assert position.estimate(scene(np.c_[0 * z, 0 * z, z]), None, FIXED)["motion"] == "approach"
    # constant depth 10, x from -1.5 to 1.5: the image moves 600 * 3 / 10 = 180 px across,
    # 0.6 half-widths: lateral
    x = np.linspace(-1.5, 1.5, 5)
    lateral = position.estimate(scene(np.c_[x, 0 * x, 10 + 0 * x]), None, FIXED)
    assert lateral["motion"] == "lateral" and lateral["drift"] == pytest.approx(0.6)
    assert lateral["offset"] == pytest.approx(0.0)  # its path passes the principal point


def test_noise_is_the_unbiased_reprojection_sigma_scaled_to_the_maps_image():
    t = np.tile([0.0, 0.0, 5.0], (6, 1))  # object image radius 600 / 5 = 120 px: twice the map's
    ref = scene(t)
    rng = np.random.default_rng(0)
    ref["tracks"] = ref["tracks"] + rng.normal(0, 1.0, ref["tracks"].shape)
    where = position.estimate(ref, [600, 600], FIXED)
    # the residuals of the true scene are the noise itself: sigma from them, over
    # 2P - 6M - 3N + 7 = 72 - 36 - 18 + 7 = 25 degrees of freedom
    d = ref["tracks"] - scene(t)["tracks"]
    assert where["sigma_px"] == pytest.approx(math.sqrt((d ** 2).sum() / 25))
    assert where["noise"] == pytest.approx(where["sigma_px"] * 60 / 120)


def test_missing_share_and_the_image_width_fallback():
    ref = scene(np.tile([0.0, 0.0, 10.0], (4, 1)))
    ref["tracks"][0, :3] = np.nan  # 3 of 24 entries
    where = position.estimate(ref, None, FIXED)
    assert where["missing"] == pytest.approx(3 / 24)
    assert where["image_width"] == 600 and where["image_width_from"] == "twice the principal point"


def test_nearest_grid_point_and_outside():
    point, outside = position.nearest({"motion": "lateral", "depth_ratio": 3.4, "offset": 0.2,
                                       "noise": 1.1, "missing": 0.1}, AXES)
    # log scale: 3.4 < sqrt(2.5 * 5) = 3.54, so 2.5; 1.1 > sqrt(0.5 * 2) = 1, so 2;
    # linear: 0.2 -> 0.25, 0.1 -> 0
    assert point == {"motion": "lateral", "depth_ratio": 2.5, "offset": 0.25, "noise": 2,
                     "missing": 0}
    assert outside == []
    # beyond the end by more than half the last step: 10 * sqrt(2) = 14.1 on depth_ratio
    _, outside = position.nearest({"motion": "orbit", "depth_ratio": 14.0, "offset": 0.6,
                                   "noise": 0.1, "missing": 0.7}, AXES)
    assert outside == ["missing 0.7 is above the grid's largest, 0.5"]
    _, outside = position.nearest({"motion": "orbit", "depth_ratio": 15.0, "offset": 0.7,
                                   "noise": 0.04, "missing": 0}, AXES)
    assert [o.split()[0] for o in outside] == ["depth_ratio", "offset", "noise"]


def test_neighbours_are_the_bracketing_grid_values():
    around = position.neighbours({"motion": "orbit", "depth_ratio": 3.0, "offset": 0.1,
                                  "noise": 9.0, "missing": 0.3}, AXES)
    assert len(around) == 2 * 1 * 1 * 2  # 2.5 | 5; 0.1 exactly; 6 (beyond); 0.25 | 0.5
    assert {p["depth_ratio"] for p in around} == {2.5, 5}
    assert {p["noise"] for p in around} == {6} and {p["missing"] for p in around} == {0.25, 0.5}


# --------------------------------------------------------------------------- evidence
def test_an_exact_similarity_copy_is_at_distance_zero_and_a_bent_one_farther():
    rng = np.random.default_rng(1)
    ref = rng.normal(size=(200, 3))
    c, s = math.cos(0.3), math.sin(0.3)
    copy = 2.5 * ref @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T + 4.0
    bent = ref + rng.normal(0, 0.2, ref.shape)
    out = evidence.distances(ref, {"copy": copy, "bent": bent, "none": None})
    assert out["copy"][0] < 1e-12 and out["copy"][1] == "closest"
    assert out["bent"][1] == "farther" and out["bent"][2] > 0
    assert out["none"][1] == "failed" and out[None] == 200


def test_equal_shapes_are_equivalent_and_common_points_only():
    rng = np.random.default_rng(2)
    ref = rng.normal(size=(300, 3))
    a = ref + rng.normal(0, 0.01, ref.shape)
    b = a.copy()
    b[:10] = np.nan  # b lacks 10 points: both are scored on the other 290
    out = evidence.distances(ref, {"a": a, "b": b})
    assert out[None] == 290
    assert out["a"][0] == pytest.approx(out["b"][0], abs=1e-15)
    assert {out["a"][1], out["b"][1]} == {"closest", "equivalent"}


def test_a_margin_widens_the_minimum_effect():
    rng = np.random.default_rng(3)
    ref = rng.normal(size=(300, 3))
    near = ref + rng.normal(0, 0.01, ref.shape)
    far = ref + rng.normal(0, 0.05, ref.shape)
    assert evidence.distances(ref, {"near": near, "far": far})["far"][1] == "farther"
    # a reference with a typical error r = 0.1: shapes 0.04 apart may both be 0.1 from the
    # truth, so within a margin 2 r they are equivalent
    wide = evidence.distances(ref, {"near": near, "far": far}, margin=0.2)
    assert wide["far"][1] == "equivalent" and wide["min_effect"] == 0.2


# --------------------------------------------------------------------------- the rule
def test_the_map_decides_among_the_measured_equivalents():
    measured = {"weak": "closest", "para": "equivalent", "affine_iterative": "equivalent",
                "orthographic": "farther"}
    distance = {"weak": 0.10, "para": 0.101, "affine_iterative": 0.102, "orthographic": 0.3}
    verdicts = {"weak": "worse", "para": "equivalent", "affine_iterative": "best",
                "orthographic": "best"}
    won, reasons = recommend(measured, distance, verdicts)
    assert won == "affine_iterative"  # orthographic, the map's own best here, is out
    assert "orthographic farther" in reasons[0]


def test_inconclusive_is_out_and_outside_the_grid_the_closest_wins():
    measured = {"weak": "closest", "affine_iterative": "inconclusive"}
    distance = {"weak": 0.2, "affine_iterative": 0.25}
    won, _ = recommend(measured, distance, {"weak": "worse", "affine_iterative": "best"})
    assert won == "weak"
    won, reasons = recommend({"weak": "equivalent", "para": "closest"},
                             {"weak": 0.11, "para": 0.1}, None)
    assert won == "para" and "outside the map's grid" in reasons[0]
    assert recommend({"weak": "failed"}, {"weak": math.nan}, None)[0] is None


# --------------------------------------------------------------------------- the command
def test_a_generated_sequence_without_truth_gets_the_maps_winner(tmp_path):
    """A grid point's trial 0, written to a file without its truth: the advice places it at
    that grid point and recommends the stored map's best there."""
    stored, about = load_stored()
    # the map's best there is orthographic, every other method worse (docs/map.md: the
    # weak-perspective limit of a lateral motion)
    point = {"motion": "lateral", "depth_ratio": 40, "offset": 0.1, "noise": 2, "missing": 0}
    at = stored
    for axis, value in point.items():
        at = at[at[axis] == value]
    winner = next(m for m in about["methods"] if at[f"{m}_verdict"].iloc[0] == "best")
    assert winner == "orthographic"
    seq = Grid(**point).sequence(np.random.default_rng(np.random.SeedSequence([0, 0])))
    seq.truth = None
    save_sequence(seq, tmp_path / "seq.npz")
    run = tmp_path / "advice"
    proc = subprocess.run([sys.executable, "-m", "bench", "suite=advise", "dataset=file",
                           f"dataset.path={tmp_path / 'seq.npz'}", f"hydra.run.dir={run}",
                           "progress=false"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    table = pd.read_csv(run / "advice.csv")
    assert table.loc[table["recommended"], "method"].tolist() == [winner]
    md = (run / "advice.md").read_text()
    assert "The nearest grid point of the map is motion=lateral, depth_ratio=40, offset=0.1, " \
           "noise=2, missing=0" in md
    assert (run / "advice.html").read_text().count(f"Recommended camera model: {winner}") == 1


@pytest.mark.parametrize(("args", "message"), [
    (["dataset=file", "dataset.path=NOFILE.npz"], "no such file"),
    (["dataset=file", "dataset.path=NOK"], "without K"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, args, message):
    if "dataset.path=NOK" in args:
        seq = Grid().sequence(np.random.default_rng(0))
        seq.K, seq.truth = None, None
        save_sequence(seq, tmp_path / "nok.npz")
        args = ["dataset=file", f"dataset.path={tmp_path / 'nok.npz'}"]
    else:
        args = [a.replace("NOFILE", str(tmp_path / "nofile")) for a in args]
    run = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "bench", "suite=advise", *args,
                           f"hydra.run.dir={run}", "progress=false"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and message in lines[0]
    assert not run.exists()  # nothing half-written


def test_a_folder_that_holds_results_is_refused(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "results.csv").write_text("method\n")
    proc = subprocess.run([sys.executable, "-m", "bench", "suite=advise", "dataset=lateral",
                           f"hydra.run.dir={run}", "progress=false"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and "already holds results" in proc.stderr, proc.stderr
    assert (run / "results.csv").read_text() == "method\n"  # left as it was
