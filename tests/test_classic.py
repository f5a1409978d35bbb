"""The classic affine methods on the shared core: exact recovery of their own camera model."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bench.scoring import align_rms, rotation_error_deg, score
from bench.types import DegenerateError, InputError, Sequence, Truth
from datasets.projection import project
from methods.orthographic import Orthographic
from methods.para import Para
from methods.weak import Weak

K = np.array([[600.0, 0, 300], [0, 600, 300], [0, 0, 1]])


def scene(seed=1, frames=11, points=50, planar=False):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (points, 3))
    if planar:
        X[:, 2] = 0
    R = Rotation.from_rotvec(np.outer(np.linspace(0, 0.5, frames), [0.3, 1, 0.2])).as_matrix()
    t = np.column_stack([np.linspace(-1, 1, frames), np.linspace(0.5, -0.5, frames),
                         np.linspace(10, 6, frames)])
    return X, R, t


def sequence(model, **kw):
    X, R, t = scene(**kw)
    return Sequence("s", project(X, R, t, K, model), K=K, truth=Truth(X, R, t))


@pytest.mark.parametrize("method, model", [(Orthographic(), "orthographic"), (Weak(), "weak"),
                                           (Para(), "para"), (Para(f=600.0), "para")])
def test_exact_on_own_model(method, model):
    seq = sequence(model)
    rec = method.reconstruct(seq)
    out = score(seq, rec)
    assert out["shape_rms_mirror"] < 1e-10  # an affine camera cannot tell the mirror image
    assert out["fit_px"] < 1e-9
    truth_R = seq.truth.R if out["mirror_ok"] else mirrored_rotations(seq, model)
    assert rotation_error_deg(truth_R, rec.R) < 1e-8
    assert rec.info["clipped"] == 0


def mirrored_rotations(seq, model):
    """The rotations of the mirror solution (Kanatani et al. 2007, Sect. 5): a half turn
    about (beta t_x, beta t_y, 1) = (c_x/c_z, c_y/c_z, 1) for para (c: the centroid in camera
    coordinates), about the optical axis for weak and orthographic (beta = 0)."""
    tr = seq.truth
    c = tr.R @ tr.points.mean(axis=0) + tr.t
    n = c / c[:, 2:] if model == "para" else np.tile([0.0, 0.0, 1.0], (len(c), 1))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return (2 * n[:, :, None] * n[:, None, :] - np.eye(3)) @ tr.R


def test_weak_and_para_recover_depth_up_to_the_global_scale():
    X, R, t = scene()
    for method, model in ((Weak(), "weak"), (Para(), "para")):
        seq = Sequence("s", project(X, R, t, K, model), K=K, truth=Truth(X, R, t))
        rec = method.reconstruct(seq)
        centroid_depth = (R @ X.mean(0) + t)[:, 2]  # t of the result refers to the centroid
        ratio = rec.t[:, 2] / centroid_depth
        assert np.ptp(ratio) < 1e-9 * ratio.mean()


def test_para_with_wrong_f_is_not_exact_and_orthographic_has_no_depth():
    seq = sequence("para")
    assert align_rms(seq.truth.points, Para(f=300.0).reconstruct(seq).points) > 1e-4
    assert np.isnan(Orthographic().reconstruct(seq).t[:, 2]).all()


def test_affine_methods_are_biased_on_perspective_data():
    seq = sequence("perspective")
    errs = [score(seq, m.reconstruct(seq))["shape_rms_mirror"] for m in (Weak(), Para())]
    assert 0.01 < errs[1] < errs[0]  # para beats weak on an off-axis approach


def test_point_order_permutes_the_result():
    seq = sequence("weak")
    perm = np.random.default_rng(3).permutation(seq.points)
    a = Weak().reconstruct(seq).points
    b = Weak().reconstruct(seq.subset(perm)).points
    assert align_rms(a[perm], b, mirror=True) < 1e-10  # same shape, up to the free rotation


def test_planar_scene_is_degenerate():
    seq = sequence("weak", planar=True)
    with pytest.raises(DegenerateError, match="rank < 3"):
        Weak().reconstruct(seq)


def test_missing_entries_refused():
    seq = sequence("weak")
    seq.tracks[2, 5] = np.nan
    with pytest.raises(InputError, match="complete tracks"):
        Weak().reconstruct(seq)
