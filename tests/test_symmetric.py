"""The symmetric affine camera (Kanatani, Sugaya and Ackermann 2007): exactness on every
affine special case and on Eq. (35) itself, the paper's Eq. (41), the on-axis and the
ambiguous configurations, and the accuracy target on seeded noisy trials (within 1.15 times
the best paraperspective error over the assumed focal lengths)."""
import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bench.scoring import align_rms, score
from bench.types import DegenerateError, Sequence, Truth
from datasets.projection import camera_points
from datasets.synthetic import Approach, Axial, Lateral
from methods import core
from methods.para import Para
from methods.symmetric import Symmetric, SymmetricModel
from methods.weak import Weak

K = np.array([[600.0, 0, 300], [0, 600, 300], [0, 0, 1]])
PP = K[:2, 2]
F_VALUES = (300, 450, 600, 900, 1200, 2400)


def moving_object(seed=1, frames=11, points=50, axis=(0.3, 1.0, 0.2), t=None):
    """Points (N, 3) centred at the origin, poses R (F, 3, 3), t (F, 3): a generic motion."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (points, 3))
    X -= X.mean(0)
    R = Rotation.from_rotvec(np.outer(np.linspace(0, 0.6, frames), axis)).as_matrix()
    if t is None:
        a = np.linspace(0, 2.5, frames)  # the centroid turns about the optical axis
        t = np.column_stack([2 * np.cos(a), 1.5 * np.sin(a), np.linspace(12, 7, frames)])
    return X, R, t


def symmetric_images(X, R, t, zeta, beta):
    """Pixels (F, N, 2) of Eq. (35): x = (X_c + beta (t_z - Z_c) t_xy) / zeta + PP."""
    Xc = camera_points(X, R, t)
    xy = Xc[..., :2] + (beta[:, None] * (t[:, None, 2] - Xc[..., 2]))[..., None] * t[:, None, :2]
    return xy / zeta[:, None, None] + PP


def symmetric_sequence(seed=1, noise=0.0, beta_range=(0.3, 2.0), **kw):
    X, R, t = moving_object(seed, **kw)
    rng = np.random.default_rng(seed + 100)
    zeta = t[:, 2] / 600 * rng.uniform(0.7, 1.3, len(t))  # arbitrary per frame
    beta = rng.uniform(*beta_range, len(t)) / t[:, 2]
    x = symmetric_images(X, R, t, zeta, beta) + noise * rng.standard_normal((len(t), len(X), 2))
    return Sequence("eq35", x, principal_point=PP, truth=Truth(X, R, t)), zeta, beta


def paper_shape(seq):
    """Sect. 5 with the paper's unweighted Eq. (41) (rows A g11 - C g12 - A g22, A = tx ty,
    C = tx^2 - ty^2, in pixels) for T by homogeneous least squares; points (N, 3) and T."""
    W, cen = core.measurement_matrix(seq.tracks - PP)
    U, _ = core.subspace(W)
    u1, u2 = U[0::2], U[1::2]
    idx = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]
    # g_ab = sum_ij u_ai u_bj T_ij as a linear function of the 6 unique entries of T.
    lin = lambda a, b: np.stack([a[:, i] * b[:, j] + (a[:, j] * b[:, i] if i != j else 0)
                                 for i, j in idx], axis=1)
    tx, ty = cen.T
    A, C = tx * ty, tx**2 - ty**2
    rows = A[:, None] * lin(u1, u1) - C[:, None] * lin(u1, u2) - A[:, None] * lin(u2, u2)
    tau = np.linalg.svd(rows)[2][-1]
    T = np.zeros((3, 3))
    for v, (i, j) in zip(tau, idx):
        T[i, j] = T[j, i] = v
    T = T if np.trace(T) > 0 else -T
    Arect, _ = core.rectifier(T)
    M = U @ Arect
    g = np.stack([(M[0::2] ** 2).sum(1), (M[1::2] ** 2).sum(1), (M[0::2] * M[1::2]).sum(1)], 1)
    B, _ = SymmetricModel(np.ones(len(cen), bool)).constraints(cen)
    c = (np.linalg.pinv(B) @ g[..., None])[..., 0]
    zeta, beta = 1 / np.sqrt(c[:, 0]), np.sqrt(np.maximum(c[:, 1], 0))
    Rk = core.motion(M, zeta, beta, cen)
    return core.shape(core.model_motion(Rk, zeta, beta, cen), W), T


# --------------------------------------------------------------------------- exactness
@pytest.mark.parametrize("model", ["para", "weak", "orthographic"])
def test_exact_on_affine_special_cases(model):
    seq = Approach(noise=0.0).sequence(np.random.default_rng(5), model=model)
    rec = Symmetric().reconstruct(seq)
    assert align_rms(seq.truth.points, rec.points, mirror=True) < 1e-10
    assert score(seq, rec)["fit_px"] < 1e-9
    assert rec.info["clipped"] == 0
    assert np.isnan(rec.t[:, 2]).all()


def test_exact_on_eq35_with_arbitrary_zeta_beta_per_frame():
    seq, zeta, beta = symmetric_sequence()
    rec = Symmetric().reconstruct(seq)
    assert align_rms(seq.truth.points, rec.points, mirror=True) < 1e-10
    assert score(seq, rec)["fit_px"] < 1e-9
    z = np.array(rec.info["zeta"])
    np.testing.assert_allclose(z / z[0], zeta / zeta[0], rtol=1e-9)
    bz = np.array(rec.info["beta"]) * z / rec.info["scale"]  # beta zeta in 1/px, unit-free
    np.testing.assert_allclose(bz, beta * zeta, rtol=1e-8)
    assert rec.info["beta_frames"] == list(range(seq.frames))
    assert rec.info["negative_beta2"] == []


def test_para_images_give_beta_zeta_one_over_f():
    seq = Approach(noise=0.0).sequence(np.random.default_rng(5), model="para")
    rec = Symmetric().reconstruct(seq)
    bz = np.array(rec.info["beta"]) * np.array(rec.info["zeta"]) / rec.info["scale"]
    np.testing.assert_allclose(bz, 1 / 600.0, rtol=1e-8)  # Eq. (37): beta zeta = 1/f


def test_noise_free_result_is_the_papers_eq41():
    seq, _, _ = symmetric_sequence(seed=3)
    ours = Symmetric().reconstruct(seq).points
    theirs, _ = paper_shape(seq)
    assert align_rms(theirs, ours) < 1e-10
    assert align_rms(seq.truth.points, theirs, mirror=True) < 1e-10


def test_noisy_result_is_close_to_the_papers_eq41():
    # Generic: strong beta terms, the centroid's direction turning; beta kept in every frame,
    # so the two differ only by Eq. (41)'s per-frame weighting: by about the noise's own
    # effect, and vanishing with it (first order in the noise).
    diffs = []
    for noise in (0.3, 0.03):
        seq, _, _ = symmetric_sequence(seed=3, noise=noise, beta_range=(1.5, 2.5))
        rec = Symmetric().reconstruct(seq)
        assert len(rec.info["beta_frames"]) == seq.frames
        theirs, _ = paper_shape(seq)
        errs = [align_rms(seq.truth.points, p, mirror=True) for p in (rec.points, theirs)]
        assert max(errs) < 0.03 * noise  # both accurate
        diffs.append(align_rms(theirs, rec.points, mirror=True))
        assert diffs[-1] < 1.5 * max(errs)
    assert diffs[1] < 0.2 * diffs[0]


# --------------------------------------------------------------------------- invariances
def test_point_order_permutes_the_result():
    seq = Approach().sequence(np.random.default_rng(2))
    perm = np.random.default_rng(3).permutation(seq.points)
    a = Symmetric().reconstruct(seq)
    b = Symmetric().reconstruct(seq.subset(perm))
    assert align_rms(a.points[perm], b.points) < 1e-10
    assert a.info["beta_frames"] == b.info["beta_frames"]


@dataclasses.dataclass
class _Rescaled(Symmetric):
    """Symmetric with its coordinate scale multiplied by `factor` (a test of invariance)."""

    factor: float = 1.0

    def units(self, sequence, centroid):
        c, scale = super().units(sequence, centroid)
        return c, scale * self.factor


@pytest.mark.parametrize("factor", [1e-3, 37.0])
def test_result_does_not_depend_on_the_coordinate_scale(factor):
    seq = Lateral().sequence(np.random.default_rng(4))
    a, b = Symmetric().reconstruct(seq), _Rescaled(factor=factor).reconstruct(seq)
    assert align_rms(a.points, b.points) < 1e-9
    assert a.info["beta_frames"] == b.info["beta_frames"]
    np.testing.assert_allclose(b.info["beta_z"], a.info["beta_z"], rtol=1e-6)


# --------------------------------------------------------------------------- on the axis
@pytest.mark.parametrize("model", ["para", "weak"])
def test_exact_with_the_centroid_on_the_principal_point(model):
    seq = Axial(noise=0.0).sequence(np.random.default_rng(6), model=model)
    assert np.abs(seq.tracks.mean(1) - PP).max() < 1e-9  # Eq. (41) is 0 = 0 in every frame
    rec = Symmetric().reconstruct(seq)
    assert align_rms(seq.truth.points, rec.points, mirror=True) < 1e-10
    assert rec.info["beta_frames"] == []


def test_on_axis_noisy_sequence_is_weak_perspective():
    seq = Axial().sequence(np.random.default_rng(8))
    rec = Symmetric().reconstruct(seq)
    assert len(rec.info["beta_frames"]) <= 2  # the beta term is not detectable there
    err = align_rms(seq.truth.points, rec.points, mirror=True)
    assert err < 0.15


# --------------------------------------------------------------------------- ambiguity
def ambiguous_sequence(noise, seed=9):
    """Centroids on the image x axis (one line through the principal point), rotation only
    about the camera's y axis: Eq. (41) says only i_k . Q j_k = 0 with j_k fixed, so a stretch
    along x and z is absorbed by beta (T's null space has dimension 4)."""
    X, R, _ = moving_object(seed, axis=(0.0, 1.0, 0.0))
    F = len(R)
    t = np.column_stack([np.linspace(1.0, 2.0, F), np.zeros(F), np.linspace(10, 8, F)])
    zeta, beta = t[:, 2] / 600, 1 / t[:, 2]  # paraperspective, f = 600
    rng = np.random.default_rng(seed)
    x = symmetric_images(X, R, t, zeta, beta) + noise * rng.standard_normal((F, len(X), 2))
    return Sequence("ambiguous", x, principal_point=PP, truth=Truth(X, R, t))


@pytest.mark.parametrize("noise", [0.0, 1.0])
def test_ambiguous_configuration_raises(noise):
    seq = ambiguous_sequence(noise)
    with pytest.raises(DegenerateError, match="does not determine"):
        Symmetric().reconstruct(seq)
    assert align_rms(seq.truth.points, Weak().reconstruct(seq).points, mirror=True) < 0.1


def test_not_ambiguous_once_the_rotation_has_a_second_axis():
    X, R, _ = moving_object(9, axis=(0.5, 1.0, 0.0))
    seq = ambiguous_sequence(0.0)
    x = symmetric_images(X, R, seq.truth.t, seq.truth.t[:, 2] / 600, 1 / seq.truth.t[:, 2])
    seq = Sequence("line", x, principal_point=PP, truth=Truth(X, R, seq.truth.t))
    assert align_rms(seq.truth.points, Symmetric().reconstruct(seq).points, mirror=True) < 1e-10


# --------------------------------------------------------------------------- targets
def mean_errors(gen, methods, trials=60, seed=2024):
    out = {name: [] for name in methods}
    for k in range(trials):
        seq = gen.sequence(np.random.default_rng([seed, k]))
        for name, m in methods.items():
            out[name].append(align_rms(seq.truth.points, m.reconstruct(seq).points, mirror=True))
    return {name: float(np.mean(v)) for name, v in out.items()}


def best_para_ratio(gen):
    methods = {"symmetric": Symmetric(), **{f: Para(f=float(f)) for f in F_VALUES}}
    e = mean_errors(gen, methods)
    return e["symmetric"] / min(e[f] for f in F_VALUES)


@pytest.mark.slow
def test_approach_within_15_percent_of_the_best_para():
    assert best_para_ratio(Approach()) < 1.15  # measured 1.06 (60 trials; 1.07 over 200)


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="per-frame beta leaves one constraint per frame on T: "
                   "measured 1.29x the best para (f = 600) over 60 trials, 1.24x over 200; "
                   "0.90x weak. The least-squares fit of the symmetric camera model itself "
                   "(all zeta, beta, R, S) gives 1.25-1.30x (a test below), so the target is "
                   "beyond what this model determines here (docs/papers.md)")
