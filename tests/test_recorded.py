"""Loaders and datasets of the recorded sequences (datasets/recorded.py, vgg.py, matrix.py)."""
from __future__ import annotations

import struct
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hydra.utils import instantiate
from hypothesis import given, settings
from hypothesis import strategies as st
from omegaconf import OmegaConf

from bench.scoring import align_rms
from bench.types import ConfigError, InputError
from datasets.matrix import load_measurement_matrix
from datasets.projection import depths, project
from datasets.recorded import Dino, House, Merton, frame_indices
from datasets.vgg import HOUSE, MERTON, REFLECTION, load_vgg, read_matches
from helpers import fuzz

CONF = Path(__file__).resolve().parents[1] / "bench" / "conf" / "dataset"


def reprojection_px(seq) -> float:
    """RMS pixel distance (per observed point) between the truth's projections and the corners."""
    tr = seq.truth
    d = (project(tr.points, tr.R, tr.t, seq.K) - seq.tracks)[seq.observed()]
    return float(np.sqrt((d**2).sum(axis=1).mean()))


# --------------------------------------------------------------------------- real data
@pytest.mark.recorded
@pytest.mark.parametrize("kwargs, frames, points, observed", [
    (dict(), 5, 182, 1.0),
    (dict(frames="0-6"), 7, 95, 1.0),
    (dict(frames=None, complete=False), 10, 672, 0.4235),
    (dict(frames=[0, 2, 4, 6]), 4, 95, 1.0),
])
def test_house_counts(data_root, kwargs, frames, points, observed):
    seq = House(data_root, **kwargs).sequence(np.random.default_rng(0))
    assert seq.tracks.shape == (frames, points, 2)
    assert seq.observed().mean() == pytest.approx(observed, abs=1e-4)
    assert seq.K.shape == (frames, 3, 3) and seq.truth.points.shape == (points, 3)
    assert seq.meta["points_total"] == 672 and seq.meta["world_reflected"]


@pytest.mark.recorded
def test_merton_and_dino_counts(data_root):
    merton = Merton(data_root).sequence(None)
    assert merton.tracks.shape == (3, 717, 2)
    assert Merton(data_root, complete=True).sequence(None).points == 241
    assert not merton.meta["world_reflected"]
    dino = Dino(data_root, cameras=None).sequence(None)
    assert dino.tracks.shape == (36, 319, 2)
    assert dino.observed().sum() * 2 == 5302
    assert dino.K is None and dino.principal_point is None and dino.truth is None
    assert np.nanmin(dino.tracks) > 0  # the 0.0 markers became NaN


def plain_px(folder: Path, layout, views) -> float:
    """The RMS pixel distance (per observed point) between the corners and the projections
    of the 3-D points by the raw camera matrices, read with numpy alone: P [X; 1]."""
    X = np.loadtxt(folder / layout.points)
    rows = [line.split() for line in (folder / layout.matches).read_text().splitlines()
            if line.strip()]
    squares = []
    for v, view in enumerate(views):
        P = np.loadtxt(folder / layout.cameras.format(view))
        corners = np.loadtxt(folder / layout.corners.format(view))
        for n, row in enumerate(rows):
            if row[v] != "*":
                q = P @ np.append(X[n], 1.0)
                squares.append(((q[:2] / q[2] - corners[int(row[v])]) ** 2).sum())
    return float(np.sqrt(np.mean(squares)))


@pytest.mark.recorded
@pytest.mark.parametrize("make, folder, layout, views", [
    (lambda root: House(root, frames=None, complete=False), "model-house", HOUSE, range(10)),
    (lambda root: Merton(root), "merton-college-1", MERTON, range(1, 4)),
])
def test_truth_in_harness_convention(data_root, make, folder, layout, views):
    seq = make(data_root).sequence(None)
    tr = seq.truth
    np.testing.assert_allclose(np.linalg.det(tr.R), 1.0, atol=1e-12)
    np.testing.assert_allclose(tr.R @ tr.R.transpose(0, 2, 1), np.broadcast_to(np.eye(3), tr.R.shape),
                               atol=1e-12)
    assert (seq.K[:, 0, 0] > 0).all() and (seq.K[:, 1, 1] > 0).all()
    assert (depths(tr.points, tr.R, tr.t)[seq.observed()] > 0).all()
    # The corners are P's projections directly (no half-pixel shift): 0.6248 / 0.1676 px,
    # as the raw files give them
    px = plain_px(Path(data_root) / folder, layout, views)
    assert reprojection_px(seq) == pytest.approx(px, rel=1e-9)


