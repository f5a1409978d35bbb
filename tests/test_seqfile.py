"""Sequence files: exact round trips, atomic writes, and a corpus of malformed files."""
from __future__ import annotations

import io
import json
import os
import pickle
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from bench.types import ConfigError, InputError, Sequence, Truth
from datasets.seqfile import FileDataset, load_sequence, save_sequence
from datasets.synthetic import Approach
from helpers import fuzz


def sample(missing=True, per_frame_K=False, truth=True, name="approach") -> Sequence:
    seq = Approach(scene_seed=1).sequence(np.random.default_rng(0))
    seq.tracks[2, 5] = seq.tracks[7, 0] = np.nan
    seq.tracks[3, 9] = -0.0
    if not missing:
        seq = Approach(scene_seed=1).sequence(np.random.default_rng(0))
    K = np.stack([seq.K * (1 + 1e-3 * m) for m in range(seq.frames)]) if per_frame_K else seq.K
    K = K.copy()
    if per_frame_K:
        K[:, 2] = [0, 0, 1]
    return Sequence(name, seq.tracks, K, truth=seq.truth if truth else None,
                    image_size=seq.image_size)


def assert_identical(a: Sequence, b: Sequence) -> None:
    assert a.name == b.name and a.image_size == b.image_size
    for x, y in [(a.tracks, b.tracks), (a.K, b.K), (a.principal_point, b.principal_point)]:
        assert (x is None) == (y is None)
        if x is not None:
            assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()
    assert (a.truth is None) == (b.truth is None)
    if a.truth is not None:
        for x, y in [(a.truth.points, b.truth.points), (a.truth.R, b.truth.R),
                     (a.truth.t, b.truth.t)]:
            assert (x is None) == (y is None)
            if x is not None:
                assert x.shape == y.shape and x.tobytes() == y.tobytes()


TARGETS = ["seq.npz", os.path.join("new", "seq.npz"), "folder",
           os.path.join("sub", "mytracks.csv")]


@pytest.mark.parametrize("target", TARGETS)
@pytest.mark.parametrize("kind", ["full", "per_frame_K", "no_truth", "points_only",
                                  "principal_point_only", "complete"])
def test_round_trip_is_bit_for_bit(tmp_path, target, kind):
    seq = {"full": lambda: sample(name="Räume 1"),
           "per_frame_K": lambda: sample(per_frame_K=True),
           "no_truth": lambda: sample(truth=False),
           "points_only": lambda: Sequence("p", sample().tracks, sample().K,
                                           truth=Truth(points=sample().truth.points)),
           "principal_point_only": lambda: Sequence("pp", sample().tracks,
                                                    principal_point=np.array([300.5, 299.0])),
           "complete": lambda: sample(missing=False)}[kind]()
    path = tmp_path / target
    save_sequence(seq, path)
    back = load_sequence(path)
    assert_identical(seq, back)
    assert back.meta["format"] == ("npz" if target.endswith(".npz") else "csv")
    assert not [f for f in os.listdir(path.parent if target != "folder" else path)
                if f.endswith(".tmp")]
    save_sequence(back, path)  # writing again over it gives the same again
    assert_identical(seq, load_sequence(path))


def test_image_size_is_kept_and_optional(tmp_path):
    seq = sample()
    assert seq.image_size == (600.0, 600.0)  # Approach's image_size [600, 600]
    for target in ("a.npz", "b"):
        save_sequence(seq, tmp_path / target)
        assert load_sequence(tmp_path / target).image_size == (600.0, 600.0)
        plain = Sequence("p", seq.tracks, seq.K)
        save_sequence(plain, tmp_path / target)  # without it: none read back
        assert load_sequence(tmp_path / target).image_size is None


def test_csv_floats_are_written_with_repr_precision(tmp_path):
    seq = sample()
    save_sequence(seq, tmp_path)
    rows = (tmp_path / "tracks.csv").read_text().splitlines()
    assert rows[0] == "frame,point,x,y"
    f, p, x, y = rows[1].split(",")
    assert float(x) == seq.tracks[int(f), int(p), 0] and x == repr(float(seq.tracks[0, 0, 0]))
    assert len(rows) == 1 + int(seq.observed().sum())


