"""truth_px: the method's model images against the noise-free true images, unseen entries too."""
from __future__ import annotations

import math

import numpy as np
import pytest

from bench.conformance import model_sequence, with_params
from bench.scoring import score
from bench.types import Reconstruction, Sequence, Truth
from methods.affine_iterative import AffineIterative
from methods.orthographic import Orthographic
from methods.para import Para
from methods.symmetric import Symmetric
from methods.weak import Weak

AFFINE = [Orthographic(), Weak(), Para(), Symmetric(), AffineIterative()]


def _ids(methods):
    return [type(m).__name__ for m in methods]


@pytest.mark.parametrize("method", AFFINE, ids=_ids(AFFINE))
def test_zero_on_noise_free_images_of_its_own_model(method):
    seq = model_sequence(method.exact_model, np.random.default_rng(3))
    assert seq.truth.images is not None and np.array_equal(seq.truth.images, seq.tracks)
    rec = with_params(method, method.exact_params).reconstruct(seq)
    assert score(seq, rec)["truth_px"] < 1e-6


@pytest.mark.parametrize("method", AFFINE, ids=_ids(AFFINE))
def test_below_fit_px_with_noise(method):
    # The fit absorbs part of the 1 px of noise (so fit_px is below it on the model's own
    # images) and carries the rest into its images, which truth_px measures.
    for seed in range(5):
        seq = model_sequence(method.exact_model, np.random.default_rng(seed), noise=1.0)
        assert not np.allclose(seq.truth.images, seq.tracks)
        s = score(seq, method.reconstruct(seq))
        assert 0.2 < s["truth_px"] < s["fit_px"], (seed, s)


def _square(M=3, N=4) -> Sequence:
    images = np.arange(M * N * 2, dtype=float).reshape(M, N, 2) * 7.0 % 97.0
    tracks = images + 0.5
    tracks[0, 0] = np.nan  # point 0 unseen in frame 0
    return Sequence("square", tracks, truth=Truth(images=images))


def test_counts_unseen_entries_and_leaves_out_unreconstructed_points():
    seq = _square()
    fitted = seq.truth.images.copy()
    fitted[0, 0, 0] += 2.0  # wrong only where the point is not observed
    points = np.zeros((4, 3))
    rec = Reconstruction(points=points, fitted=fitted)
    s = score(seq, rec)
    assert s["truth_px"] == pytest.approx(math.sqrt(4.0 / 24.0), abs=1e-12)
    assert s["fit_px"] == pytest.approx(0.5, abs=1e-12)  # observed entries only
    fitted[:, 3] = np.nan  # point 3 not reconstructed: not scored
    fitted[1, 2, 1] += 3.0
    s = score(seq, Reconstruction(points=points, fitted=fitted))
    assert s["truth_px"] == pytest.approx(math.sqrt((4.0 + 9.0) / 18.0), abs=1e-12)


def test_nan_without_image_truth():
    seq = _square()
    bare = Sequence("bare", seq.tracks)
    rec = Reconstruction(points=np.zeros((4, 3)), fitted=seq.truth.images)
    assert math.isnan(score(bare, rec)["truth_px"])
    assert math.isnan(score(seq, Reconstruction(points=np.zeros((4, 3))))["truth_px"])


def test_subset_keeps_images_in_step():
    seq = _square()
    sub = seq.subset(points=np.array([3, 1, 0, 2]), frames=np.array([2, 0, 1]))
    assert np.array_equal(sub.truth.images, seq.truth.images[[2, 0, 1]][:, [3, 1, 0, 2]])


def test_perspective_reprojection_is_the_model_image():
    seq = model_sequence("perspective", np.random.default_rng(0), noise=1.0)
    tr = seq.truth
    rec = Reconstruction(points=tr.points, R=tr.R, t=tr.t, perspective=True)
    s = score(seq, rec)  # the true camera: its reprojection is the true image
    assert s["truth_px"] < 1e-9 and 0.8 < s["reproj_px"] < 1.2


def test_saved_reconstruction_keeps_the_image_truth(tmp_path):
    from bench.runner import save_reconstruction
    from datasets.seqfile import load_sequence

    seq = model_sequence("weak", np.random.default_rng(1), noise=1.0)
    rec = Weak().reconstruct(seq)
    save_reconstruction(tmp_path / "r.npz", seq, rec)
    back = load_sequence(tmp_path / "r.npz")
    assert back.truth.images.tobytes() == seq.truth.images.tobytes()
    assert score(back, rec)["truth_px"] == score(seq, rec)["truth_px"]