def two_view_points(seq, a: int, b: int) -> np.ndarray:
    """Points (N, 3) reconstructed by the essential matrix of frames a, b (Hartley-Zisserman
    Sect. 9.6; linear 8-point, cheirality, linear triangulation): right-handed by construction."""
    Ks = seq.intrinsics()
    x = [np.c_[seq.tracks[f], np.ones(seq.points)] @ np.linalg.inv(Ks[f]).T for f in (a, b)]
    A = np.einsum("ni,nj->nij", x[1], x[0]).reshape(-1, 9)
    E = np.linalg.svd(A)[2][-1].reshape(3, 3)
    u, _, vt = np.linalg.svd(E)
    W = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    best = None
    for R in (u @ W @ vt, u @ W.T @ vt):
        R = R * np.sign(np.linalg.det(R))
        for t in (u[:, 2], -u[:, 2]):
            P0, P1 = np.eye(3, 4), np.c_[R, t]
            X = np.array([np.linalg.svd(np.stack([p[0] * P0[2] - P0[0], p[1] * P0[2] - P0[1],
                                                  q[0] * P1[2] - P1[0], q[1] * P1[2] - P1[1]]))[2][-1]
                          for p, q in zip(x[0], x[1])])
            X = X[:, :3] / X[:, 3:]
            front = ((X[:, 2] > 0) & ((X @ R.T + t)[:, 2] > 0)).sum()
            if best is None or front > best[0]:
                best = (front, X)
    return best[1]


@pytest.mark.recorded
@pytest.mark.parametrize("make, frames", [
    (lambda root: House(root), (0, 4)),
    (lambda root: Merton(root, complete=True), (0, 2)),
])
def test_correct_reconstruction_needs_no_mirror(data_root, make, frames):
    """A perspective two-view reconstruction from the tracks (right-handed cameras) matches
    the truth with a proper rotation; against the file's raw points it would need a mirror."""
    seq = make(data_root).sequence(None)
    rec = two_view_points(seq, *frames)
    assert align_rms(seq.truth.points, rec) < 0.05
    if seq.meta["world_reflected"]:
        raw = seq.truth.points @ REFLECTION
        assert align_rms(raw, rec) > 0.2  # measured 0.33 against 0.023 for the reflected truth
        assert align_rms(raw, rec, mirror=True) < 0.05


@pytest.mark.recorded
@pytest.mark.parametrize("name, shape", [("house", (5, 182, 2)), ("merton", (3, 717, 2)),
                                         ("dino", (36, 314, 2))])
def test_yaml_configs_instantiate(data_root, name, shape):
    cfg = OmegaConf.load(CONF / f"{name}.yaml")
    cfg.root = data_root
    dataset = instantiate(cfg)
    assert type(dataset).stochastic is False
    assert dataset.sequence(np.random.default_rng(1)).tracks.shape == shape


def header_size(path: Path) -> tuple[int, int]:
    """(width, height) read from an image file's header: a binary PNM (P5/P6: magic, width,
    height) or a JPEG (the SOFn marker's height and width after its precision byte)."""
    data = path.read_bytes()
    if data[:2] in (b"P5", b"P6"):
        width, height = data.split(maxsplit=3)[1:3]
        return int(width), int(height)
    i = 2  # after the start-of-image marker, segments of FF marker, 2-byte length, body
    while data[i + 1] not in (0xC0, 0xC1, 0xC2):
        i += 2 + struct.unpack(">H", data[i + 2:i + 4])[0]
    height, width = struct.unpack(">HH", data[i + 5:i + 9])
    return width, height


@pytest.mark.recorded
@pytest.mark.parametrize("name, image", [("house", "model-house/images/house.000.pgm"),
                                         ("merton", "merton-college-1/images/001.jpg"),
                                         ("dino", "rotdino/images/viff.000.ppm")])
def test_image_size_is_the_images(data_root, name, image):
    path = Path(data_root) / image  # registered: the data_root fixture checked it is there
    cfg = OmegaConf.load(CONF / f"{name}.yaml")
    cfg.root = data_root
    assert instantiate(cfg).sequence(None).image_size == header_size(path)