def test_lateral_within_15_percent_of_the_best_para():
    assert best_para_ratio(Lateral()) < 1.15


@pytest.mark.slow
def test_with_paras_metric_matrix_the_symmetric_steps_lose_nothing(monkeypatch):
    # Where the lateral gap comes from: given para's T (true f) on the same subspace, the
    # rest of the symmetric recipe (zeta, beta free per frame by Eq. 40, Eq. 42, S = M^+ W)
    # is as accurate as para: measured 0.9998x over 60 trials. So the whole gap is the
    # variance of T from Eq. (41)'s one constraint per frame.
    from methods.para import ParaModel

    solve, errors = core.metric_solution, {"symmetric": [], "para": []}
    for k in range(20):
        seq = Lateral().sequence(np.random.default_rng([2024, k]))
        W, cen = core.measurement_matrix(seq.tracks, seq.principal_points(),
                                         np.full((seq.frames, 2), 600.0))
        Tp = core.metric_matrix(core.subspace(W)[0], *ParaModel().constraints(cen))
        monkeypatch.setattr(core, "metric_solution", lambda A, b: (Tp, solve(A, b)[1]))
        errors["symmetric"].append(align_rms(seq.truth.points,
                                             Symmetric().reconstruct(seq).points, mirror=True))
        monkeypatch.setattr(core, "metric_solution", solve)
        errors["para"].append(align_rms(seq.truth.points,
                                        Para(f=600.0).reconstruct(seq).points, mirror=True))
    assert np.mean(errors["symmetric"]) == pytest.approx(np.mean(errors["para"]), rel=0.02)


