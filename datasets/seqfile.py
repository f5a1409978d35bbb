"""The sequence file: users bring their own tracks as an .npz file or as CSV (DESIGN.md).

NPZ (read with allow_pickle=False semantics; no pickle is ever unpickled): keys
- `tracks` (M, N, 2) float pixels, NaN where a point is not seen (required);
- `K` (3, 3) or (M, 3, 3) intrinsics; `principal_point` (2,) when only that is known;
- `points3d` (N, 3), `R` (M, 3, 3), `t` (M, 3): the truth, camera-from-world
  x_cam = R X + t;
- `name`: a 0-d string;
- `rec_points3d`, `rec_R`, `rec_t`: the result part of a saved reconstruction
  (runner, `save=true`); accepted and ignored, so such files load as their sequence.

CSV: a folder (or its tracks file, any *.csv) holding
- `tracks.csv`, header `frame,point,x,y`, one row per observation (ids from 0);
- optional `points3d.csv`, header `point,X,Y,Z`, one row per point;
- optional `camera.json`, an object with `K`, and optionally `principal_point`, `R`,
  `t`, `name` (arrays as nested lists).

Saving then loading gives an identical sequence (tracks, K, principal point, truth and
name, bit for bit; `meta` records where it was loaded from). Anything malformed raises
bench.types.InputError with one line naming the file (and the line, for CSV) and what is
wrong. Files are written to a temporary file in the same folder and then renamed, so a
failure never leaves a half-written file.
"""
from __future__ import annotations

import csv
import json
import math
import os
import tempfile
import zipfile
import zlib
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from bench.types import ConfigError, InputError, Sequence, Truth

#: Largest number of array elements (or CSV cells) a file may declare: a 2**25-element
#: float64 array is 256 MB, far beyond any tracked sequence, and refusing more keeps an
#: absurd declared size from allocating memory.
MAX_ELEMENTS = 2**25
MAX_JSON_BYTES = 64 * 2**20

NPZ_KEYS = ("tracks", "K", "principal_point", "points3d", "R", "t", "name")
IGNORED_KEYS = ("rec_points3d", "rec_R", "rec_t")
CAMERA_KEYS = ("K", "principal_point", "R", "t", "name")
TRACKS_HEADER = ("frame", "point", "x", "y")
POINTS_HEADER = ("point", "X", "Y", "Z")

# What reading a damaged zip or .npy member can raise.
_READ_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, OSError, EOFError,
                ValueError, KeyError, NotImplementedError, RuntimeError, OverflowError,
                TypeError, SyntaxError, MemoryError)


def _fail(path: str, what: str, line: int | None = None) -> InputError:
    where = path if line is None else f"{path}:{line}"
    return InputError(f"{where}: {' '.join(str(what).split())}")


def _short(text: str, limit: int = 40) -> str:
    return repr(text if len(text) <= limit else text[:limit] + "...")


# --------------------------------------------------------------------------- loading
def load_sequence(path: str | os.PathLike) -> Sequence:
    """Read a sequence from an .npz file, a CSV folder or its tracks .csv file."""
    p = os.path.expanduser(os.fspath(path))
    if os.path.isdir(p):
        return _load_csv(os.path.join(p, "tracks.csv"))
    if not os.path.isfile(p):
        raise _fail(p, "no such file or folder; give an .npz file, a folder holding "
                       "tracks.csv, or a tracks .csv file")
    if p.lower().endswith(".csv"):
        return _load_csv(p)
    return _load_npz(p)


def _load_npz(path: str) -> Sequence:
    arrays = _read_npz(path)
    if "tracks" not in arrays:
        raise _fail(path, f"no `tracks` array (found keys: {', '.join(arrays) or 'none'})")
    name = os.path.splitext(os.path.basename(path))[0]
    if "name" in arrays:
        name = str(arrays["name"][()])
    truth = None
    if any(k in arrays for k in ("points3d", "R", "t")):
        truth = Truth(arrays.get("points3d"), arrays.get("R"), arrays.get("t"))
    return _sequence(path, name, arrays["tracks"], arrays.get("K"),
                     arrays.get("principal_point"), truth, "npz")