@pytest.mark.recorded
@pytest.mark.parametrize("name, size", [
    ("corridor", (512, 512)), ("wadham", (1024, 768)),  # assumed: bench/conf/dataset/*.yaml
    ("cmu_house", (512, 480)),
    ("hopkins", (640, 480)),  # 1R2RC_truth.mat's width and height
])
def test_image_size_of_the_other_recorded_datasets(data_root, name, size):
    cfg = OmegaConf.load(CONF / f"{name}.yaml")
    cfg.root = data_root
    assert instantiate(cfg).sequence(None).image_size == size


def test_missing_data_root_is_one_line_config_error(tmp_path):
    with pytest.raises(ConfigError) as err:
        House(str(tmp_path / "nowhere")).sequence(None)
    msg = str(err.value)
    assert "\n" not in msg and str((tmp_path / "nowhere" / "model-house").resolve()) in msg
    assert "data_root=PATH" in msg and "BENCH_DATA_ROOT" in msg
    assert err.value.exit_code == 2


@pytest.mark.parametrize("frames, expected", [
    (None, [0, 1, 2, 3, 4, 5]), ("1-3", [1, 2, 3]), (" 2 - 5 ", [2, 3, 4, 5]), ([4, 0, 2], [0, 2, 4]),
])
def test_frame_indices(frames, expected):
    assert frame_indices(frames, 6, "x").tolist() == expected


@pytest.mark.parametrize("frames", ["a-b", "3-1", "0-9", [0, 0, 1], [0, 1, 6], ["0", "1", "2"],
                                    [True, 1, 2], "0,1,2"])
def test_frame_indices_rejects(frames):
    with pytest.raises(ConfigError, match="dataset x: frames"):
        frame_indices(frames, 6, "x")


# --------------------------------------------------------------------------- synthetic VGG
def scene(rng: np.random.Generator):
    """Three cameras looking at 8 points: K, R (3,3,3), t (3,3), points (8,3)."""
    K = np.array([[500.0, 0.5, 320], [0, 510, 240], [0, 0, 1]])
    R = np.empty((3, 3, 3))
    for m, a in enumerate((-0.2, 0.0, 0.25)):
        c, s = np.cos(a), np.sin(a)
        R[m] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
    t = np.array([[0.3, -0.1, 10.0], [0.0, 0.2, 10.5], [-0.2, 0.0, 9.5]])
    return K, R, t, rng.uniform(-2, 2, (8, 3))


def write_vgg(folder: Path, K, R, t, points, *, world=np.eye(3), sign=(1, -1, 1)) -> None:
    """Files in the house layout; the data's world is `world @ X`; P has the given signs."""
    tracks = project(points, R, t, K)
    for m in range(3):
        P = sign[m] * K @ np.c_[R[m] @ world.T, t[m]]
        np.savetxt(folder / f"house.{m:03d}.P", P, fmt="%.17g")
        np.savetxt(folder / f"house.{m:03d}.corners", tracks[m][::-1], fmt="%.17g")  # reversed order
    rows = [" ".join("*" if (m == 1 and n == 0) else str(7 - n) for m in range(3)) for n in range(8)]
    (folder / "house.nview-corners").write_text("\n".join(rows) + "\n\n")
    np.savetxt(folder / "house.p3d", points @ world.T, fmt="%.17g")


@pytest.mark.parametrize("world", [np.eye(3), REFLECTION], ids=["right-handed", "reflected"])
def test_vgg_loader_exact(tmp_path, world):
    K, R, t, X = scene(np.random.default_rng(3))
    write_vgg(tmp_path, K, R, t, X, world=world)
    seq = load_vgg(tmp_path, HOUSE, "toy")
    assert seq.meta["world_reflected"] == (np.linalg.det(world) < 0)
    np.testing.assert_allclose(seq.truth.points, X, atol=1e-10)
    np.testing.assert_allclose(seq.truth.R, R, atol=1e-10)
    np.testing.assert_allclose(seq.truth.t, t, atol=1e-9)
    np.testing.assert_allclose(seq.K, np.broadcast_to(K, (3, 3, 3)), atol=1e-9)
    np.testing.assert_allclose(seq.tracks[[0, 2]], project(X, R, t, K)[[0, 2]], atol=1e-9)
    assert np.isnan(seq.tracks[1, 0]).all() and seq.observed().sum() == 23