def symmetric_least_squares(seq, rec):
    """Points (N, 3) of the least-squares fit of the symmetric camera (Eq. 36: R, zeta, beta
    per frame and every point, the maximum-likelihood estimate for Gaussian noise) to the
    images in the method's units, started from Symmetric's answer `rec`."""
    from scipy.optimize import least_squares
    from scipy.sparse import lil_matrix

    F, N = seq.frames, seq.points
    origin, scale = Symmetric().units(seq, core.centroids(seq.tracks))
    W, cen = core.measurement_matrix(seq.tracks, origin, scale)

    def unpack(p):
        return (Rotation.from_rotvec(p[:3 * F].reshape(F, 3)).as_matrix(),
                np.exp(p[3 * F:4 * F]), p[4 * F:5 * F], p[5 * F:].reshape(N, 3))

    def residual(p):
        R, zeta, beta, S = unpack(p)
        return (W - core.model_motion(R, zeta, beta, cen) @ S.T).ravel()

    J = lil_matrix((2 * F * N, 5 * F + 3 * N), dtype=int)  # residual (2f + c) N + n
    for f in range(F):
        J[2 * f * N:2 * (f + 1) * N, [3 * f, 3 * f + 1, 3 * f + 2, 3 * F + f, 4 * F + f]] = 1
    for n in range(N):
        J[[r * N + n for r in range(2 * F)], 5 * F + 3 * n:5 * F + 3 * n + 3] = 1
    p0 = np.r_[Rotation.from_matrix(rec.R).as_rotvec().ravel(), np.log(rec.info["zeta"]),
               rec.info["beta"], rec.points.ravel()]
    fit = least_squares(residual, p0, jac_sparsity=J, x_scale="jac")
    assert fit.cost < 0.5 * (residual(p0) ** 2).sum()  # it did fit better than the start
    return unpack(fit.x)[3]