def test_stale_points3d_is_removed(tmp_path):
    save_sequence(sample(), tmp_path)
    save_sequence(sample(truth=False), tmp_path)
    assert not (tmp_path / "points3d.csv").exists()
    assert load_sequence(tmp_path).truth is None


def test_failed_write_leaves_nothing(tmp_path, monkeypatch):
    def boom(*args, **kwargs):
        raise OSError("disk full")
    monkeypatch.setattr(np, "savez", boom)
    with pytest.raises(OSError):
        save_sequence(sample(), tmp_path / "s.npz")
    assert os.listdir(tmp_path) == []


def test_csv_refuses_what_it_cannot_store(tmp_path):
    seq = sample(truth=False)
    seq.tracks[:, -1] = np.nan  # the last point is never seen: N would be lost
    with pytest.raises(InputError, match="save as .npz"):
        save_sequence(seq, tmp_path)
    save_sequence(seq, tmp_path / "s.npz")
    back = load_sequence(tmp_path / "s.npz")  # read back, the never-seen point is dropped
    assert back.meta["unobserved_points"] == [seq.points - 1]
    assert back.tracks.tobytes() == seq.tracks[:, :-1].tobytes()


def test_file_dataset(tmp_path):
    save_sequence(sample(), tmp_path / "s.npz")
    ds = FileDataset(str(tmp_path / "s.npz"))
    assert ds.stochastic is False
    assert_identical(sample(), ds.sequence(np.random.default_rng(0)))
    with pytest.raises(ConfigError, match="path"):
        FileDataset(None).sequence(np.random.default_rng(0))


def test_reconstruction_keys_are_ignored(tmp_path):
    seq = sample()
    np.savez(tmp_path / "rec.npz", tracks=seq.tracks, K=seq.K, rec_points3d=np.zeros((50, 3)),
             rec_R=np.zeros((11, 3, 3)), rec_t=np.zeros((11, 3)))
    assert load_sequence(tmp_path / "rec.npz").name == "rec"


# --------------------------------------------------------------------------- malformed files
def good() -> dict:
    seq = sample(missing=False)
    return {"tracks": seq.tracks, "K": seq.K, "points3d": seq.truth.points, "R": seq.truth.R,
            "t": seq.truth.t}


def npz(**changes):
    def make(folder):
        arrays = {k: v for k, v in {**good(), **changes}.items() if v is not None}
        path = folder / "bad.npz"
        np.savez(path, **arrays)
        return path
    return make


def raw(data: bytes, name="bad.npz"):
    def make(folder):
        (folder / name).write_bytes(data)
        return folder / name
    return make


def npy_member(header_shape, dtype="<f8", body=b""):
    """A zip holding tracks.npy whose header declares `header_shape`."""
    def make(folder):
        buf = io.BytesIO()
        np.lib.format.write_array_header_1_0(
            buf, {"descr": dtype, "fortran_order": False, "shape": header_shape})
        path = folder / "bad.npz"
        with zipfile.ZipFile(path, "w") as zf:
            zf.writestr("tracks.npy", buf.getvalue() + body)
        return path
    return make


def truncated(folder):
    path = npz()(folder)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    return path


def object_array(folder):
    path = folder / "bad.npz"
    np.savez(path, tracks=np.array([{"x": 1}, None], dtype=object))
    return path


def pickle_with_npz_suffix(folder):
    path = folder / "bad.npz"
    path.write_bytes(pickle.dumps({"tracks": np.zeros((3, 4, 2))}))
    return path


def plain_npy(folder):
    path = folder / "bad.npy"
    np.save(path, good()["tracks"])
    return path


def half_nan(folder):
    tracks = good()["tracks"].copy()
    tracks[1, 2, 0] = np.nan
    return npz(tracks=tracks)(folder)


def not_rotation(folder):
    R = good()["R"].copy()
    R[4] *= 1.1
    return npz(R=R)(folder)


def mirrored_rotation(folder):
    R = good()["R"].copy()
    R[3] = -R[3]
    return npz(R=R)(folder)


def with_value(key, index, value):
    def make(folder):
        a = good()[key].copy()
        a[index] = value
        return npz(**{key: a})(folder)
    return make


HEADER = "frame,point,x,y\n"