# One case per kind of damage: (file, line to replace (1-based), new text, line in message, words).
BROKEN = [
    ("house.nview-corners", 3, "5 x 5", 3, "'x' in column 2 is not a corner index"),
    ("house.nview-corners", 4, "4 4", 4, "expected 3 columns, found 2"),
    ("house.nview-corners", 2, "6 -6 6", 2, "'-6' in column 2 is not a corner index"),
    ("house.nview-corners", 5, "3 3 99", 5, "corner index 99 in column 3 is out of range"),
    ("house.nview-corners", 1, "7 7 1.5", 1, "'1.5' in column 3 is not a corner index"),
    ("house.001.corners", 2, "12.5 abc", 2, "'abc' is not a number"),
    ("house.001.corners", 6, "12.5", 6, "expected 2 columns, found 1"),
    ("house.002.corners", 1, "nan 3", 1, "'nan' is not a finite number"),
    ("house.000.P", 2, "1 2 3", 2, "expected 4 columns, found 3"),
    ("house.000.P", 3, "1 2 3 inf", 3, "'inf' is not a finite number"),
    ("house.p3d", 8, "1 2", 8, "expected 3 columns, found 2"),
]


@pytest.mark.parametrize("name, line, text, at, words", BROKEN)
def test_malformed_vgg_files(tmp_path, name, line, text, at, words):
    K, R, t, X = scene(np.random.default_rng(4))
    write_vgg(tmp_path, K, R, t, X)
    path = tmp_path / name
    lines = path.read_text().splitlines()
    lines[line - 1] = text
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError) as err:
        load_vgg(tmp_path, HOUSE, "toy")
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"{path}:{at}: ") and words in msg


@pytest.mark.parametrize("damage, words", [
    (lambda d: (d / "house.p3d").write_text("1 2 3\n"), "1 points, but"),
    (lambda d: (d / "house.001.P").write_text("1 0 0 0\n0 1 0 0\n"), "expected 3 rows"),
    (lambda d: (d / "house.001.P").write_text("1 0 0 0\n1 0 0 0\n0 0 1 5\n"), "singular"),
    (lambda d: (d / "house.002.corners").unlink(), "file not found"),
    (lambda d: (d / "house.002.corners").write_bytes(b"1 2\n\xff\xfe\x00\n"), ":2: not a text file"),
    (lambda d: (d / "house.nview-corners").write_text("\n \n"), "holds no matches"),
    (lambda d: (d / "house.000.P").write_text("1 0 0 0\n0 1 0 0\n0 0 1 0\n"), "behind the camera"),
])
def test_malformed_vgg_folder(tmp_path, damage, words):
    K, R, t, X = scene(np.random.default_rng(5))
    write_vgg(tmp_path, K, R, t, X)
    damage(tmp_path)
    with pytest.raises(InputError, match=words) as err:
        load_vgg(tmp_path, HOUSE, "toy")
    assert "\n" not in str(err.value) and str(tmp_path) in str(err.value)


# --------------------------------------------------------------------------- measurement matrix
def test_measurement_matrix_round_trip(tmp_path):
    rng = np.random.default_rng(6)
    tracks = rng.uniform(10, 500, (4, 6, 2))
    tracks[1, 2] = tracks[3, 0] = np.nan
    W = np.nan_to_num(tracks).transpose(0, 2, 1).reshape(8, 6)
    np.savetxt(tmp_path / "w.txt", W, fmt="%.17g")
    np.testing.assert_array_equal(load_measurement_matrix(tmp_path / "w.txt"), tracks)
    np.savetxt(tmp_path / "n.txt", np.where(W == 0, -1.0, W), fmt="%.17g")
    np.testing.assert_array_equal(load_measurement_matrix(tmp_path / "n.txt", missing=-1.0), tracks)


@pytest.mark.parametrize("text, at, words", [
    ("1 2 3\n4 5 6\n7 8 9\n", None, "3 rows; a measurement matrix has two rows"),
    ("1 2 3\n4 5\n", 2, "expected 3 columns, found 2"),
    ("1 2 3\n4 five 6\n", 2, "'five' is not a number"),
    ("1 0 3\n4 5 6\n", 1, "column 2 holds the missing marker 0.0 in only one"),
    ("1 2 3\n\n4 5 0\n", 3, "column 3 holds the missing marker"),
    ("", None, "holds no numbers"),
])
def test_malformed_measurement_matrix(tmp_path, text, at, words):
    path = tmp_path / "m.txt"
    path.write_text(text)
    with pytest.raises(InputError) as err:
        load_measurement_matrix(path)
    msg = str(err.value)
    prefix = f"{path}:{at}: " if at else f"{path}: "
    assert "\n" not in msg and msg.startswith(prefix) and words in msg


