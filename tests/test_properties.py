"""Property-based tests: whatever bytes or arrays arrive, the harness answers with its own
errors (bench.types.InputError; ConfigError where a dataset documents it), never with an
unhandled exception; valid inputs drawn among them load (a loader that refused everything
would fail), and what it saves it reads back identically."""
from __future__ import annotations

import io
import json
import tempfile
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from bench.types import ConfigError, InputError, Sequence, Truth
from datasets.matrix import load_measurement_matrix, read_numbers
from datasets.projection import project
from datasets.recorded import Dino, House
from datasets.seqfile import load_sequence, save_sequence
from datasets.vgg import read_camera, read_matches
from helpers import fuzz

SETTINGS = settings(max_examples=120, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])
FEW = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# --------------------------------------------------------------------------- strategies
#: Tokens of whitespace- and comma-separated text files, good and bad.
TOKENS = st.sampled_from(["0", "1", "2", "7", "-1", "3.5", "1e308", "1e400", "-0", "nan",
                          "inf", "*", "", "x", "9" * 19, "9" * 400, "0x10", "1_0", " ", "\t",
                          "\ufeff", "é", "\x00", '"', "1,2", "NaN"])
TEXT_FILES = st.lists(st.lists(TOKENS, max_size=12), max_size=25)


def text_file(rows, sep=" ") -> bytes:
    return "\n".join(sep.join(r) for r in rows).encode("utf-8")


ANY_BYTES = st.binary(max_size=600) | TEXT_FILES.map(text_file)
#: Valid tracks (M >= 3 frames, N >= 4 points, every point seen) with pixel-like values.
VALID_TRACKS = st.tuples(st.integers(3, 6), st.integers(4, 8)).flatmap(
    lambda mn: hnp.arrays(np.float64, (*mn, 2), elements=st.floats(-1e4, 1e4, width=64)))


def npy(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def npz_file(tracks: np.ndarray) -> bytes:
    return zip_of([("tracks.npy", npy(tracks))])


def csv_file(tracks: np.ndarray) -> bytes:
    """tracks.csv of `tracks` (M, N, 2): the header, then `frame,point,x,y` per entry."""
    rows = [f"{m},{n},{x!r},{y!r}" for m, frame in enumerate(tracks)
            for n, (x, y) in enumerate(frame.tolist())]
    return ("frame,point,x,y\n" + "\n".join(rows) + "\n").encode()


def either(fuzzed, valid):
    """(input, whether it is valid): a fuzzed input, or a valid one."""
    return fuzzed.map(lambda x: (x, False)) | valid.map(lambda x: (x, True))


def loaded_tracks(seq, tracks: np.ndarray) -> None:
    """A valid input loaded as what it holds."""
    np.testing.assert_array_equal(seq.tracks, tracks)


ANY_DTYPE = (hnp.floating_dtypes() | hnp.integer_dtypes() | hnp.unsigned_integer_dtypes()
             | hnp.complex_number_dtypes() | hnp.boolean_dtypes()
             | hnp.unicode_string_dtypes(max_len=4) | hnp.byte_string_dtypes(max_len=4)
             | hnp.datetime64_dtypes() | hnp.timedelta64_dtypes())
ANY_ARRAY = hnp.arrays(ANY_DTYPE, hnp.array_shapes(min_dims=0, max_dims=4, min_side=0,
                                                   max_side=6))


def npy_member(shape, descr, fortran, payload: bytes) -> bytes:
    """A .npy member with an arbitrary header (shape, dtype text, order) and payload."""
    head = "{'descr': %r, 'fortran_order': %r, 'shape': %r, }" % (descr, fortran, shape)
    head = head.ljust((len(head) + 12) // 64 * 64 + 53) + "\n"
    return (b"\x93NUMPY\x01\x00" + len(head).to_bytes(2, "little") + head.encode("latin-1")
            + payload)


MEMBERS = st.tuples(
    st.sampled_from(["tracks.npy", "K.npy", "points3d.npy", "R.npy", "t.npy", "name.npy",
                     "principal_point.npy", "other.npy", "tracks", "../tracks.npy"]),
    st.one_of(
        st.binary(max_size=200),
        st.builds(npy_member,
                  st.lists(st.integers(-2, 9) | st.just(2**40), max_size=4).map(tuple),
                  st.sampled_from(["<f8", ">f8", "<f4", "<i8", "|u1", "<c16", "<U3", "|O",
                                   "|b1", "<M8[s]", "|V8", "[('a', '<f8')]", "bogus", "<f0"]),
                  st.booleans(), st.binary(max_size=600))))


def zip_of(members) -> bytes:
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # duplicate names in a zip
        with zipfile.ZipFile(buf, "w") as zf:
            for name, data in members:
                zf.writestr(name, data)
    return buf.getvalue()


# 10**400: an integer no float holds.
JSON = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.just(10**400)
                    | st.text(max_size=3),
                    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(
                        st.sampled_from(["K", "principal_point", "R", "t", "name", "f"]), inner,
                        max_size=4), max_leaves=30)


# --------------------------------------------------------------------------- sequence files
@SETTINGS
@given(drawn=either(ANY_BYTES, VALID_TRACKS),
       name=st.sampled_from(["s.npz", "s.csv", "s.NPZ", "s.txt"]))
def test_random_bytes_as_sequence_file(drawn, name):
    data, valid = drawn
    if valid:  # what is not .csv is read as .npz
        data = csv_file(data) if name.endswith(".csv") else npz_file(data)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / name
        path.write_bytes(data)
        seq = fuzz(lambda: load_sequence(path), valid)
        if valid:
            loaded_tracks(seq, drawn[0])


@SETTINGS
@given(drawn=either(st.lists(MEMBERS, max_size=4), VALID_TRACKS))
def test_random_npz_members(drawn):
    members, valid = drawn
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "s.npz"
        path.write_bytes(npz_file(members) if valid else zip_of(members))
        seq = fuzz(lambda: load_sequence(path), valid)
        if valid:
            loaded_tracks(seq, members)


@SETTINGS
@given(rows=either(TEXT_FILES, VALID_TRACKS), header=st.booleans(),
       points=st.none() | TEXT_FILES, camera=st.none() | JSON | st.binary(max_size=60))
def test_random_csv_folder(rows, header, points, camera):
    rows, valid = rows
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        if valid:  # a valid tracks.csv alone
            (folder / "tracks.csv").write_bytes(csv_file(rows))
            seq = fuzz(lambda: load_sequence(folder), valid)
            return loaded_tracks(seq, rows)
        head = "frame,point,x,y\n" if header else ""
        (folder / "tracks.csv").write_bytes(head.encode() + text_file(rows, ","))
        if points is not None:
            (folder / "points3d.csv").write_bytes(b"point,X,Y,Z\n" + text_file(points, ","))
        if camera is not None:
            data = camera if isinstance(camera, bytes) else json.dumps(camera).encode()
            (folder / "camera.json").write_bytes(data)
        fuzz(lambda: load_sequence(folder), valid)


# --------------------------------------------------------------------------- arrays
#: A valid value of each part of a sequence of 4 frames and 5 points.
VALID_PARTS = {"tracks": np.arange(40.0).reshape(4, 5, 2),
               "K": np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]]),
               "principal_point": np.array([320.0, 240.0]), "points3d": np.ones((5, 3)),
               "R": np.stack([np.eye(3)] * 4), "t": np.zeros((4, 3))}


