"""The COLMAP reference (methods.colmap): mapper, refine and bound modes."""
from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from functools import partial

import numpy as np
import pycolmap  # noqa: F401 - a required dependency: missing, it fails (never skips)
import pytest

from bench.scoring import score
from bench.types import (ConfigError, DegenerateError, InputError, Method, Reconstruction,
                         Sequence, Truth)
from datasets.projection import project
from datasets.synthetic import Approach, Orbit
from methods import colmap_db
from methods.affine_iterative import AffineIterative
from methods.colmap import Colmap, pinhole_view
from methods.colmap_ba import bundle_adjust, undetermined
from methods.colmap_seed import MIRROR

K = np.array([[600.0, 0, 300], [0, 600, 300], [0, 0, 1]])


def rotation_y(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


def scene(rng: np.random.Generator, frames: int = 8, points: int = 40, step: float = 5.0,
          sigma: float = 0.0) -> Sequence:
    """A random object (radius ~1) at depth 6 turning by `step` degrees per frame, f = 600."""
    X = rng.uniform(-1, 1, (points, 3))
    X -= X.mean(axis=0)
    R = np.stack([rotation_y(step * m) @ rotation_y(-step * frames / 2) for m in range(frames)])
    t = np.tile([0.1, -0.2, 6.0], (frames, 1))
    x = project(X, R, t, K) + rng.normal(0, sigma, (frames, points, 2))
    return Sequence("scene", x, K, truth=Truth(X, R, t))


@dataclass
class AffineSeed(Method):
    """A stand-in affine method: the truth's shape and rotations, perturbed, no t_z."""

    camera = "intrinsics"
    accepts_missing = True
    mirrored: bool = False
    perturb: float = 0.0

    def reconstruct(self, sequence: Sequence) -> Reconstruction:
        rng = np.random.default_rng(7)
        X = sequence.truth.points + self.perturb * rng.normal(size=sequence.truth.points.shape)
        R = np.stack([r @ rotation_y(self.perturb * 20 * rng.normal())
                      for r in sequence.truth.R])
        if self.mirrored:
            X, R = -X, MIRROR @ R
        t = np.full((sequence.frames, 3), np.nan)
        return Reconstruction(points=X, R=R, t=t)


@pytest.fixture
def clean():
    return scene(np.random.default_rng(0))


@pytest.fixture
def noisy():
    return scene(np.random.default_rng(1), sigma=1.0)


METHODS = {
    "mapper": Colmap(),
    "mapper_unverified": Colmap(verify=False),
    "global": Colmap(mode="global"),
    "bound": Colmap(mode="bound"),
    "refine": Colmap(mode="refine", init=AffineSeed(perturb=0.05)),
    "refine_mirrored": Colmap(mode="refine", init=AffineSeed(mirrored=True, perturb=0.05)),
}


@pytest.mark.parametrize("name", METHODS)
def test_noise_free_recovers_the_truth(clean, name):
    rec = METHODS[name].reconstruct(clean)
    s = score(clean, rec)
    assert s["shape_rms"] < 1e-6
    assert s["reproj_px"] < 1e-6 and s["fit_px"] < 1e-6
    assert s["rot_err_deg"] < 1e-6
    assert rec.perspective and not rec.info["partial"]
    assert rec.info["converged"]


def test_refine_keeps_the_right_mirror_branch(clean):
    given = Colmap(mode="refine", init=AffineSeed(perturb=0.05)).reconstruct(clean)
    mirrored = Colmap(mode="refine", init=AffineSeed(mirrored=True, perturb=0.05)).reconstruct(clean)
    assert given.info["branch"] == "given" and mirrored.info["branch"] == "mirrored"
    for rec in (given, mirrored):
        costs = rec.info["branch_costs"]
        assert max(costs.values()) > 0.1 > 1e-6 > min(costs.values())
        assert rec.info["cost_before"] > 1.0 > 1e-6 > rec.info["cost_after"]


def test_noisy_modes_agree_with_the_bound(noisy):
    bound = Colmap(mode="bound").reconstruct(noisy)
    s_bound = score(noisy, bound)
    # sigma * sqrt(1 - parameters / residuals): 8 x 40 x 2 residuals, 40 x 3 + 8 x 6 - 7 dof
    assert 0.8 < s_bound["reproj_px"] < 0.95
    assert bound.info["cost_after"] == pytest.approx(s_bound["reproj_px"], rel=1e-9)
    for name in ("mapper", "mapper_unverified", "global", "refine"):
        s = score(noisy, METHODS[name].reconstruct(noisy))
        assert s["shape_rms"] == pytest.approx(s_bound["shape_rms"], rel=0.03)
        assert s["reproj_px"] == pytest.approx(s_bound["reproj_px"], rel=1e-6)


@pytest.mark.parametrize("name", ["mapper", "refine"])
def test_same_seed_same_numbers(noisy, name):
    a, b = (METHODS[name].reconstruct(noisy) for _ in range(2))
    assert a.info.get("start_costs") == b.info.get("start_costs")
    for x, y in ((a.points, b.points), (a.R, b.R), (a.t, b.t)):
        np.testing.assert_array_equal(x, y)


def test_mapper_handles_missing_entries(clean):
    tracks = clean.tracks.copy()
    rng = np.random.default_rng(3)
    hide = rng.random(tracks.shape[:2]) < 0.2
    hide[:, :5] = False
    tracks[hide] = np.nan
    tracks[1:, 0] = np.nan  # track 0 seen once: cannot be triangulated
    tracks[-1, 6:] = np.nan  # last frame sees 6 tracks: too few to register
    seq = Sequence("holes", tracks, K, truth=clean.truth)
    rec = Colmap().reconstruct(seq)
    assert rec.info["untriangulated_points"] == [0]
    assert rec.info["unregistered_frames"] == [clean.frames - 1]
    assert rec.info["partial"]
    assert "1 of 8 frames not registered, 1 of 40 tracks" in rec.info["partial_reason"]
    assert np.isnan(rec.points[0]).all() and np.isnan(rec.R[-1]).all()
    s = score(seq, rec)
    assert s["points"] == clean.points - 1
    assert s["shape_rms"] < 1e-6 and s["reproj_px"] < 1e-6


def test_mapper_escapes_the_reversed_minimum():
    # On this approach trial COLMAP's own initialisation lands in the mirror-reversed basin.
    seq = Approach().sequence(np.random.default_rng(1001))
    rec = Colmap().reconstruct(seq)
    bound = score(seq, Colmap(mode="bound").reconstruct(seq))
    assert rec.info["branch"] == "mirrored"
    assert score(seq, rec)["shape_rms"] == pytest.approx(bound["shape_rms"], rel=1e-4)


def test_narrow_baselines_need_distant_pairs_or_more_starts():
    # 0.3 degrees per frame: adjacent pairs alone give seed 0 no usable initial pair.
    seq = scene(np.random.default_rng(0), frames=11, points=50, step=0.3, sigma=1.0)
    with pytest.raises(DegenerateError, match="baselines too narrow"):
        Colmap(pairs=1, starts=1).reconstruct(seq)
    rec = Colmap(pairs=1).reconstruct(seq)  # starts 0 and 1 fail, the better of 2 and 3 wins
    info = rec.info
    assert sorted(info["start_errors"]) == [0, 1]
    assert "baselines too narrow" in info["start_errors"][0]
    costs = [c for c in info["start_costs"] if c is not None]
    assert len(costs) == 2 and info["start_costs"][info["start"]] == min(costs)
    bound = score(seq, Colmap(mode="bound").reconstruct(seq))
    assert score(seq, rec)["reproj_px"] == pytest.approx(bound["reproj_px"], rel=1e-9)
    assert not Colmap(pairs="all").reconstruct(seq).info["partial"]


def test_too_narrow_for_either_mapper():
    # 0.05 degrees per frame, 0.5 in all: the incremental mapper finds no initial pair; the
    # global one registers every frame but leaves all but one depth undetermined.
    seq = scene(np.random.default_rng(0), frames=11, points=50, step=0.05, sigma=1.0)
    with pytest.raises(DegenerateError, match="mapper made .* points .baselines too narrow"):
        Colmap().reconstruct(seq)
    with pytest.raises(DegenerateError, match="undetermined and fewer than 3 points remain"):
        Colmap(mode="global").reconstruct(seq)


def test_temporary_files_removed_even_on_failure(clean, tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    Colmap().reconstruct(clean)
    assert list(tmp_path.iterdir()) == []

    def broken(*args, **kwargs):
        raise RuntimeError("mapper crashed")

    monkeypatch.setattr(colmap_db.pycolmap, "incremental_mapping", broken)
    with pytest.raises(RuntimeError, match="mapper crashed"):
        Colmap().reconstruct(clean)
    assert list(tmp_path.iterdir()) == []


def glog_files(folder: str) -> set[str]:
    """glog's files of this process: [.]<program>.<host>.<user>.log.<LEVEL>.<time>.<pid>."""
    return {n for n in os.listdir(folder) if ".log." in n and n.endswith(f".{os.getpid()}")}


def test_no_log_files(clean, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    before = glog_files(tempfile.gettempdir())
    for name in ("mapper", "bound"):
        METHODS[name].reconstruct(clean)
    assert glog_files(tempfile.gettempdir()) == before
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("params, error, match", [
    (dict(mode="sfm"), ConfigError, "unknown mode"),
    (dict(pairs=0), ConfigError, "pairs"),
    (dict(pairs="some"), ConfigError, "pairs"),
    (dict(min_inliers=3), ConfigError, "min_inliers"),
    (dict(starts=0), ConfigError, "starts"),
    (dict(min_angle=-1.0), ConfigError, "min_angle"),
    (dict(cover="all"), ConfigError, "unknown cover"),
    (dict(mode="refine", init=AffineSeed(), init_missing="fill"), ConfigError, "init_missing"),
    (dict(mode="refine"), ConfigError, "needs init"),
    (dict(mode="refine", init="affine_iterative"), ConfigError, "runner must resolve"),
])
def test_bad_parameters(clean, params, error, match):
    with pytest.raises(error, match=match):
        Colmap(**params).reconstruct(clean)


def test_bundle_adjust_returns_each_point_on_its_track(clean):
    # From the noise-free truth (cost 0, the minimum) every adjusted point stays at its own
    # track's true point: a point read back onto another track would be ~1 away. Unposed
    # frames, NaN points and a point seen in one posed frame only stay NaN.
    tr = clean.truth
    tracks = clean.tracks.copy()
    tracks[:5, 7] = np.nan  # track 7: frames 5-7 only
    tracks[1:, 9] = np.nan  # track 9: seen once, left out
    seq = Sequence("holes", tracks, K, truth=tr)
    R, X = tr.R.copy(), tr.points.copy()
    R[6] = np.nan
    X[2] = np.nan
    R1, t1, X1, info = bundle_adjust(seq, R, tr.t, X, max_iterations=50, tolerance=1e-12)
    out = [2, 9]
    keep = np.setdiff1d(np.arange(seq.points), out)
    assert np.isnan(X1[out]).all() and np.isnan(R1[6]).all() and np.isnan(t1[6]).all()
    assert np.abs(X1[keep] - tr.points[keep]).max() < 1e-9
    assert np.abs(np.delete(t1, 6, axis=0) - np.delete(tr.t, 6, axis=0)).max() < 1e-9
    assert info["cost_after"] < 1e-9


def test_bound_needs_the_truth(clean):
    seq = Sequence("no truth", clean.tracks, K)
    with pytest.raises(InputError, match="needs the truth"):
        Colmap(mode="bound").reconstruct(seq)


def test_skewed_intrinsics_are_handled_by_an_exact_change_of_image_coordinates():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(5)
    X = rng.uniform(-1, 1, (30, 3))
    R = Rotation.from_rotvec(np.outer(np.linspace(0, 0.6, 6), [0.2, 1, 0.1])).as_matrix()
    t = np.tile([0.2, -0.1, 6.0], (6, 1))
    K = np.array([[600.0, -25.0, 300], [0, 610, 290], [0, 0, 1]])
    seq = Sequence("skew", project(X, R, t, K), K=K, truth=Truth(X, R, t))
    for mode in ("mapper", "bound"):
        out = score(seq, Colmap(mode=mode).reconstruct(seq))
        assert out["shape_rms"] < 1e-6 and out["reproj_px"] < 1e-6, (mode, out)


def off_axis(K: np.ndarray) -> Sequence:
    """An object seen 0.9 focal lengths below the principal point (K's y = -350): its tracks
    lie in y 59 to 432 px, as the VGG dinosaur's lie 0.5 to 0.7 focal lengths below its K's."""
    rng = np.random.default_rng(6)
    X = rng.uniform(-1, 1, (40, 3))
    X -= X.mean(axis=0)
    R = np.stack([rotation_y(5.0 * m - 20) for m in range(8)])
    t = np.tile([0.1, 5.4, 6.0], (8, 1))
    return Sequence("off axis", project(X, R, t, K), K, truth=Truth(X, R, t))


def test_principal_point_far_outside_the_tracks_moves_to_their_centre_exactly():
    K = np.array([[600.0, 0, 300], [0, 610, -350], [0, 0, 1]])
    seq = off_axis(K)
    view = pinhole_view(seq)
    low, high = np.nanmin(seq.tracks, axis=(0, 1)), np.nanmax(seq.tracks, axis=(0, 1))
    assert low[1] > 50  # the principal point lies far outside the tracks
    assert view.K.shape == (3, 3)
    np.testing.assert_array_equal(view.K[:2, :2], K[:2, :2])
    np.testing.assert_allclose(view.K[:2, 2], (low + high) / 2, rtol=0, atol=1e-12)
    back = K @ np.linalg.inv(view.K)  # u' = K0 K^-1 u, so u = K K0^-1 u'
    u = np.einsum("ij,mnj->mni", back[:2, :2], view.tracks) + back[:2, 2]
    np.testing.assert_allclose(u, seq.tracks, rtol=0, atol=1e-10)
    for mode in ("mapper", "bound"):
        rec = Colmap(mode=mode).reconstruct(seq)
        out = score(seq, rec)  # in the original K and pixels
        assert out["shape_rms"] < 1e-6 and out["rot_err_deg"] < 1e-6, (mode, out)
        assert out["reproj_px"] < 1e-6 and out["fit_px"] < 1e-6, (mode, out)
        assert out["points"] == 40 and not rec.info["partial"]


def test_per_frame_intrinsics_keep_their_shape():
    K = np.array([[600.0, 0, 300], [0, 610, -350], [0, 0, 1]])
    seq = off_axis(K)
    seq = Sequence(seq.name, seq.tracks, np.tile(K, (8, 1, 1)), truth=seq.truth)
    view = pinhole_view(seq)
    assert view.K.shape == (8, 3, 3)
    np.testing.assert_array_equal(view.K, np.tile(pinhole_view(off_axis(K)).K, (8, 1, 1)))


def test_a_pinhole_view_of_a_pinhole_sequence_is_the_sequence(clean):
    assert pinhole_view(clean) is clean
    orbit = Orbit().sequence(np.random.default_rng(0))  # off-axis: (300, 300) left of x 301+
    assert np.nanmin(orbit.tracks[..., 0]) > orbit.K[0, 2]
    assert pinhole_view(orbit) is orbit
    assert pinhole_view(Sequence("no K", clean.tracks)).K is None


@pytest.mark.recorded
def test_dino_with_its_cameras(data_root):
    from bench.runner import run_trial
    from datasets.recorded import Dino

    seq = Dino(data_root).sequence(None)  # principal point (290, -1071): outside the images
    template = dict(method="colmap", dataset="dino", trial=0, seed=0)
    record, rec = run_trial(Colmap(), seq, template, "block")
    assert record.status == "ok", record.error
    # every track of the truth: 319 less the 5 that the raw files' own DLT puts beyond 2 px
    # (tests/test_recorded.py)
    assert record.points == seq.points == 314
    # The mapper's seed decides the basin: seed 0 ends in a local minimum at 0.90 px (shape
    # error 0.068 with the mirror), seeds 1 to 3 in the truth's, at the cost of the bound
    # (the adjustment started from the truth), 0.344 px; of equal costs the first start wins.
    bound_rec = Colmap(mode="bound").reconstruct(seq)
    truths = bound_rec.info["cost_after"]
    costs = rec.info["start_costs"]
    assert costs[0] > 2 * truths
    assert costs[1:] == pytest.approx([truths] * 3, abs=1e-9)
    assert rec.info["start"] == 1
    bound = score(seq, bound_rec)
    best = score(seq, rec)
    assert best["shape_rms"] == pytest.approx(bound["shape_rms"], rel=1e-4)
    assert best["shape_rms"] < 0.006 and best["rot_err_deg"] < 1.1 and best["mirror_ok"]
    assert best["reproj_px"] == pytest.approx(bound["reproj_px"], rel=1e-6)


def two_view(clean: Sequence) -> Sequence:
    """`clean` with tracks 30-39 seen in two frames only, four frames (20 degrees) apart:
    COLMAP's mapper ignores two-view tracks, the coverage step adds them."""
    tracks = clean.tracks.copy()
    for j, n in enumerate(range(30, 40)):
        keep = [j % 4, j % 4 + 4]
        tracks[np.setdiff1d(np.arange(clean.frames), keep), n] = np.nan
    return Sequence("two-view", tracks, K, truth=clean.truth)


@pytest.mark.parametrize("cover", ["triangulate", "joint"])
def test_coverage_step_adds_the_tracks_the_mapper_left_out(clean, cover):
    seq = two_view(clean)
    rec = Colmap(cover=cover).reconstruct(seq)
    assert rec.info["mapped_points"] == 30  # the mapper's own result
    s = score(seq, rec)
    assert s["points"] == 40 and not rec.info["partial"] and rec.info["undetermined"] == 0
    assert s["reproj_px"] < 1e-6 and s["shape_rms"] < 1e-6


def test_without_the_coverage_step_the_mapper_keeps_its_own_points(clean):
    seq = two_view(clean)
    rec = Colmap(cover="none").reconstruct(seq)
    assert rec.info["mapped_points"] == 30
    assert rec.info["untriangulated_points"] == list(range(30, 40))  # the two-view tracks
    assert "undetermined" not in rec.info  # nothing was triangulated that could be
    assert rec.info["partial"] and "10 of 40 tracks not triangulated" in rec.info[
        "partial_reason"]
    s = score(seq, rec)
    assert s["points"] == 30 and s["reproj_px"] < 1e-6 and s["shape_rms"] < 1e-6


@dataclass
class Broken(AffineSeed):
    """AffineSeed with one fault: no rotations, one frame that sees only one point of the
    shape, or frame 2's rotation turned half about the optical axis (its image upside down:
    a negative scale)."""

    fault: str = ""

    def reconstruct(self, sequence: Sequence) -> Reconstruction:
        rec = super().reconstruct(sequence)
        if self.fault == "no poses":
            return Reconstruction(points=rec.points)
        if self.fault == "one point":
            rec.points[1:] = np.nan
        if self.fault == "upside down":
            rec.R[2] = np.diag([-1.0, -1.0, 1.0]) @ rec.R[2]
        return rec


@pytest.mark.parametrize("fault, error, words", [
    ("no poses", InputError, "init Broken gives no camera poses to start from"),
    ("one point", DegenerateError, "a frame of the seed sees fewer than 2 of its points"),
    ("upside down", DegenerateError, "camera of frame 2 has a non-positive scale"),
])
def test_refine_refuses_a_seed_it_cannot_start_from(clean, fault, error, words):
    with pytest.raises(error, match=words):
        Colmap(mode="refine", init=Broken(fault=fault)).reconstruct(clean)


def test_bundle_adjustment_refuses_what_cannot_determine_a_shape(clean):
    tr = clean.truth
    # all cameras about one centre: the same t after the same rotation, R varies
    centre = np.array([0.0, 0.0, -6.0])
    t_one = -np.einsum("mij,j->mi", tr.R, centre)
    one = Sequence("one centre", project(tr.points, tr.R, t_one, K), K,
                   truth=Truth(tr.points, tr.R, t_one))
    with pytest.raises(DegenerateError, match="all frames share one camera centre"):
        Colmap(mode="bound").reconstruct(one)
    # the adjustment itself, from starts with NaN frames and points (unposed, untriangulated)
    adjust = partial(bundle_adjust, clean, max_iterations=50, tolerance=1e-10)
    R = tr.R.copy()
    R[1:] = np.nan  # one posed frame: no point is seen twice
    with pytest.raises(DegenerateError, match="1 posed frames and 0 points seen twice; at "
                                              "least 2 and 3 needed"):
        adjust(R, tr.t, tr.points)
    R[1] = tr.R[1]
    X = tr.points.copy()
    X[3:] = np.nan  # 2 posed frames, 3 points: 12 numbers for 6 x 2 + 3 x 3 - 7 = 14 unknowns
    with pytest.raises(DegenerateError, match="6 observations of 3 distinct tracks in 2 "
                                              "frames cannot determine 14 unknowns"):
        adjust(R, tr.t, X)


def test_global_mapper_coverage_step(clean):
    seq = two_view(clean)
    rec = Colmap(mode="global").reconstruct(seq)
    s = score(seq, rec)
    assert rec.info["mapped_points"] == 30  # the global mapper keeps tracks of 3 views or more
    assert s["points"] == 40 and s["reproj_px"] < 1e-6 and s["shape_rms"] < 1e-6


def test_a_point_of_undetermined_depth_is_listed(clean):
    # One more point 1e5 object radii away along the mean viewing direction: the camera
    # centres are at most 3.6 apart, so its rays meet at ~0.002 degrees, under min_angle.
    tr = clean.truth
    centres = -np.einsum("mji,mj->mi", tr.R, tr.t)
    axis = tr.R[:, 2].mean(axis=0)
    X = np.vstack([tr.points, centres.mean(axis=0) + 1e5 * axis / np.linalg.norm(axis)])
    seq = Sequence("far", project(X, tr.R, tr.t, K), K, truth=Truth(X, tr.R, tr.t))
    rec = Colmap().reconstruct(seq)
    assert rec.info["undetermined_points"] == [40] and rec.info["undetermined"] == 1
    assert rec.info["partial"] and "1 of 41 tracks" in rec.info["partial_reason"]
    assert np.isnan(rec.points[40]).all()
    s = score(seq, rec)
    assert s["points"] == 40 and s["shape_rms"] < 1e-6


def test_undetermined_by_angle_and_by_depth():
    # Two cameras looking down z from (-1, 0, 0) and (1, 0, 0): a point at (0, 0, Z) is seen
    # under 2 atan(1 / Z) degrees; one at z = -5 is behind both. A third frame is not posed.
    R = np.stack([np.eye(3)] * 2 + [np.full((3, 3), np.nan)])
    t = np.array([[1.0, 0, 0], [-1.0, 0, 0], [np.nan] * 3])  # x_cam = X + t: centres -t
    X = np.array([[0, 0, 10.0], [0, 0, 100.0], [0, 0, 1000.0], [0.1, 0, -5.0]])
    seq = Sequence("two", np.zeros((3, 4, 2)), K)
    angle = np.degrees(2 * np.arctan(1 / 1000))  # 0.1146 degrees; 1.146 at Z = 100
    np.testing.assert_array_equal(undetermined(seq, R, t, X, 0.5), [False, False, True, True])
    np.testing.assert_array_equal(undetermined(seq, R, t, X, angle * 0.999),
                                  [False, False, False, True])
    np.testing.assert_array_equal(undetermined(seq, R, t, X, angle * 1.001),
                                  [False, False, True, True])


def test_multi_start_keeps_the_most_frames_then_points_then_the_lowest_cost(clean, monkeypatch):
    R, t, X = clean.truth.R, clean.truth.t, clean.truth.points
    fewer = R.copy()
    fewer[0] = np.nan
    canned = {0: (R, t, X, 3.0), 1: (R, t, X, 1.0), 2: (fewer, t, X, 0.5),
              3: (R, t, X, 1.0 + 1e-12), 4: (R, t, X[:-1], 0.1)}

    def start(self, sequence, folder, seed, hint):
        R, t, X, cost = canned[seed]
        X = np.vstack([X, np.full((sequence.points - len(X), 3), np.nan)])
        return R, t, X, dict(cost_after=cost)

    monkeypatch.setattr(Colmap, "_start", start)
    rec = Colmap(starts=5).reconstruct(clean)
    # seed 2 registers fewer frames, seed 4 fewer points; 1 and 3 tie to 1e-9 px: the first
    assert rec.info["start"] == 1 and rec.info["start_seeds"] == [0, 1, 2, 3, 4]
    assert rec.info["start_costs"] == [3.0, 1.0, 0.5, 1.0 + 1e-12, 0.1]
    assert Colmap(starts=2, seed=3).reconstruct(clean).info["start"] == 0  # seed 3


def test_refine_runs_an_init_that_needs_complete_tracks_on_incomplete_ones(clean):
    tracks = clean.tracks.copy()
    hide = np.random.default_rng(4).random(tracks.shape[:2]) < 0.15
    tracks[hide] = np.nan
    seq = Sequence("holes", tracks, K, truth=clean.truth)
    with pytest.raises(InputError, match="needs complete tracks; .* missing=complete"):
        Colmap(mode="refine", init=AffineIterative()).reconstruct(seq)
    for missing, points in (("complete", 40), ("block", int((~hide).all(axis=0).sum()))):
        rec = Colmap(mode="refine", init=AffineIterative(), init_missing=missing).reconstruct(seq)
        s = score(seq, rec)
        assert s["points"] == points and s["shape_rms"] < 1e-6 and s["reproj_px"] < 1e-6


def test_the_runner_gives_refine_the_cells_missing():
    from omegaconf import OmegaConf

    from bench.runner import resolve_init

    def compose(name):
        return OmegaConf.create({"_target_": "methods.affine_iterative.AffineIterative"})

    method = resolve_init(Colmap(mode="refine", init="affine_iterative"), compose, "complete")
    assert isinstance(method.init, AffineIterative) and method.init_missing == "complete"
    kept = resolve_init(Colmap(mode="refine", init="affine_iterative", init_missing="block"),
                        compose, "complete")
    assert kept.init_missing == "block"