def csv_rows(n_frames=3, n_points=4):
    return "".join(f"{m},{n},{10.0 + m},{20.0 + n}\n" for m in range(n_frames)
                   for n in range(n_points))


def text(content: str, name="tracks.csv", extra: dict | None = None):
    def make(folder):
        (folder / name).write_text(content)
        for other, body in (extra or {}).items():
            (folder / other).write_text(body)
        return folder / name
    return make


def csv_with(camera=None, points3d=None, tracks=HEADER + csv_rows()):
    extra = {}
    if camera is not None:
        extra["camera.json"] = camera
    if points3d is not None:
        extra["points3d.csv"] = points3d
    return text(tracks, extra=extra)


K_JSON = json.dumps({"K": [[500.0, 0, 10], [0, 500, 10], [0, 0, 1]]})
P3D = "point,X,Y,Z\n" + "".join(f"{i},{i}.0,{i % 2}.0,{i % 3}.5\n" for i in range(4))

# (id, how to make the file, a word the message must hold, the CSV line it must name)
CORPUS = [
    ("missing-file", lambda d: d / "nothing.npz", "no such file", None),
    ("missing-folder-tracks", lambda d: d, "tracks.csv", None),
    ("npz-truncated", truncated, "npz", None),
    ("npz-garbage", raw(b"PK\x03\x04 this is not a zip file at all" * 5), "npz", None),
    ("npz-random-bytes", raw(bytes(range(256)) * 4), "npz", None),
    ("npz-empty-file", raw(b""), "npz", None),
    ("npz-pickle", pickle_with_npz_suffix, "npz", None),
    ("npz-object-array", object_array, "objects", None),
    ("npy-not-npz", plain_npy, "npz", None),
    ("npz-complex-dtype", npz(tracks=good()["tracks"].astype(complex)), "numeric", None),
    ("npz-string-dtype", npz(tracks=np.array(["a", "b"])), "numeric", None),
    ("npz-bool-dtype", npz(tracks=np.ones((11, 50, 2), bool)), "numeric", None),
    ("npz-structured", npz(tracks=np.zeros(3, dtype=[("x", "f8"), ("y", "f8")])), "numeric",
     None),
    ("npz-tracks-2d", npz(tracks=np.zeros((11, 50))), "tracks", None),
    ("npz-tracks-3-coords", npz(tracks=np.zeros((11, 50, 3))), "tracks", None),
    ("npz-K-shape", npz(K=np.eye(2)), "K", None),
    ("npz-K-not-intrinsics", npz(K=-np.eye(3)), "K", None),
    ("npz-points-shape", npz(points3d=np.zeros((50, 2))), "points3d", None),
    ("npz-points-count", npz(points3d=np.zeros((49, 3))), "points3d", None),
    ("npz-R-shape", npz(R=np.zeros((11, 3))), "R", None),
    ("npz-R-without-t", npz(t=None), "R and t", None),
    ("npz-R-not-rotation", not_rotation, "rotation", None),
    ("npz-R-mirror", mirrored_rotation, "rotation", None),
    ("npz-nan-K", with_value("K", (0, 0), np.nan), "NaN", None),
    ("npz-nan-points", with_value("points3d", (3, 1), np.nan), "NaN", None),
    ("npz-inf-tracks", with_value("tracks", (0, 0, 0), np.inf), "inf", None),
    ("npz-inf-t", with_value("t", (2, 2), np.inf), "inf", None),
    ("npz-half-nan", half_nan, "one coordinate", None),
    ("npz-zero-frames", npz(tracks=np.zeros((0, 50, 2)), K=None, points3d=None, R=None,
                            t=None), "0 frames", None),
    ("npz-zero-points", npz(tracks=np.zeros((11, 0, 2)), points3d=None), "0 points", None),
    ("npz-too-few-frames", npz(tracks=np.zeros((2, 50, 2)), R=None, t=None), "at least",
     None),
    ("npz-too-few-points", npz(tracks=np.zeros((11, 3, 2)), points3d=None), "at least", None),
    ("npz-unknown-key", npz(extra=np.zeros(3)), "valid keys: tracks", None),
    ("npz-no-tracks", npz(tracks=None), "tracks", None),
    ("npz-name-not-string", npz(name=np.array(3)), "name", None),
    ("npz-image-size-shape", npz(image_size=np.array([640.0])), "image_size", None),
    ("npz-image-size-zero", npz(image_size=np.array([640.0, 0.0])), "image_size", None),
    ("npz-image-size-nan", npz(image_size=np.array([np.nan, 480.0])), "NaN", None),
    ("npz-absurd-size", npy_member((10**12, 50, 2)), "limit", None),
    ("npz-header-lies", npy_member((11, 50, 2), body=b"\0" * 64), "truncated", None),
    ("npz-object-header", npy_member((3,), dtype="|O"), "objects", None),
    ("csv-empty", text(""), "empty", None),
    ("csv-missing-header", text(csv_rows()), "missing header", 1),
    ("csv-wrong-header", text("frame,point,u,v\n" + csv_rows()), "wrong header", 1),
    ("csv-duplicate-row", text(HEADER + csv_rows() + "1,2,5.0,6.0\n"), "duplicate", 14),
    ("csv-non-numeric", text(HEADER + "0,0,abc,1.0\n" + csv_rows()), "number", 2),
    ("csv-nan-value", text(HEADER + csv_rows() + "3,0,nan,1.0\n"), "finite", 14),
    ("csv-inf-value", text(HEADER + "0,0,1.0,inf\n"), "finite", 2),
    ("csv-negative-frame", text(HEADER + "-1,0,1.0,1.0\n"), "non-negative", 2),
    ("csv-negative-point", text(HEADER + csv_rows() + "1,-3,1.0,1.0\n"), "non-negative", 14),
    ("csv-fractional-id", text(HEADER + "0,1.5,1.0,1.0\n"), "integer", 2),
    ("csv-absurd-frame", text(HEADER + csv_rows() + f"{10**12},0,1.0,1.0\n"), "absurd", 14),
    ("csv-absurd-area", text(HEADER + csv_rows() + f"{10**6},{10**6},1.0,1.0\n"), "limit",
     None),
    ("csv-too-few-columns", text(HEADER + "0,0,1.0\n"), "expected 4 values", 2),
    ("csv-too-many-columns", text(HEADER + "0,0,1.0,2.0,3.0\n"), "expected 4 values", 2),
    ("csv-not-utf8", raw(HEADER.encode() + b"\xff\xfe\x00garbage\n", name="tracks.csv"),
     "UTF-8", None),
    ("csv-nul-bytes", raw(HEADER.encode() + b"0,0,1\x00,2\n", name="tracks.csv"), "number",
     None),
    ("csv-too-few-frames", text(HEADER + csv_rows(n_frames=2)), "at least", None),
    ("csv-points3d-header", csv_with(points3d="id,X,Y,Z\n0,1,2,3\n"), "header", 1),
    ("csv-points3d-nan", csv_with(points3d="point,X,Y,Z\n0,1,2,nan\n"), "finite", 2),
    ("csv-points3d-gap", csv_with(points3d="point,X,Y,Z\n0,1,2,3\n5,1,2,3\n"), "point ids",
     3),
    ("csv-points3d-duplicate", csv_with(points3d="point,X,Y,Z\n0,1,2,3\n0,1,2,3\n"), "twice",
     3),
    ("csv-point-beyond-points3d", csv_with(points3d=P3D, tracks=HEADER + csv_rows(3, 5)),
     "points3d.csv", 6),
    ("json-invalid", csv_with(camera='{"K": [[1, 0, 0],\n [0, 1 0]]}'), "invalid JSON", 2),
    ("json-unknown-key", csv_with(camera='{"K": [[1,0,0],[0,1,0],[0,0,1]], "f": 3}'),
     "valid keys", None),
    ("json-K-nan", csv_with(camera='{"K": [[NaN,0,0],[0,1,0],[0,0,1]]}'), "NaN", None),
    ("json-K-shape", csv_with(camera='{"K": [[1,0],[0,1]]}'), "K", None),
    ("json-K-ragged", csv_with(camera='{"K": [[1,0,0],[0,1],[0,0,1]]}'), "K", None),
    ("json-K-strings", csv_with(camera='{"K": [["a","b","c"],[0,1,0],[0,0,1]]}'), "K", None),
    ("json-not-object", csv_with(camera="[1, 2, 3]"), "object", None),
    ("json-name-not-string", csv_with(camera=K_JSON[:-1] + ', "name": 5}'), "name", None),
    ("json-image-size-negative", csv_with(camera=K_JSON[:-1] + ', "image_size": [-640, 480]}'),
     "image_size", None),
    ("json-frames-beyond-R", csv_with(camera=json.dumps({"R": [np.eye(3).tolist()] * 2,
                                                         "t": [[0, 0, 5]] * 2})),
     "beyond", 10),
]