def _read_npz(path: str) -> dict[str, np.ndarray]:
    """The arrays of an .npz archive, each checked before it is read: numeric (or, for
    `name`, a 0-d string), no objects, at most MAX_ELEMENTS elements, not truncated."""
    if not zipfile.is_zipfile(path):
        raise _fail(path, "not an .npz archive (a zip of .npy arrays) nor a .csv file")
    arrays: dict[str, np.ndarray] = {}
    try:
        with zipfile.ZipFile(path) as zf:
            infos = zf.infolist()
            keys = []
            for info in infos:
                key = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
                if key not in NPZ_KEYS + IGNORED_KEYS:
                    raise _fail(path, f"unknown key {_short(key)}; valid keys: "
                                      f"{', '.join(NPZ_KEYS + IGNORED_KEYS)}")
                if key in keys:
                    raise _fail(path, f"key {key!r} appears twice")
                keys.append(key)
            for key, info in zip(keys, infos):
                arr = _read_member(zf, info, path, key)
                if key not in IGNORED_KEYS:
                    arrays[key] = arr
    except InputError:
        raise
    except _READ_ERRORS as exc:
        raise _fail(path, f"damaged .npz file ({type(exc).__name__}: {exc})") from None
    return arrays


def _read_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, path: str, key: str) -> np.ndarray:
    fmt = np.lib.format
    with zf.open(info) as fp:
        version = fmt.read_magic(fp)
        if version == (1, 0):
            shape, fortran, dtype = fmt.read_array_header_1_0(fp)
        elif version == (2, 0):
            shape, fortran, dtype = fmt.read_array_header_2_0(fp)
        else:
            raise _fail(path, f"{key}: unsupported .npy format version {version}")
        if dtype.hasobject:
            raise _fail(path, f"{key}: holds Python objects (pickled data), which are never "
                              "loaded; store plain numeric arrays")
        if key == "name":
            if dtype.kind != "U" or shape != ():
                raise _fail(path, f"name: expected a 0-d string, found dtype {dtype} shape {shape}")
        elif dtype.kind not in "fiu":
            raise _fail(path, f"{key}: expected a numeric (float or integer) array, found dtype "
                              f"{dtype}")
        count = math.prod(shape)
        if count > MAX_ELEMENTS:
            raise _fail(path, f"{key}: declared shape {shape} has {count} elements, more than "
                              f"the limit of {MAX_ELEMENTS}")
        if dtype.itemsize == 0:
            raise _fail(path, f"{key}: dtype {dtype} has no size")
        nbytes = count * dtype.itemsize
        data = fp.read(nbytes)
        if len(data) != nbytes:
            raise _fail(path, f"{key}: truncated: shape {shape} needs {nbytes} bytes, found "
                              f"{len(data)}")
        if fp.read(1):  # reading to the end also checks the member's CRC
            raise _fail(path, f"{key}: unexpected data after the array")
    arr = np.frombuffer(data, dtype=dtype, count=count) if count else np.empty(0, dtype)
    arr = arr.reshape(shape, order="F" if fortran else "C")
    return arr.copy() if key == "name" else arr.astype(np.float64)


def _sequence(path: str, name: str, tracks, K, principal_point, truth: Truth | None,
              fmt: str) -> Sequence:
    """Build and validate the Sequence; errors name the file."""
    try:
        seq = Sequence(name, tracks, K, principal_point, truth,
                       meta={"source": path, "format": fmt})
    except InputError as exc:
        raise _fail(path, str(exc)) from None
    if seq.truth is not None and seq.truth.R is not None:
        R = seq.truth.R
        err = np.abs(R @ np.swapaxes(R, 1, 2) - np.eye(3)).max(axis=(1, 2))
        bad = np.nonzero((err > 1e-6) | (np.linalg.det(R) <= 0))[0]
        if bad.size:
            raise _fail(path, f"R: frame {int(bad[0])} is not a proper rotation "
                              "(orthonormal with determinant +1)")
    return seq


