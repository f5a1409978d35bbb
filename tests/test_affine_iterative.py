"""Tests of the affine iterations (Christy and Horaud 1996) on their Sect. 7 protocol."""
from __future__ import annotations

import numpy as np
import pytest

from bench.scoring import align_rms, score
from bench.types import ConfigError
from datasets.synthetic import Christy
from methods.affine_iterative import AffineIterative, children, corrected
from methods.para import Para

BASES = ("para", "weak")


def normalized(seq):
    """Normalized image points (M, N, 2) of the sequence (K^-1 u)."""
    Kinv = np.linalg.inv(seq.intrinsics())
    return np.einsum("mij,mnj->mni", Kinv[:, :2, :2], seq.tracks) + Kinv[:, None, :2, 2]


def true_eps(seq):
    """eps_ij = k_j . P_i / t_zj (Eq. 20) from the truth, origin at the 3-D centroid."""
    tr = seq.truth
    P = tr.points - tr.points.mean(axis=0)
    tz = (tr.R[:, 2] @ tr.points.mean(axis=0)) + tr.t[:, 2]
    return (P @ tr.R[:, 2].T).T / tz[:, None]


@pytest.mark.parametrize("base", BASES)
@pytest.mark.parametrize("motion", Christy.MOTIONS)
def test_noise_free_far_is_exact_and_resolves_reversal(base, motion):
    seq = Christy(D=20.0, noise=0.0, motion=motion).sequence(np.random.default_rng(1))
    rec = AffineIterative(base=base, tol=1e-10).reconstruct(seq)
    s = score(seq, rec)
    assert rec.info["converged"] and rec.info["iterations"] <= 10
    assert s["mirror_ok"] is True
    assert s["reproj_px"] < 1e-9 and s["fit_px"] < 1e-9
    assert s["rot_err_deg"] < 1e-9
    # The reversed branch cannot fit perspective images: it is far off.
    assert max(rec.info["branch_reproj_px"]) > 1e3 * min(rec.info["branch_reproj_px"]) + 1e-3
    assert s["shape_rms"] < 1e-8


@pytest.mark.parametrize("base", BASES)
def test_eps_converge_to_the_true_perspective_corrections(base):
    seq = Christy(D=8.0, noise=0.0, motion="toward").sequence(np.random.default_rng(2))
    rec = AffineIterative(base=base, tol=1e-12).reconstruct(seq)
    eps = np.asarray(rec.info["eps"])
    assert np.abs(eps - true_eps(seq)).max() < 1e-10
    # t_z in the reconstruction's scale: t_z / |t_xyz| is the truth's (scale-free).
    tz = np.asarray(rec.info["t_z"])
    ratio = tz / np.linalg.norm(rec.t, axis=1)
    assert np.allclose(ratio, seq.truth.t[:, 2] / np.linalg.norm(seq.truth.t, axis=1),
                       atol=1e-10)


def test_default_tolerance_noise_free_error_is_as_documented():
    seq = Christy(D=20.0, noise=0.0).sequence(np.random.default_rng(3))
    rec = AffineIterative().reconstruct(seq)
    assert rec.info["converged"] and rec.info["iterations"] <= 4
    assert 1e-8 < align_rms(seq.truth.points, rec.points) < 2e-5


@pytest.mark.parametrize("base", BASES)
def test_both_branches_are_the_two_reversal_solutions(base):
    seq = Christy(D=5.0, noise=0.0).sequence(np.random.default_rng(4))
    x = normalized(seq)
    eps = 0.5 * true_eps(seq)
    a, b = children(x, eps, base)
    assert np.allclose(b.points, -a.points, atol=1e-15)
    for br in (a, b):
        assert np.allclose(br.R @ br.R.transpose(0, 2, 1), np.eye(3), atol=1e-12)
        assert np.all(np.linalg.det(br.R) > 0)
        assert np.abs(np.asarray(br.eps).sum(axis=1)).max() < 1e-12  # centred shape (module doc)
    # Both give the same affine images Pi_j R_j P_i (Eq. 17), the fit of s_ij (Eq. 18/19).
    s, _ = corrected(x, eps, base)
    images = []
    for br in (a, b):
        Xc = np.einsum("fij,nj->fni", br.R, br.points)
        x0 = br.t[:, None, :2] / br.t[:, None, 2:]
        ref = x0 * Xc[..., 2:] if base == "para" else 0.0
        images.append((Xc[..., :2] - ref) / br.t[:, None, 2:])
    assert np.allclose(images[0], images[1], atol=1e-13)
    assert np.abs(images[0] - s).max() < 0.05 * np.abs(s).max()
    assert not np.allclose(a.eps, b.eps, atol=1e-3)


def test_corrected_points_are_centred_for_any_eps_para(monkeypatch):
    import methods.affine_iterative

    monkeypatch.setattr(methods.affine_iterative, "BLOCK", 40)  # 2 frames per block
    rng = np.random.default_rng(5)
    x = rng.standard_normal((6, 10, 2))
    eps = 0.2 * rng.standard_normal((6, 10))
    s, x0 = corrected(x, eps, "para")
    assert np.abs(s.sum(axis=1)).max() < 1e-12
    s, x0 = corrected(x, eps - eps.mean(axis=1, keepdims=True), "weak")
    assert np.abs(s.sum(axis=1)).max() < 1e-12
    s, x0 = corrected(x, np.zeros((6, 10)), "weak")
    assert np.allclose(x0, x.mean(axis=1))