# --------------------------------------------------------------------------- on the image
def _split_scene(image_size=(100.0, 100.0)) -> tuple[Sequence, np.ndarray]:
    """3 frames x 4 points whose true images are given by hand in a 100 x 100 image, all
    inside but (1, 2) at x = 150 and (2, 3) at y = -5, (0, 1) on the edge x = 100 (inside);
    3-D truth with R = I, t = (0, 0, 5, 5, 2): point 0 at z = -3 has depth 2, 2, -1, so it is
    behind the camera in frame 2 (its image (10, 10) looks inside). Returns the sequence
    and the model images: the truth plus 3 px in x at the inside entry (0, 2), and 4 px in
    x at (1, 2), 12 px in y at (2, 3), (5, 6) px at (2, 0)."""
    images = np.array([[[10, 10], [100, 20], [30, 30], [40, 40]],
                       [[15, 10], [60, 20], [150, 30], [40, 45]],
                       [[10, 10], [60, 25], [30, 35], [40, -5]]], dtype=float)
    points = np.array([[0, 0, -3], [1, 0, 0], [0, 1, 0], [1, 1, 1]], dtype=float)
    R = np.broadcast_to(np.eye(3), (3, 3, 3)).copy()
    t = np.array([[0, 0, 5], [0, 0, 5], [0, 0, 2]], dtype=float)
    seq = Sequence("split", images + 0.25, truth=Truth(points, R, t, images),
                   image_size=image_size)
    model = images.copy()
    model[0, 2, 0] += 3.0
    model[1, 2, 0] += 4.0
    model[2, 3, 1] += 12.0
    model[2, 0] += (5.0, 6.0)
    return seq, model


def test_truth_px_counts_only_the_entries_in_the_image_and_in_front():
    seq, model = _split_scene()
    s = score(seq, Reconstruction(seq.truth.points.copy(), fitted=model))
    # inside and in front: 12 - 3 entries, 18 coordinates, one of them off by 3 px
    assert s["truth_px"] == pytest.approx(math.sqrt(9.0 / 18.0), abs=1e-12)
    # apart: (1, 2) 4 px, (2, 3) 12 px, (2, 0) 5 and 6 px over 6 coordinates
    assert s["truth_px_outside"] == pytest.approx(math.sqrt((16 + 144 + 25 + 36) / 6.0),
                                                  abs=1e-12)
    assert s["outside_entries"] == 3
    # point 3 not reconstructed: its outside entry (2, 3) is not scored or counted
    part = model.copy()
    part[:, 3] = np.nan
    points = seq.truth.points.copy()
    s = score(seq, Reconstruction(points, fitted=part))
    assert s["truth_px"] == pytest.approx(math.sqrt(9.0 / 14.0), abs=1e-12)
    assert s["truth_px_outside"] == pytest.approx(math.sqrt((16 + 25 + 36) / 4.0), abs=1e-12)
    assert s["outside_entries"] == 2


def test_an_unknown_image_size_leaves_only_the_points_behind_the_camera_apart():
    seq, model = _split_scene(image_size=None)
    s = score(seq, Reconstruction(seq.truth.points.copy(), fitted=model))
    # only (2, 0) is apart; inside: 3 px, 4 px in x and 12 px in y over 22 coordinates
    assert s["outside_entries"] == 1
    assert s["truth_px_outside"] == pytest.approx(math.sqrt((25 + 36) / 2.0), abs=1e-12)
    assert s["truth_px"] == pytest.approx(math.sqrt((9 + 16 + 144) / 22.0), abs=1e-12)


def test_pixel_completeness_counts_the_image_truth_in_the_image_only():
    """Image truth only (no 3-D truth), 5 points in a 100 x 100 image: point 0 is 50 px off
    where its true image is outside (frame 1, x = 120), exact elsewhere; points 1-3 exact;
    point 4's true images are all outside (x = 200): it leaves the total. Every point left
    is within 2 px: completeness 1 and auc 1 (with point 0's outside entry it would be
    sqrt(50^2 / 3) = 28.9 px off, a miss)."""
    M, N = 3, 5
    images = np.stack(np.meshgrid(np.arange(N) * 15.0 + 10, np.arange(M) * 20.0 + 10),
                      axis=-1)  # (M, N, 2): x by point, y by frame, all inside
    images[1, 0, 0] = 120.0
    images[:, 4, 0] = 200.0
    seq = Sequence("px", images + 0.25, truth=Truth(images=images), image_size=(100, 100))
    model = images.copy()
    model[1, 0, 0] += 50.0
    s = score(seq, Reconstruction(np.zeros((N, 3)), fitted=model))
    assert (s["completeness"], s["auc"]) == (1.0, 1.0)
    assert s["truth_px"] == 0.0 and s["outside_entries"] == 4
    assert s["truth_px_outside"] == pytest.approx(math.sqrt(2500.0 / 8.0), abs=1e-12)
