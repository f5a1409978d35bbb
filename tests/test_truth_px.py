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