def test_first_iteration_is_paraperspective_factorization():
    seq = Christy(D=4.0, noise=1.0).sequence(np.random.default_rng(6))
    rec = AffineIterative(max_iterations=1).reconstruct(seq)
    assert rec.info["iterations"] == 1 and rec.info["converged"] is False
    assert align_rms(Para().reconstruct(seq).points, rec.points, mirror=True) < 1e-6


@pytest.mark.parametrize("motion", Christy.MOTIONS)
@pytest.mark.parametrize("base", BASES)
def test_reversal_resolved_on_noisy_data_at_D5(base, motion):
    ok = []
    for trial in range(8):
        seq = Christy(D=5.0, noise=1.0, motion=motion).sequence(np.random.default_rng(trial))
        rec = AffineIterative(base=base).reconstruct(seq)
        s = score(seq, rec)
        assert rec.info["converged"]
        assert 0.7 < s["reproj_px"] < 1.2  # about sigma: a perspective fit
        ok.append(s["mirror_ok"])
    assert all(ok)


@pytest.mark.parametrize("D", [5.0, 10.0])
def test_weak_base_converges(D):
    errs, fact = [], []
    for trial in range(6):
        seq = Christy(D=D, noise=1.0, motion="toward").sequence(np.random.default_rng(trial))
        rec = AffineIterative(base="weak").reconstruct(seq)
        assert rec.info["converged"] and rec.info["iterations"] <= 8
        errs.append(align_rms(seq.truth.points, rec.points, mirror=True))
        fact.append(align_rms(seq.truth.points, Para().reconstruct(seq).points, mirror=True))
    if D == 5.0:  # at D = 10 perspective is too weak for a clear gain over 6 trials
        assert np.mean(errs) < 0.8 * np.mean(fact)


def test_D3_iterative_para_three_times_more_accurate_than_para_factorization():
    """Christy-Horaud Sect. 7, motion toward the camera, D = 3, sigma = 1 px, 30 trials:
    measured mean shape_rms_mirror 0.018 (iterative) against 0.093 (factorization),
    5.6 iterations on average at the default tol = 1e-4."""
    it_err, fac_err, iters = [], [], []
    for trial in range(30):
        seq = Christy(D=3.0, noise=1.0, motion="toward").sequence(np.random.default_rng(trial))
        rec = AffineIterative().reconstruct(seq)
        it_err.append(score(seq, rec)["shape_rms_mirror"])
        fac_err.append(score(seq, Para().reconstruct(seq))["shape_rms_mirror"])
        iters.append(rec.info["iterations"])
    assert 3 * np.mean(it_err) < np.mean(fac_err)
    assert np.mean(iters) <= 6
    assert 0.01 < np.mean(it_err) < 0.03 and 0.07 < np.mean(fac_err) < 0.12


@pytest.mark.parametrize("params", [dict(base="full"), dict(tol=0.0), dict(tol="1e-4"),
                                    dict(max_iterations=0), dict(max_iterations=2.5)])
def test_bad_parameters_raise_config_error(params):
    seq = Christy(D=10.0, noise=0.0).sequence(np.random.default_rng(7))
    with pytest.raises(ConfigError):
        AffineIterative(**params).reconstruct(seq)


def test_blocked_reprojection_error_is_the_perspective_one(monkeypatch):
    import methods.affine_iterative as ai
    from bench.types import perspective_projection

    monkeypatch.setattr(ai, "BLOCK", 200)  # 2 frames of 42 points per block
    seq = Christy(D=3.0).sequence(np.random.default_rng(1))
    rec = AffineIterative().reconstruct(seq)
    K = np.asarray(seq.intrinsics())
    pixels = perspective_projection(rec.points, rec.R, rec.t, K)
    branch = ai.Branch(rec.R, rec.t, rec.points, rec.info["eps"], 0.0)
    rms = np.sqrt(np.mean((pixels - seq.tracks) ** 2))
    # no fitted images: what fits the tracks is the perspective projection of the result
    scores = score(seq, rec)
    assert rec.fitted is None
    assert scores["fit_px"] == pytest.approx(rms, rel=1e-12)
    assert scores["reproj_px"] == pytest.approx(rms, rel=1e-12)
    homogeneous = np.concatenate([seq.tracks, np.ones((*seq.tracks.shape[:2], 1))], axis=2)
    xt = np.linalg.solve(K, homogeneous.transpose(0, 2, 1))[:, :2]  # K^-1 u, (F, 2, N)
    assert ai.reprojection_rms(branch, K, xt) == pytest.approx(rms, rel=1e-12)
    assert rec.info["branch_reproj_px"][rec.info["branch"]] == pytest.approx(rms, rel=1e-12)


def test_points_behind_a_camera_fail_the_step():
    import methods.affine_iterative as ai
    from bench.types import DegenerateError

    rng = np.random.default_rng(9)
    x = rng.standard_normal((6, 10, 2))
    eps = ai.Eps(rng.standard_normal((6, 3)), rng.standard_normal((10, 3)))
    assert (np.asarray(eps) <= -1.0).any()
    with pytest.raises(DegenerateError, match="behind the camera"):
        corrected(x, eps, "para")
    branch = ai.Branch(np.tile(np.eye(3), (6, 1, 1)), np.zeros((6, 3)), eps.S, eps, 0.0)
    assert branch.behind()
    branch.eps = ai.Eps(0.01 * eps.D, eps.S)
    assert not branch.behind()
