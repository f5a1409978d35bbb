"""The rank-3 subspace paths of methods.lowrank agree with the dense SVD: to rounding on
noise-free rank-3 data, within the singular-value-gap bound on noisy data."""
import numpy as np
import pytest
from scipy.linalg import subspace_angles
from scipy.spatial.transform import Rotation

from bench.types import ConfigError, Sequence, Truth
from datasets.projection import project
from methods import core, lowrank
from methods.affine_iterative import AffineIterative
from methods.orthographic import Orthographic
from methods.para import Para
from methods.weak import Weak

K = np.array([[600.0, 0, 300], [0, 600, 300], [0, 0, 1]])
FAST = ("gram", "randomized")


def affine_W(frames, points, seed=0, noise=0.0):
    """Centred W (2F, N) of random affine cameras (rank 3) plus Gaussian noise of std
    `noise` relative to the image spread (about 1)."""
    rng = np.random.default_rng(seed)
    X = rng.standard_normal((points, 3))
    A = rng.standard_normal((frames, 2, 3))
    x = np.einsum("fij,nj->fni", A, X) + rng.standard_normal((frames, 1, 2)) * 5
    x += noise * rng.standard_normal(x.shape)
    return core.measurement_matrix(x)[0]


def projector(U):
    return U @ U.T


def sketch_error(W, columns):
    """|E| of methods.lowrank's docstring, exactly, for the randomized path's own sketch."""
    n = W.shape[1]
    _, sd, Vt = np.linalg.svd(W, full_matrices=True)
    q, omega = lowrank.POWER, lowrank.sketch(n, columns)
    s2 = np.zeros(n - 3)
    s2[:len(sd) - 3] = sd[3:]
    V1, V2 = Vt[:3].T, Vt[3:].T
    E = V2 @ (s2[:, None] ** (2 * q) * (V2.T @ omega)) @ np.linalg.pinv(V1.T @ omega) \
        / sd[:3] ** (2 * q)
    return np.linalg.norm(E, 2)


@pytest.mark.parametrize("frames, points", [(11, 50), (30, 400), (200, 40), (4, 300)])
@pytest.mark.parametrize("path", FAST)
def test_fast_paths_exact_on_rank3_data(frames, points, path):
    W = affine_W(frames, points)
    Ud, sd = lowrank.subspace(W, 3, "dense")
    U, s = lowrank.subspace(W, 3, path)
    assert np.abs(projector(U) - projector(Ud)).max() < 1e-10
    assert np.abs(U - Ud).max() < 1e-10  # the canonical signs agree too
    assert np.allclose(s[:3], sd[:3], rtol=1e-12, atol=0)
    assert len(s) >= 4 and s[3] < 1e-12 * s[0]  # rank 3 is seen as rank 3


@pytest.mark.parametrize("frames, points", [(30, 400), (200, 60)])
def test_randomized_within_the_documented_bound_on_noisy_data(frames, points):
    W = affine_W(frames, points, seed=1, noise=0.05)
    Ud, sd = lowrank.subspace(W, 3, "dense")
    U, s = lowrank.subspace(W, 3, "randomized")
    e = sketch_error(W, len(s))
    bound = sd[0] * e / (s[2] - 2 * sd[3])
    sin = np.sin(subspace_angles(U, Ud)).max()
    assert 0 < sin <= bound < 1e-3  # the bound holds and says something
    assert np.all(sd[:3] / np.sqrt(1 + e**2) <= s[:3] * (1 + 1e-13))
    assert np.all(s[:3] <= sd[:3] * (1 + 1e-13))


@pytest.mark.parametrize("frames, points", [(30, 400), (200, 60), (5, 3000)])
def test_gram_matches_dense_on_noisy_data(frames, points):
    W = affine_W(frames, points, seed=2, noise=0.05)
    Ud, sd = lowrank.subspace(W, 3, "dense")
    U, s = lowrank.subspace(W, 3, "gram")
    # Eigenvectors of W W^T are accurate to ~eps (s_1 / (s_3 - s_4))^2, far below 1e-9 here.
    assert np.sin(subspace_angles(U, Ud)).max() < 1e-9
    assert np.allclose(s[:4], sd[:4], rtol=1e-9, atol=0)


def test_residual_energy_is_the_energy_beyond_rank():
    W = affine_W(40, 500, seed=3, noise=0.1)
    sd = np.linalg.svd(W, compute_uv=False)
    exact = np.sum(sd[3:] ** 2)
    for path in ("dense", "gram"):
        _, s = lowrank.subspace(W, 3, path)
        assert lowrank.residual_energy(W, s) == pytest.approx(exact, rel=1e-8)
    # randomized: s_i / sqrt(1 + |E|^2) <= s_hat_i <= s_i overstates it by <= |E|^2 |s_1:3|^2
    _, s = lowrank.subspace(W, 3, "randomized")
    slack = sketch_error(W, len(s)) ** 2 * np.sum(sd[:3] ** 2)
    assert exact * (1 - 1e-10) <= lowrank.residual_energy(W, s) <= exact + slack
    assert slack < 0.01 * exact