@SETTINGS
@given(key=st.sampled_from(sorted(VALID_PARTS)),
       value=either(ANY_ARRAY | st.lists(st.floats() | st.text(max_size=2), max_size=5),
                    st.just(None)))
def test_random_arrays_to_sequence(key, value):
    value, valid = value
    parts = {"tracks": np.zeros((4, 5, 2)), "K": None, "principal_point": None,
             "points3d": None, "R": None, "t": None}
    parts[key] = VALID_PARTS[key] if valid else value
    if key in ("R", "t"):
        parts["R" if key == "t" else "t"] = VALID_PARTS["R" if key == "t" else "t"]
    truth = Truth(parts["points3d"], parts["R"], parts["t"])
    seq = fuzz(lambda: Sequence("s", parts["tracks"], parts["K"], parts["principal_point"],
                                truth), valid)
    if seq is not None:
        assert seq.tracks.dtype == np.float64 and seq.tracks.shape[2] == 2
        assert not np.isinf(seq.tracks).any()


def sequences():
    """Valid sequences: M >= 3 frames, N >= 4 points, unseen points (NaN pairs) sprinkled,
    optional K, principal point and truth."""
    @st.composite
    def build(draw):
        M, N = draw(st.integers(3, 6)), draw(st.integers(4, 8))
        finite = st.floats(-1e6, 1e6, allow_nan=False, width=64)
        tracks = draw(hnp.arrays(np.float64, (M, N, 2), elements=finite))
        seen = draw(hnp.arrays(np.bool_, (M, N)))
        seen[:, -1] = seen[-1] = True  # the CSV form takes M and N from the largest ids
        tracks[~seen] = np.nan
        K = None
        if draw(st.booleans()):
            f = draw(st.floats(1, 1e4))
            K = np.array([[f, draw(finite), draw(finite)], [0, f, draw(finite)], [0, 0, 1]])
        pp = None if K is not None or draw(st.booleans()) else np.array([draw(finite), 0.5])
        truth = None
        if draw(st.booleans()):
            truth = Truth(draw(hnp.arrays(np.float64, (N, 3), elements=finite)))
        return Sequence(draw(st.text("abc xyz-", min_size=1, max_size=8)), tracks, K, pp,
                        truth)
    return build()


