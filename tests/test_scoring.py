"""Scoring: the similarity-aligned RMS of Kanatani et al. (2007) Sect. 6 and its variants."""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bench.scoring import _det3, _rank_2, align_rms, pixel_rms, rotation_error_deg, score
from bench.types import DegenerateError, InputError, Reconstruction, Sequence, Truth

rng = np.random.default_rng(7)
X = rng.normal(size=(40, 3)) * [1.0, 0.7, 0.4]


def similarity(points, seed):
    r = np.random.default_rng(seed)
    R = Rotation.random(random_state=r.integers(1 << 30)).as_matrix()
    return 3.7 * points @ R.T + r.normal(size=3) * 10


@pytest.mark.parametrize("seed", range(5))
def test_similarity_transform_of_truth_scores_zero(seed):
    Y = similarity(X, seed)
    assert align_rms(X, Y) < 1e-12
    assert align_rms(X, Y, mirror=True) < 1e-12


def test_mirrored_truth_scores_zero_only_with_mirror():
    Y = similarity(X * [1, 1, -1], 3)
    assert align_rms(X, Y, mirror=True) < 1e-12
    assert align_rms(X, Y) > 0.3


def test_known_value_of_a_perturbed_shape():
    # Perturb a normalized shape orthogonally to every similarity motion: the score is
    # the RMS of the perturbation (computed independently of the Kabsch solution).
    G = X - X.mean(0)
    G /= math.sqrt((G**2).sum() / len(G))
    E = rng.normal(size=G.shape)
    # remove the components along translations, rotations and scaling of G
    basis = [np.tile(np.eye(3)[i], (len(G), 1)) for i in range(3)]
    basis += [np.cross(np.eye(3)[i], G) for i in range(3)] + [G]
    Bm = np.stack([b.ravel() for b in basis], axis=1)
    e = E.ravel() - Bm @ np.linalg.lstsq(Bm, E.ravel(), rcond=None)[0]
    e *= 1e-4 / math.sqrt((e**2).sum() / len(G))
    got = align_rms(G, G + e.reshape(G.shape))
    assert got == pytest.approx(1e-4, rel=1e-3)


def test_nan_rows_left_out():
    Y = similarity(X, 1)
    Y[[3, 7]] = np.nan
    assert align_rms(X, Y) < 1e-12


def test_shape_mismatch_and_degenerate_sets_raise():
    with pytest.raises(InputError, match=r"\(40, 3\) and \(39, 3\)"):
        align_rms(X, X[:-1])
    line = np.outer(np.arange(10.0), [1, 2, 3])
    with pytest.raises(DegenerateError, match="rank < 2"):
        align_rms(line, line)


def test_helpers_agree_with_numpy():
    # The scoring's own 3 x 3 determinant and rank test, instead of np.linalg's calls.
    r = np.random.default_rng(11)
    for m in r.normal(size=(500, 3, 3)):
        assert _det3(m) == pytest.approx(np.linalg.det(m), rel=1e-12, abs=1e-13)
    sets = [np.zeros((10, 3)), np.ones((10, 3)), np.outer(np.arange(10.0), [1, 2, 3])]
    for ratio in 10.0 ** -np.linspace(0, 14, 400):  # from round to collinear, about 1e-6
        Q = Rotation.random(random_state=r.integers(1 << 30)).as_matrix()
        sets.append(r.normal(size=(20, 3)) * [1.0, ratio, ratio * r.uniform()] @ Q)
    for c in sets:
        c = c - c.mean(axis=0)
        s = np.sqrt(np.clip(np.linalg.eigvalsh(c.T @ c), 0.0, None))[::-1]
        assert _rank_2((c.T @ c).tolist()) == (s[0] > 0 and s[1] > 1e-6 * s[0])


def test_rotation_error_ignores_world_rotation_and_measures_relative_ones():
    R = Rotation.random(6, random_state=1).as_matrix()
    Q = Rotation.random(random_state=2).as_matrix()
    assert rotation_error_deg(R, R @ Q) < 1e-10
    wrong = R.copy()
    wrong[3] = Rotation.from_rotvec([0, 0, np.radians(2.0)]).as_matrix() @ R[3]
    expected = math.sqrt(2.0**2 / 5)  # one of five relative rotations off by 2 degrees
    assert rotation_error_deg(R, wrong) == pytest.approx(expected, rel=1e-9)


def test_pixel_rms_counts_coordinates_and_skips_unseen():
    tracks = np.zeros((3, 4, 2))
    tracks[0, 0] = np.nan
    pred = np.ones((3, 4, 2))
    assert pixel_rms(pred, tracks) == pytest.approx(1.0)


def test_pixel_rms_in_blocks_is_the_rms_of_the_whole(monkeypatch):
    rng = np.random.default_rng(5)
    tracks = rng.normal(size=(23, 7, 2))
    pred = tracks + rng.normal(scale=0.5, size=tracks.shape)
    tracks[3, 2] = tracks[22, 6] = np.nan  # unseen in the first and the last block
    pred[10, 0] = np.nan  # not predicted
    r = (pred - tracks).ravel()
    r = r[np.isfinite(r)]
    expected = math.sqrt(np.mean(r * r))
    assert r.size == 2 * (23 * 7 - 3)
    whole = pixel_rms(pred, tracks)  # one block at this size
    monkeypatch.setattr("bench.scoring.RMS_BLOCK", 5 * 14)  # blocks of 5 frames: 5 blocks
    assert pixel_rms(pred, tracks) == pytest.approx(expected, rel=1e-13)
    assert whole == pytest.approx(expected, rel=1e-13)
    monkeypatch.setattr("bench.scoring.RMS_BLOCK", 1)  # a frame at a time
    assert pixel_rms(pred, tracks) == pytest.approx(expected, rel=1e-13)
    assert math.isnan(pixel_rms(np.full((2, 4, 2), np.nan), np.zeros((2, 4, 2))))


def test_score_of_a_perfect_perspective_reconstruction():
    R = Rotation.random(4, random_state=3).as_matrix()
    t = np.array([[0, 0, 10.0]] * 4)
    K = np.array([[500, 0, 320], [0, 500, 240], [0, 0, 1.0]])
    Xc = np.einsum("mij,nj->mni", R, X) + t[:, None]
    tracks = (Xc[..., :2] / Xc[..., 2:]) * 500 + [320, 240]
    seq = Sequence("s", tracks, K=K, truth=Truth(X, R, t))
    rec = Reconstruction(points=X * 2.0, R=R, t=t * 2.0, fitted=tracks, perspective=True)
    out = score(seq, rec)
    assert out["shape_rms"] < 1e-12 and out["mirror_ok"] is True
    assert out["reproj_px"] < 1e-9 and out["fit_px"] == 0.0 and out["rot_err_deg"] < 1e-9
    assert out["points"] == len(X)
