"""The COLMAP reference (methods.colmap): mapper, refine and bound modes."""
from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass

import numpy as np
import pycolmap  # noqa: F401 - a required dependency: missing, it fails (never skips)
import pytest

from bench.scoring import score
from bench.types import (ConfigError, DegenerateError, InputError, Method, Reconstruction,
                         Sequence, Truth)
from datasets.projection import project
from datasets.synthetic import Approach, Orbit

from methods import colmap_db
from methods.colmap import MIRROR, Colmap, pinhole_view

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
    for name in ("mapper", "mapper_unverified", "refine"):
        s = score(noisy, METHODS[name].reconstruct(noisy))
        assert s["shape_rms"] == pytest.approx(s_bound["shape_rms"], rel=0.03)
        assert s["reproj_px"] == pytest.approx(s_bound["reproj_px"], rel=1e-6)


@pytest.mark.parametrize("name", ["mapper", "refine"])
def test_same_seed_same_numbers(noisy, name):
    a, b = (METHODS[name].reconstruct(noisy) for _ in range(2))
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


def test_narrow_baselines_need_distant_pairs():
    # 0.3 degrees per frame: adjacent pairs alone give no usable initial pair.
    seq = scene(np.random.default_rng(0), frames=11, points=50, step=0.3, sigma=1.0)
    with pytest.raises(DegenerateError, match="baselines too narrow"):
        Colmap(pairs=1).reconstruct(seq)
    assert not Colmap(pairs="all").reconstruct(seq).info["partial"]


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
    (dict(mode="refine"), ConfigError, "needs init"),
    (dict(mode="refine", init="affine_iterative"), ConfigError, "runner must resolve"),
])
def test_bad_parameters(clean, params, error, match):
    with pytest.raises(error, match=match):
        Colmap(**params).reconstruct(clean)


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
    record, _ = run_trial(Colmap(), seq, template, "block")
    assert record.status == "ok", record.error
    assert record.points == 314
    assert 0 < record.shape_rms_mirror < 0.1 and 0 < record.rot_err_deg < 180
    assert 0.3 < record.reproj_px < 1.0
    # The mapper's seed decides the basin: seed 0 ends in a local minimum at 0.90 px (shape
    # error 0.068 with the mirror), seed 1 in the truth's, at the bound's 0.344 px.
    best = score(seq, Colmap(seed=1).reconstruct(seq))
    bound = score(seq, Colmap(mode="bound").reconstruct(seq))
    assert best["shape_rms"] == pytest.approx(bound["shape_rms"], rel=1e-4)
    assert best["shape_rms"] < 0.006 and best["rot_err_deg"] < 1.1 and best["mirror_ok"]
    assert best["reproj_px"] == pytest.approx(bound["reproj_px"], rel=1e-6)