# --------------------------------------------------------------------------- fuzzing
TOKENS = st.sampled_from(["0", "1", "7", "12.5", "-3", "*", "nan", "1e999", "x", " ", "\t", "\n",
                          "\n\n", "-", "9" * 25, "\xff"])


#: Valid for both loaders below: 2 frames (x, y rows) of 3 points, corner numbers 1..99.
VALID_TABLE = st.lists(st.lists(st.integers(1, 99).map(str), min_size=3, max_size=3),
                       min_size=4, max_size=4).map(
    lambda rows: "\n".join(" ".join(r) for r in rows).encode())


@settings(max_examples=150, deadline=None)
@given(st.binary(max_size=300).map(lambda d: (d, False))
       | st.lists(TOKENS, max_size=60).map(lambda t: (" ".join(t).encode("latin-1"), False))
       | VALID_TABLE.map(lambda d: (d, True)))
def test_loaders_survive_any_bytes(drawn):
    data, valid = drawn
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "f.txt"
        path.write_bytes(data)
        tracks = fuzz(lambda: load_measurement_matrix(path), valid)
        fuzz(lambda: read_matches(path), valid)
        if valid:
            rows = np.array(data.decode().split(), dtype=float).reshape(4, 3)
            np.testing.assert_array_equal(tracks[:, :, 0], rows[0::2])  # x rows, then y
            np.testing.assert_array_equal(tracks[:, :, 1], rows[1::2])


@settings(max_examples=60, deadline=None)
@given(name=st.sampled_from(["house.nview-corners", "house.000.P", "house.001.corners",
                             "house.p3d"]),
       data=st.none() | st.lists(TOKENS, max_size=40).map(
           lambda t: " ".join(t).encode("latin-1")))
def test_vgg_loader_survives_any_file(name, data):
    """`data` replaces one file of a valid layout; None leaves it valid."""
    K, R, t, X = scene(np.random.default_rng(13))
    with tempfile.TemporaryDirectory() as tmp:
        write_vgg(Path(tmp), K, R, t, X)
        if data is not None:
            (Path(tmp) / name).write_bytes(data)
        fuzz(lambda: load_vgg(tmp, HOUSE, "toy"), data is None)


@pytest.mark.recorded
@pytest.mark.parametrize("make, words", [
    (lambda root: Dino(root, complete=True), "keep 0 tracks seen in >= 36 of them"),
    (lambda root: House(root, complete="yes"), "complete='yes'; expected true or false"),
    (lambda root: House(root, complete=False, min_views=6), "min_views=6; expected an integer in 1..5"),
    (lambda root: Dino(root, missing="zero"), "missing='zero'"),
])
def test_bad_dataset_parameters(data_root, make, words):
    with pytest.raises(ConfigError, match=words):
        make(data_root).sequence(None)


# --------------------------------------------------------------------------- dino cameras
def plain_dino_px(folder: Path) -> np.ndarray:
    """Each track's RMS reprojection distance (319,), px, triangulated by the plain DLT
    (Hartley-Zisserman Sect. 12.2, rows not scaled) from the raw measurement matrix (0, 0:
    unseen) and the raw cameras, read with numpy and scipy alone."""
    import scipy.io

    W = np.loadtxt(folder / "rotdino.M_inliers.txt")
    x, y = W[0::2], W[1::2]
    seen = (x != 0) | (y != 0)
    P = np.stack(list(scipy.io.loadmat(folder / "dino_Ps.mat")["P"].ravel()))
    err = np.empty(W.shape[1])
    for n in range(W.shape[1]):
        v = np.flatnonzero(seen[:, n])
        A = np.concatenate([x[v, n, None] * P[v, 2] - P[v, 0], y[v, n, None] * P[v, 2] - P[v, 1]])
        q = P[v] @ np.linalg.svd(A)[2][-1]
        d = q[:, :2] / q[:, 2:] - np.c_[x[v, n], y[v, n]]
        err[n] = np.sqrt((d ** 2).sum(axis=1).mean())
    return err