@pytest.mark.parametrize("make,needle,line", [c[1:] for c in CORPUS],
                         ids=[c[0] for c in CORPUS])
def test_malformed_file_gives_one_line_naming_it(tmp_path, make, needle, line):
    path = make(tmp_path)
    with pytest.raises(InputError) as err:
        load_sequence(path)
    msg = str(err.value)
    assert "\n" not in msg and needle in msg, msg
    assert str(tmp_path) in msg, msg
    if line is not None:
        assert f":{line}: " in msg, msg


def test_corpus_is_large_enough():
    assert len(CORPUS) >= 30


# --------------------------------------------------------------------------- property tests
PROPS = settings(max_examples=40, deadline=None,
                 suppress_health_check=[HealthCheck.function_scoped_fixture])


def valid_file(path) -> None:
    """A valid sequence file at `path`: .npz, or tracks .csv (3 frames of 4 points)."""
    if path.suffix == ".csv":
        path.write_text(HEADER + csv_rows())
    else:
        np.savez(path, **good())


@PROPS
@given(data=st.none() | st.binary(max_size=2000), suffix=st.sampled_from([".npz", ".csv"]))
def test_random_bytes_never_crash(tmp_path, data, suffix):
    """Random bytes, or (None) a valid file."""
    path = tmp_path / f"r{suffix}"
    if data is None:
        valid_file(path)
    else:
        path.write_bytes(data)
    fuzz(lambda: load_sequence(path), data is None)