# --------------------------------------------------------------------------- CSV
def _read_table(path: str, header: tuple[str, ...], ids: int
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows of a CSV file with `header`: the first `ids` columns non-negative integers,
    the rest finite floats. Returns ids (R, ids) int64, values (R, rest) float64 and the
    line number of each row (R,)."""
    want = ",".join(header)
    id_rows, value_rows, lines = [], [], []
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            seen_header = False
            for row in reader:
                line = reader.line_num
                if not any(field.strip() for field in row):
                    continue
                if not seen_header:
                    if [f.strip() for f in row] != list(header):
                        found = ",".join(row)
                        missing = "missing header" if _numeric(row) else "wrong header"
                        raise _fail(path, f"{missing}: the first line must be `{want}`, "
                                          f"found {_short(found)}", line)
                    seen_header = True
                    continue
                if len(row) != len(header):
                    raise _fail(path, f"expected {len(header)} values ({want}), found "
                                      f"{len(row)}", line)
                id_rows.append([_index(path, line, header[i], row[i]) for i in range(ids)])
                value_rows.append([_value(path, line, header[i], row[i])
                                   for i in range(ids, len(header))])
                lines.append(line)
                if len(lines) > MAX_ELEMENTS // len(header):
                    raise _fail(path, f"more than {MAX_ELEMENTS // len(header)} rows", line)
    except InputError:
        raise
    except UnicodeDecodeError as exc:
        raise _fail(path, f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except (csv.Error, OSError, ValueError) as exc:
        raise _fail(path, f"unreadable CSV ({exc})") from None
    if not seen_header:
        raise _fail(path, f"empty file; the first line must be `{want}`")
    return (np.array(id_rows, dtype=np.int64).reshape(-1, ids),
            np.array(value_rows, dtype=np.float64).reshape(-1, len(header) - ids),
            np.array(lines, dtype=np.int64))


def _numeric(row: list[str]) -> bool:
    try:
        [float(f) for f in row]
    except ValueError:
        return False
    return True


def _index(path: str, line: int, column: str, text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise _fail(path, f"{column} must be a non-negative integer, found {_short(text)}",
                    line) from None
    if value < 0:
        raise _fail(path, f"{column} must be a non-negative integer, found {value}", line)
    if value >= MAX_ELEMENTS:
        raise _fail(path, f"{column} {value} is absurdly large (ids must be below "
                          f"{MAX_ELEMENTS})", line)
    return value


def _value(path: str, line: int, column: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise _fail(path, f"{column} must be a number, found {_short(text)}", line) from None
    if not math.isfinite(value):
        raise _fail(path, f"{column} must be finite, found {_short(text.strip())}; leave out "
                          "the rows of points that are not seen", line)
    return value


def _first_duplicate(keys: np.ndarray) -> tuple[int, int] | None:
    """(row, row of its first occurrence) of the first row repeating an earlier key."""
    uniq, first = np.unique(keys, return_index=True)
    first_of = first[np.searchsorted(uniq, keys)]
    dup = np.nonzero(first_of != np.arange(len(keys)))[0]
    return None if dup.size == 0 else (int(dup[0]), int(first_of[dup[0]]))


def _read_camera(path: str) -> dict:
    try:
        if os.path.getsize(path) > MAX_JSON_BYTES:
            raise _fail(path, f"larger than {MAX_JSON_BYTES} bytes")
        with open(path, encoding="utf-8-sig") as fh:
            cam = json.load(fh)
    except InputError:
        raise
    except json.JSONDecodeError as exc:
        raise _fail(path, f"invalid JSON ({exc.msg}, column {exc.colno})", exc.lineno) from None
    except UnicodeDecodeError as exc:
        raise _fail(path, f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except (OSError, ValueError, RecursionError) as exc:
        raise _fail(path, f"unreadable JSON ({type(exc).__name__}: {exc})") from None
    if not isinstance(cam, dict):
        raise _fail(path, f"expected a JSON object with keys {', '.join(CAMERA_KEYS)}")
    unknown = [k for k in cam if k not in CAMERA_KEYS]
    if unknown:
        raise _fail(path, f"unknown key {_short(unknown[0])}; valid keys: {', '.join(CAMERA_KEYS)}")
    if "name" in cam and not isinstance(cam["name"], str):
        raise _fail(path, f"name must be a string, found {type(cam['name']).__name__}")
    out = {"name": cam.get("name")}
    shapes = {"K": None, "principal_point": (2,), "R": (None, 3, 3), "t": (None, 3)}
    for key, shape in shapes.items():
        if key in cam:
            value = np.asarray(cam[key], dtype=object)
            if shape is None:
                shape = (3, 3) if value.ndim == 2 else (None, 3, 3)
            try:
                from bench.types import check_array
                out[key] = check_array(key, cam[key], shape)
            except InputError as exc:
                raise _fail(path, str(exc)) from None
    return out