@pytest.mark.recorded
def test_dino_truth_from_its_cameras(data_root):
    seq = Dino(data_root).sequence(None)
    assert seq.tracks.shape == (36, 314, 2)  # 5 mismatched tracks left out of the truth
    # The raw files' own DLT (unscaled rows) gives these 5 beyond 2 px (3.7 to 20 px; the
    # next is at 1.8 px) and the median of the kept at 0.4112 px.
    raw = plain_dino_px(Path(data_root) / "rotdino")
    assert seq.meta["dropped_tracks"] == np.flatnonzero(raw > 2).tolist() == [85, 88, 116, 143,
                                                                             242]
    tr = seq.truth
    np.testing.assert_allclose(np.linalg.det(tr.R), 1.0, atol=1e-12)  # right-handed
    assert (depths(tr.points, tr.R, tr.t)[seq.observed()] > 0).all()
    np.testing.assert_allclose(seq.K, np.broadcast_to(seq.K[0], seq.K.shape), rtol=1e-6)
    # the turntable: camera centres on one circle, 10 degrees apart
    centres = -np.einsum("mji,mj->mi", tr.R, tr.t)
    radius = np.linalg.norm(centres - centres.mean(axis=0), axis=1)
    np.testing.assert_allclose(radius, radius.mean(), rtol=2e-3)
    steps = np.degrees(np.arccos(np.clip((np.einsum("mij,mij->m", tr.R[1:], tr.R[:-1]) - 1) / 2,
                                         -1, 1)))
    np.testing.assert_allclose(steps, 10.0, atol=0.15)
    # every kept track reprojects within 2 px RMS over its views, 0.411 px at the median
    d = project(tr.points, tr.R, tr.t, seq.K) - seq.tracks
    per_track = np.sqrt(np.nanmean((d**2).sum(axis=2), axis=0))
    assert per_track.max() < 2.0
    # (the harness's points come from scaled DLT rows, its cameras from K [R | t]: they
    # agree with the plain DLT to 1.3e-4 px at the median)
    assert np.median(per_track) == pytest.approx(np.median(raw[raw <= 2]), abs=5e-4)
    every = Dino(data_root, max_truth_px=None).sequence(None)
    assert every.points == 319 and every.truth.points.shape == (319, 3)


@pytest.mark.recorded
def test_dino_scores_every_affine_method(data_root):
    from bench.runner import prepare
    from bench.scoring import score
    from methods.affine_iterative import AffineIterative
    from methods.orthographic import Orthographic
    from methods.para import Para
    from methods.symmetric import Symmetric
    from methods.weak import Weak

    seq = Dino(data_root).sequence(None)
    filled = prepare(seq, Orthographic(), "complete").given  # the same for every method
    for method in (Orthographic(), Weak(), Para(), Symmetric(), AffineIterative()):
        s = score(seq, method.reconstruct(filled))
        assert 0 < s["shape_rms_mirror"] < 0.3 and 0 < s["rot_err_deg"] < 180, (method, s)
    # paraperspective and the affine iterations recover the shape to 3% of its size
    for method in (Para(), AffineIterative()):
        assert score(seq, method.reconstruct(filled))["shape_rms"] < 0.03


@pytest.mark.parametrize("value", [0.0, -1.0, "big", True])
def test_dino_bad_max_truth_px(tmp_path, value):
    folder = tmp_path / "rotdino"
    folder.mkdir()
    (folder / "rotdino.M_inliers.txt").write_text("1 2 3 4\n5 6 7 8\n" * 3)
    with pytest.raises(ConfigError, match=f"max_truth_px={value!r}"):
        Dino(str(tmp_path), max_truth_px=value).sequence(None)


def test_dino_missing_cameras_names_the_fetch_command(tmp_path):
    folder = tmp_path / "rotdino"
    folder.mkdir()
    (folder / "rotdino.M_inliers.txt").write_text("1 2 3 4 5\n5 6 7 8 9\n" * 3)
    with pytest.raises(ConfigError, match="dino_Ps.mat; fetch it with .*fetch dino`"):
        Dino(str(tmp_path)).sequence(None)
    assert Dino(str(tmp_path), cameras=None).sequence(None).truth is None