@pytest.mark.slow
def test_even_the_least_squares_symmetric_camera_misses_the_lateral_target():
    # Why the 1.15 target above stays an expected failure: the statistically best fit of
    # the symmetric camera model itself is no closer to para. Measured 1.25x over these 20
    # trials (1.30x over 60) against 1.35x (1.29x) for the linear method.
    fit, para = [], []
    for k in range(20):
        seq = Lateral().sequence(np.random.default_rng([2024, k]))
        fit.append(align_rms(seq.truth.points,
                             symmetric_least_squares(seq, Symmetric().reconstruct(seq)),
                             mirror=True))
        para.append(align_rms(seq.truth.points, Para(f=600.0).reconstruct(seq).points,
                              mirror=True))
    assert np.mean(fit) / np.mean(para) > 1.15


@pytest.mark.slow
def test_lateral_beats_weak():
    e = mean_errors(Lateral(), {"symmetric": Symmetric(), "weak": Weak()})
    assert e["symmetric"] < 0.95 * e["weak"]  # measured 0.90 (60 trials)


@pytest.mark.slow
def test_on_axis_approach_as_accurate_as_weak():
    e = mean_errors(Axial(), {"symmetric": Symmetric(), "weak": Weak()})
    assert e["symmetric"] < 1.03 * e["weak"]  # measured 1.013 (60 trials)