def same(a: Sequence, b: Sequence) -> None:
    np.testing.assert_array_equal(a.tracks, b.tracks)
    for x, y in ((a.K, b.K), (a.principal_point, b.principal_point)):
        assert (x is None) == (y is None)
        if x is not None:
            np.testing.assert_array_equal(x, y)
    assert (a.truth is None) == (b.truth is None)
    if a.truth is not None:
        np.testing.assert_array_equal(a.truth.points, b.truth.points)
    assert a.name == b.name


@SETTINGS
@given(seq=sequences(), form=st.sampled_from(["s.npz", "folder", "folder/tracks.csv"]))
def test_save_then_load_is_identical(seq, form):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / form
        save_sequence(seq, path)
        same(seq, load_sequence(path))


# --------------------------------------------------------------------------- recorded
def write_house(folder: Path) -> None:
    """A valid three-view Model House layout of 6 points (every point in every view)."""
    rng = np.random.default_rng(5)
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    R = np.stack([np.eye(3)] * 3)
    t = np.array([[0.0, 0, 10], [0.5, 0, 10], [1.0, 0, 10]])
    X = rng.uniform(-1, 1, (6, 3))
    tracks = project(X, R, t, K)
    for m in range(3):
        np.savetxt(folder / f"house.{m:03d}.P", K @ np.c_[R[m], t[m]])
        np.savetxt(folder / f"house.{m:03d}.corners", tracks[m])
    (folder / "house.nview-corners").write_text("".join(f"{n} {n} {n}\n" for n in range(6)))
    np.savetxt(folder / "house.p3d", X)


@SETTINGS
@given(name=st.sampled_from(["house.nview-corners", "house.000.P", "house.002.P",
                             "house.001.corners", "house.p3d"]),
       data=st.none() | ANY_BYTES, frames=st.sampled_from([None, "0-2", [0, 1, 2]]))
def test_random_recorded_files(name, data, frames):
    """`data` replaces one file of a valid layout; None leaves it valid."""
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "model-house"
        folder.mkdir()
        write_house(folder)
        if data is not None:
            (folder / name).write_bytes(data)
        seq = fuzz(lambda: House(tmp, frames=frames).sequence(None), data is None,
                   (InputError, ConfigError))
        if data is None:
            assert (seq.frames, seq.points) == (3, 6)


#: Valid for every text loader below: 6 rows (3 frames of x, y) of 4 corner numbers, none
#: of them a missing-entry marker; read_camera reads the first 3 rows.
VALID_TABLE = st.lists(st.lists(st.integers(1, 999).map(str), min_size=4, max_size=4),
                       min_size=6, max_size=6)


@SETTINGS
@given(drawn=either(ANY_BYTES, VALID_TABLE), missing=st.sampled_from([0.0, float("nan"), -1.0]))
def test_random_text_tables(drawn, missing):
    data, valid = drawn
    with tempfile.TemporaryDirectory() as tmp:
        path, camera = Path(tmp) / "f.txt", Path(tmp) / "P.txt"
        path.write_bytes(text_file(data) if valid else data)
        camera.write_bytes(text_file(data[:3]) if valid else data)
        for load in (lambda: load_measurement_matrix(path, missing), lambda: read_matches(path),
                     lambda: read_camera(camera), lambda: read_numbers(path)):
            fuzz(load, valid)
        if valid:
            np.testing.assert_array_equal(read_numbers(path)[0], np.array(data, dtype=float))


@FEW
@given(rows=either(st.lists(st.lists(st.sampled_from(["0", "0.0", "1", "2.5", "300", "nan",
                                                      "-7"]), min_size=4, max_size=4),
                            min_size=0, max_size=12), VALID_TABLE))
def test_random_measurement_matrix_dataset(rows):
    rows, valid = rows
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "rotdino").mkdir()
        (Path(tmp) / "rotdino" / "m.txt").write_bytes(text_file(rows))
        seq = fuzz(lambda: Dino(tmp, file="m.txt", cameras=None).sequence(None), valid,
                   (InputError, ConfigError))
        if valid:
            assert seq.tracks.shape == (3, 4, 2)


# --------------------------------------------------------------------------- edge cases
@pytest.mark.parametrize("K", [[""], np.array(["a"]), [[1.0, 2.0], [3.0]]],
                         ids=["empty-text", "strings", "ragged"])
def test_non_numeric_K(K):
    with pytest.raises(InputError, match="^K: "):
        Sequence("s", np.zeros((4, 5, 2)), K)


def test_huge_json_integer(tmp_path):
    (tmp_path / "tracks.csv").write_text("frame,point,x,y\n" + "".join(
        f"{m},{n},{m + n},{m * n}\n" for m in range(3) for n in range(4)))
    (tmp_path / "camera.json").write_text('{"K": %d}' % 10**400)
    with pytest.raises(InputError, match="camera.json"):
        load_sequence(tmp_path)


def test_complex_tracks():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(InputError, match="tracks"):
            Sequence("s", np.full((4, 5, 2), 1 + 2j))