@PROPS
@given(data=st.binary(max_size=400), cut=st.integers(0, 3000))
def test_corrupted_npz_never_crashes(tmp_path, data, cut):
    """Bytes of a valid file overwritten at `cut`: none (empty data) leaves it valid."""
    path = tmp_path / "c.npz"
    np.savez(path, **good())
    whole = path.read_bytes()
    cut = min(cut, len(whole))
    path.write_bytes(whole[:cut] + data + whole[cut + len(data):])
    seq = fuzz(lambda: load_sequence(path), not data)
    if not data:
        np.testing.assert_array_equal(seq.tracks, good()["tracks"])


@PROPS
@given(tracks=st.none() | hnp.arrays(dtype=st.sampled_from([np.float64, np.float32, np.int16,
                                                             np.uint8]),
                                     shape=hnp.array_shapes(min_dims=0, max_dims=4,
                                                            max_side=6)),
       key=st.sampled_from(["tracks", "K", "points3d", "R", "t", "principal_point"]))
def test_random_arrays_never_crash(tmp_path, tracks, key):
    """A random array under `key` beside valid tracks; None: the valid file's own array."""
    arrays = good() if tracks is None else {"tracks": np.zeros((4, 5, 2)), key: tracks}
    path = tmp_path / "a.npz"
    np.savez(path, **arrays)
    seq = fuzz(lambda: load_sequence(path), tracks is None)
    if seq is not None:
        assert seq.tracks.dtype == np.float64 and seq.tracks.ndim == 3


@PROPS
@given(lines=st.none() | st.lists(st.lists(st.one_of(st.integers(-5, 12).map(str),
                                                     st.floats(allow_nan=True).map(repr),
                                                     st.text(max_size=4)),
                                           min_size=0, max_size=5), max_size=20))
def test_random_csv_never_crashes(tmp_path, lines):
    """Random rows under the header; None: the rows of 3 frames of 4 points."""
    body = HEADER + (csv_rows() if lines is None else
                     "".join(",".join(row) + "\n" for row in lines))
    (tmp_path / "tracks.csv").write_text(body, encoding="utf-8", errors="surrogatepass")
    seq = fuzz(lambda: load_sequence(tmp_path / "tracks.csv"), lines is None)
    if lines is None:
        assert seq.tracks.shape == (3, 4, 2)