def test_fast_path_is_deterministic():
    W = affine_W(300, 400, seed=4, noise=0.1)
    a, b = lowrank.subspace(W, 3, "randomized"), lowrank.subspace(W.copy(), 3, "randomized")
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_size_rule_picks_each_path():
    assert lowrank.choose((22, 50)) == "dense"
    assert lowrank.choose((10, 5000)) == "gram"
    assert lowrank.choose((20000, 16)) == "gram"
    assert lowrank.choose((200, 2000)) == "randomized"
    assert lowrank.choose((2000, 20000)) == "randomized"
    # the core follows the rule: the fast path returns only the top singular values
    W = affine_W(100, 300)
    assert len(core.subspace(W)[1]) == 3 + lowrank.OVERSAMPLE
    assert len(core.subspace(W[:22, :50])[1]) == 22


def test_unknown_path_is_a_config_error():
    with pytest.raises(ConfigError, match="valid: dense, gram, randomized"):
        lowrank.subspace(np.eye(4), 3, "lanczos")


def test_measurement_matrix_of_model_units_without_the_copy():
    rng = np.random.default_rng(5)
    x = rng.uniform(0, 600, (7, 30, 2))
    c, scale = rng.uniform(200, 400, (7, 2)), rng.uniform(500, 700, (7, 2))
    xm = (x - c[:, None]) / scale[:, None]
    W, centroid = core.measurement_matrix(x, c, scale)
    assert np.allclose(centroid, xm.mean(axis=1), atol=1e-15)
    expected = (xm - xm.mean(axis=1, keepdims=True)).transpose(0, 2, 1).reshape(14, 30)
    assert np.abs(W - expected).max() < 1e-15
    assert W.flags.c_contiguous


def sequence(model, frames=12, points=60):
    rng = np.random.default_rng(6)
    X = rng.uniform(-1, 1, (points, 3))
    R = Rotation.from_rotvec(np.outer(np.linspace(0, 0.5, frames), [0.3, 1, 0.2])).as_matrix()
    t = np.column_stack([np.linspace(-1, 1, frames), np.linspace(0.5, -0.5, frames),
                         np.linspace(10, 6, frames)])
    return Sequence("s", project(X, R, t, K, model), K=K, truth=Truth(X, R, t))


@pytest.mark.parametrize("method, model", [(Orthographic(), "orthographic"), (Weak(), "weak"),
                                           (Para(), "para"),
                                           (AffineIterative(tol=1e-10), "perspective")])
def test_methods_give_one_reconstruction_whichever_path(method, model, monkeypatch):
    seq = sequence(model)
    out = {}
    for path in lowrank.PATHS:
        monkeypatch.setattr(lowrank, "choose", lambda shape, path=path: path)
        out[path] = method.reconstruct(seq)
    ref = out["dense"]
    for path in FAST:
        rec = out[path]
        scale = np.abs(ref.points).max()
        assert np.abs(rec.points - ref.points).max() < 1e-8 * scale
        assert np.abs(rec.R - ref.R).max() < 1e-8
        if ref.fitted is not None:  # affine_iterative's own images are its R, t (tested)
            assert np.abs(rec.fitted - ref.fitted).max() < 1e-8 * np.abs(ref.fitted).max()


def test_tracked_warm_start_exact_on_rank3_data():
    W = affine_W(40, 300)
    _, _, V = lowrank.tracked(W)
    W2 = affine_W(40, 300, seed=1)  # another rank-3 matrix: any start with full-rank V1^T V
    U, s, _ = lowrank.tracked(W2, 3, V)
    Ud, sd = lowrank.subspace(W2, 3, "dense")
    assert np.abs(projector(U) - projector(Ud)).max() < 1e-12
    assert np.allclose(s[:3], sd[:3], rtol=1e-12)


def test_tracked_warm_start_follows_a_converging_sequence():
    # Noisy W_k approaching W: each warm step continues the power iteration, so the
    # subspace ends closer to the dense one than the cold randomized path's (one power step).
    W = affine_W(40, 300, noise=0.3)  # s_4 / s_3 = 0.06; cold: sin 3.4e-4, warm: 1.7e-6
    rng = np.random.default_rng(2)
    Ud, _ = lowrank.subspace(W, 3, "dense")
    U, _, V = lowrank.tracked(W + 0.01 * rng.standard_normal(W.shape))
    cold = np.sin(subspace_angles(lowrank.subspace(W, 3, "randomized")[0], Ud)).max()
    for k in range(1, 6):
        U, _, V = lowrank.tracked(W + 0.01 * 0.3**k * rng.standard_normal(W.shape), 3, V)
    assert np.sin(subspace_angles(U, Ud)).max() < 0.5 * cold


def test_small_matrices_are_not_tracked():
    assert lowrank.tracked(affine_W(11, 50))[2] is None


def test_affine_iterations_with_the_warm_subspace_agree_with_the_dense_path(monkeypatch):
    # Christy D = 3, 1 px: 30 x 300 takes the randomized path; measured agreement 1e-7 to
    # 2e-6 of the shape's size, 10x below what the limits allow.
    from datasets.synthetic import Christy

    seq = Christy(D=3.0, frames=30, points=300).sequence(np.random.default_rng(7))
    assert lowrank.choose((60, 300)) == "randomized"
    fast = AffineIterative().reconstruct(seq)
    monkeypatch.setattr(lowrank, "choose", lambda shape: "dense")
    dense = AffineIterative().reconstruct(seq)
    assert fast.info["iterations"] == dense.info["iterations"]
    assert np.abs(fast.points - dense.points).max() < 2e-5 * np.abs(dense.points).max()
