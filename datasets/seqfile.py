"""The sequence file: users bring their own tracks as an .npz file or as CSV (docs/datasets.md).

NPZ (read with allow_pickle=False semantics; no pickle is ever unpickled): keys
- `tracks` (M, N, 2) float pixels, NaN where a point is not seen (required);
- `K` (3, 3) or (M, 3, 3) intrinsics; `principal_point` (2,) when only that is known;
- `image_size` (2,): the images' width and height, px (true images outside them are
  scored apart; without it every one counts as inside);
- `points3d` (N, 3), `R` (M, 3, 3), `t` (M, 3): the truth, camera-from-world
  x_cam = R X + t;
- `tracks_true` (M, N, 2): the noise-free true images of every point in every frame,
  seen or not (image truth, for `truth_px`);
- `name`: a 0-d string;
- `frame_names` (M,) strings: the image file of each frame, in frame order (sequences made
  from images; read into `meta`);
- `rec_points3d`, `rec_R`, `rec_t`, `rec_images`: the result part of a saved reconstruction
  (runner, `save=true`); accepted and ignored, so such files load as their sequence.

CSV: a folder (or its tracks file, any *.csv) holding
- `tracks.csv`, header `frame,point,x,y`, one row per observation (ids from 0);
- optional `points3d.csv`, header `point,X,Y,Z`, one row per point;
- optional `tracks_true.csv`, header `frame,point,x,y`, one row per frame and point: the
  image truth;
- optional `camera.json`, an object with `K`, and optionally `principal_point`, `R`,
  `t`, `image_size`, `name`, `frame_names` (arrays as nested lists, the names a list of
  strings).

Saving then loading gives an identical sequence (tracks, K, principal point, image size,
truth and name, bit for bit; `meta` records where it was loaded from). Anything malformed raises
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
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from bench.types import ConfigError, InputError, Sequence, Truth, check_array

#: A file's arrays (as float64) may take at most this share of the memory available when
#: it is read: a trial needs several times as much again for W, the methods' products and
#: the scoring's residuals (measured on a 1000 x 20000 file: a peak of 5.1 times its arrays
#: for every affine method, tests/test_big_file.py).
MEMORY_SHARE = 1 / 6
#: A limit of its own (bytes, or with K, M, G, T: binary multiples) for shared machines:
#: the config key max_file_bytes, else this environment variable.
LIMIT_ENV = "BENCH_MAX_FILE_BYTES"
#: Python objects per parsed CSV row (ids, values, line number), for the memory limit.
CSV_ROW_BYTES = 320
MAX_JSON_BYTES = 64 * 2**20

NPZ_KEYS = ("tracks", "K", "principal_point", "image_size", "points3d", "R", "t", "tracks_true",
            "name", "frame_names")
TEXT_KEYS = {"name": (), "frame_names": (None,)}
IGNORED_KEYS = ("rec_points3d", "rec_R", "rec_t", "rec_images")
CAMERA_KEYS = ("K", "principal_point", "image_size", "R", "t", "name", "frame_names")
TRACKS_HEADER = ("frame", "point", "x", "y")
POINTS_HEADER = ("point", "X", "Y", "Z")


def _fail(path: str, what: str, line: int | None = None) -> InputError:
    where = path if line is None else f"{path}:{line}"
    return InputError(f"{where}: {' '.join(str(what).split())}")


def _short(text: str, limit: int = 40) -> str:
    return repr(text if len(text) <= limit else text[:limit] + "...")


# --------------------------------------------------------------------------- memory
@dataclass(frozen=True)
class Budget:
    """How many bytes a file's arrays may take, and why (for the error message)."""

    bytes: int
    why: str


def _size(n: float) -> str:
    if n < 1e6:
        return f"{int(n)} bytes"
    return f"{n / 1e9:.3g} GB" if n >= 1e9 else f"{n / 1e6:.3g} MB"


def parse_bytes(value, key: str = "max_file_bytes") -> int | None:
    """A byte count from an int or a text like 2000000, 512M or 2G (binary multiples)."""
    if value is None or value == "":
        return None
    text = str(value).strip().upper().removesuffix("B")
    scale = 1024 ** (" KMGT".index(text[-1])) if text and text[-1] in "KMGT" else 1
    try:
        number = float(text[:-1] if scale > 1 else text)
    except ValueError:
        number = math.nan
    if isinstance(value, bool) or not number > 0 or math.isinf(number):
        raise ConfigError(f"{key}={value!r}; give a positive number of bytes, e.g. 2000000000 "
                          "or 2G")
    return int(number * scale)


def available_memory() -> int | None:
    """Bytes of memory this process can still get: MemAvailable (Linux), bounded by a
    cgroup v2 limit; free physical pages elsewhere; None where unknown."""
    avail = None
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    if avail is None:
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            return None
    try:
        with open("/sys/fs/cgroup/memory.max") as fh:
            cap = fh.read().strip()
        with open("/sys/fs/cgroup/memory.current") as fh:
            used = int(fh.read())
        if cap != "max":
            avail = min(avail, int(cap) - used)
    except (OSError, ValueError):
        pass
    return max(avail, 0)


def budget(max_bytes=None) -> Budget:
    """The limit of a file read now: MEMORY_SHARE of the available memory, or `max_bytes`
    (else env BENCH_MAX_FILE_BYTES) when that is lower."""
    own = parse_bytes(max_bytes) if max_bytes is not None else parse_bytes(
        os.environ.get(LIMIT_ENV), LIMIT_ENV)
    avail = available_memory()
    share = None if avail is None else int(avail * MEMORY_SHARE)
    if own is not None and (share is None or own <= share):
        return Budget(own, f"max_file_bytes={own}, from the config or {LIMIT_ENV}")
    if share is None:  # nothing known: only the declared-size and truncation checks hold
        return Budget(2**63, "no memory limit known")
    return Budget(share, f"1/{round(1 / MEMORY_SHARE)} of the {_size(avail)} of memory "
                         "available; a run needs the rest")


# --------------------------------------------------------------------------- loading
def load_sequence(path: str | os.PathLike, max_bytes=None) -> Sequence:
    """Read a sequence from an .npz file, a CSV folder or its tracks .csv file.

    max_bytes: a limit for the file's arrays below the memory-based one (see budget)."""
    p = os.path.expanduser(os.fspath(path))
    limit = budget(max_bytes)
    if os.path.isdir(p):
        return _load_csv(os.path.join(p, "tracks.csv"), limit)
    if not os.path.isfile(p):
        raise _fail(p, "no such file or folder; give an .npz file, a folder holding "
                       "tracks.csv, or a tracks .csv file")
    if p.lower().endswith(".csv"):
        return _load_csv(p, limit)
    return _load_npz(p, limit)


def _load_npz(path: str, limit: Budget) -> Sequence:
    arrays = read_npz(path, limit)
    if "tracks" not in arrays:
        raise _fail(path, f"no `tracks` array (found keys: {', '.join(arrays) or 'none'})")
    name = os.path.splitext(os.path.basename(path))[0]
    if "name" in arrays:
        name = str(arrays["name"][()])
    truth = None
    if any(k in arrays for k in ("points3d", "R", "t", "tracks_true")):
        truth = Truth(arrays.get("points3d"), arrays.get("R"), arrays.get("t"),
                      arrays.get("tracks_true"))
    seq = _sequence(path, name, arrays["tracks"], arrays.get("K"),
                    arrays.get("principal_point"), truth, "npz", arrays.get("image_size"))
    return _with_frame_names(path, seq, arrays.get("frame_names"))


def _with_frame_names(path: str, seq: Sequence, names) -> Sequence:
    """`seq` with meta["frame_names"] (one string per frame) when the file gives them."""
    if names is not None:
        names = [str(n) for n in names]
        if len(names) != seq.frames:
            raise _fail(path, f"frame_names: {len(names)} names for {seq.frames} frames")
        seq.meta["frame_names"] = names
    return seq


def read_npz(path: str, limit: Budget, keys: tuple[str, ...] = NPZ_KEYS,
             ignored: tuple[str, ...] = IGNORED_KEYS) -> dict[str, np.ndarray]:
    """The arrays of an .npz archive (float64, or for `name` a 0-d string), each checked
    before it is read: a known key (`keys`, or `ignored` ones, read but left out), numeric,
    no objects, all of them within `limit`, not truncated."""
    if not zipfile.is_zipfile(path):
        raise _fail(path, "not a readable .npz archive (a zip of .npy arrays): damaged, "
                          "truncated or another format")
    arrays: dict[str, np.ndarray] = {}
    try:
        with zipfile.ZipFile(path) as zf:
            infos = zf.infolist()
            found = []
            for info in infos:
                key = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
                if key not in keys + ignored:
                    raise _fail(path, f"unknown key {_short(key)}; valid keys: "
                                      f"{', '.join(keys + ignored)}")
                if key in found:
                    raise _fail(path, f"key {key!r} appears twice")
                found.append(key)
            left = limit.bytes
            for key, info in zip(found, infos):
                arr = _read_member(zf, info, path, key, Budget(left, limit.why))
                left -= arr.nbytes
                if key not in ignored:
                    arrays[key] = arr
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001
        # Untrusted bytes pass through zipfile, zlib and numpy's header parser, which fail
        # in many ways (BadZipFile, zlib.error, ValueError, tokenize.TokenError, ...);
        # every one of them means a damaged file.
        raise _fail(path, f"damaged .npz file ({type(exc).__name__}: {exc})") from None
    return arrays


def _read_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, path: str, key: str,
                 limit: Budget) -> np.ndarray:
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
        if key in TEXT_KEYS:
            want = TEXT_KEYS[key]
            if dtype.kind != "U" or len(shape) != len(want):
                what = "a 0-d string" if not want else "a 1-d array of strings"
                raise _fail(path, f"{key}: expected {what}, found dtype {dtype} shape {shape}")
        elif dtype.kind not in "fiu":
            raise _fail(path, f"{key}: expected a numeric (float or integer) array, found dtype "
                              f"{dtype}")
        if any(d < 0 for d in shape):
            raise _fail(path, f"{key}: declared shape {shape} has a negative size")
        count = math.prod(shape)
        nbytes = count * dtype.itemsize
        # as read, plus its float64 copy unless it is float64 already
        need = nbytes + (0 if dtype == np.float64 or key in TEXT_KEYS else 8 * count)
        if need > limit.bytes:
            raise _fail(path, f"{key}: declared shape {shape} of {dtype} needs {_size(need)}, "
                              f"more than the {_size(max(limit.bytes, 0))} left under the limit "
                              f"({limit.why})")
        if dtype.itemsize == 0:
            raise _fail(path, f"{key}: dtype {dtype} has no size")
        data, got = bytearray(nbytes), 0
        view = memoryview(data)
        while got < nbytes:  # in pieces: one read of it all would hold the bytes twice
            chunk = fp.read(min(nbytes - got, 2**24))
            if not chunk:
                break
            view[got:got + len(chunk)] = chunk
            got += len(chunk)
        if got != nbytes:
            raise _fail(path, f"{key}: truncated: shape {shape} needs {nbytes} bytes, found "
                              f"{got}")
        if fp.read(1):  # reading to the end also checks the member's CRC
            raise _fail(path, f"{key}: unexpected data after the array")
    arr = np.frombuffer(data, dtype=dtype, count=count) if count else np.empty(0, dtype)
    arr = arr.reshape(shape, order="F" if fortran else "C")
    return arr.copy() if key in TEXT_KEYS else arr.astype(np.float64, copy=False)


def _sequence(path: str, name: str, tracks, K, principal_point, truth: Truth | None,
              fmt: str, image_size) -> Sequence:
    """Build and validate the Sequence; errors name the file."""
    try:
        seq = Sequence(name, tracks, K, principal_point, truth,
                       meta={"source": path, "format": fmt}, image_size=image_size)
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
def _read_table(path: str, header: tuple[str, ...], ids: int, limit: Budget
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows of a CSV file with `header`: the first `ids` columns non-negative integers
    (below what `limit` can hold), the rest finite floats. Returns ids (R, ids) int64,
    values (R, rest) float64 and the line number of each row (R,)."""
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
                id_rows.append([_index(path, line, header[i], row[i], limit)
                                for i in range(ids)])
                value_rows.append([_value(path, line, header[i], row[i])
                                   for i in range(ids, len(header))])
                lines.append(line)
                if len(lines) * CSV_ROW_BYTES > limit.bytes:
                    raise _fail(path, f"more than {len(lines) - 1} rows: above the limit "
                                      f"({limit.why})", line)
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


def _index(path: str, line: int, column: str, text: str, limit: Budget) -> int:
    try:
        value = int(text)
    except ValueError:
        raise _fail(path, f"{column} must be a non-negative integer, found {_short(text)}",
                    line) from None
    if value < 0:
        raise _fail(path, f"{column} must be a non-negative integer, found {value}", line)
    if 16 * value >= limit.bytes:  # its frame or point alone would not fit
        raise _fail(path, f"{column} {value} is absurdly large: ids must be below "
                          f"{limit.bytes // 16} under the limit ({limit.why})", line)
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
    names = cam.get("frame_names")
    if names is not None and not (isinstance(names, list)
                                  and all(isinstance(n, str) for n in names)):
        raise _fail(path, "frame_names must be a list of strings, one per frame")
    out = {"name": cam.get("name"), "frame_names": names}
    shapes = {"principal_point": (2,), "image_size": (2,), "R": (None, 3, 3), "t": (None, 3)}
    for key in ("K", "principal_point", "image_size", "R", "t"):
        if key in cam:
            shape = shapes.get(key) or ((None, 3, 3) if _depth(cam[key]) == 3 else (3, 3))
            try:
                out[key] = check_array(key, cam[key], shape)
            except InputError as exc:
                raise _fail(path, str(exc)) from None
    return out


def _depth(value) -> int:
    """Nesting depth of a JSON list (by its first elements)."""
    depth = 0
    while isinstance(value, list) and value:
        value, depth = value[0], depth + 1
    return depth


def _load_csv(tracks_path: str, limit: Budget) -> Sequence:
    folder = os.path.dirname(tracks_path)
    if not os.path.isfile(tracks_path):
        raise _fail(tracks_path, "no such file; a CSV sequence needs tracks.csv (header "
                                 "`frame,point,x,y`)")
    ids, xy, lines = _read_table(tracks_path, TRACKS_HEADER, 2, limit)
    points_path = os.path.join(folder, "points3d.csv")
    camera_path = os.path.join(folder, "camera.json")
    points3d = None
    if os.path.isfile(points_path):
        pid, P, plines = _read_table(points_path, POINTS_HEADER, 1, limit)
        dup = _first_duplicate(pid[:, 0])
        if dup is not None:
            raise _fail(points_path, f"point {pid[dup[0], 0]} appears twice (first on line "
                                     f"{plines[dup[1]]})", plines[dup[0]])
        if len(pid) and pid.max() >= len(pid):
            r = int(np.argmax(pid[:, 0]))
            raise _fail(points_path, f"point ids must be 0 to {len(pid) - 1} (one row each), "
                                     f"found {pid[r, 0]}", plines[r])
        points3d = np.empty((len(pid), 3))
        points3d[pid[:, 0]] = P
    cam = _read_camera(camera_path) if os.path.isfile(camera_path) else {"name": None}
    # Sizes: from the ids, unless the truth or per-frame cameras say there are more.
    M = int(ids[:, 0].max()) + 1 if len(ids) else 0
    N = int(ids[:, 1].max()) + 1 if len(ids) else 0
    frame_arrays = [a for a in (cam.get("R"), cam.get("t")) if a is not None]
    if cam.get("K") is not None and cam["K"].ndim == 3:
        frame_arrays.append(cam["K"])
    if frame_arrays:
        declared = len(frame_arrays[0])
        if M > declared:
            r = int(np.argmax(ids[:, 0]))
            raise _fail(tracks_path, f"frame {M - 1} is beyond the {declared} frames of "
                                     "camera.json", lines[r])
        M = declared
    if points3d is not None:
        if N > len(points3d):
            r = int(np.argmax(ids[:, 1]))
            raise _fail(tracks_path, f"point {N - 1} has no row in points3d.csv (which has "
                                     f"{len(points3d)} points)", lines[r])
        N = len(points3d)
    if 16 * M * N > limit.bytes:
        raise _fail(tracks_path, f"{M} frames x {N} points need {_size(16 * M * N)}, above "
                                 f"the limit of {_size(limit.bytes)} ({limit.why})")
    dup = _first_duplicate(ids[:, 0] * N + ids[:, 1])
    if dup is not None:
        f, p = ids[dup[0]]
        raise _fail(tracks_path, f"duplicate observation of frame {f} point {p} (first on "
                                 f"line {lines[dup[1]]})", lines[dup[0]])
    tracks = np.full((M, N, 2), np.nan)
    tracks[ids[:, 0], ids[:, 1]] = xy
    images = _read_images(os.path.join(folder, "tracks_true.csv"), M, N, limit)
    truth = None
    if points3d is not None or "R" in cam or "t" in cam or images is not None:
        truth = Truth(points3d, cam.get("R"), cam.get("t"), images)
    name = cam["name"]
    if name is None:
        name = os.path.basename(os.path.abspath(folder))
    seq = _sequence(tracks_path, name, tracks, cam.get("K"), cam.get("principal_point"),
                    truth, "csv", cam.get("image_size"))
    return _with_frame_names(camera_path, seq, cam.get("frame_names"))


def _read_images(path: str, M: int, N: int, limit: Budget) -> np.ndarray | None:
    """The image truth (M, N, 2) from tracks_true.csv (every frame and point once), or
    None when there is no such file."""
    if not os.path.isfile(path):
        return None
    ids, xy, lines = _read_table(path, TRACKS_HEADER, 2, limit)
    over = np.nonzero((ids[:, 0] >= M) | (ids[:, 1] >= N))[0]
    if over.size:
        f, p = ids[over[0]]
        raise _fail(path, f"frame {f} point {p} is outside the {M} frames x {N} points of "
                          "tracks.csv", lines[over[0]])
    dup = _first_duplicate(ids[:, 0] * N + ids[:, 1])
    if dup is not None:
        f, p = ids[dup[0]]
        raise _fail(path, f"duplicate row for frame {f} point {p} (first on line "
                          f"{lines[dup[1]]})", lines[dup[0]])
    if len(ids) != M * N:
        raise _fail(path, f"{len(ids)} rows; the image truth needs one row for each of the "
                          f"{M} frames x {N} points")
    images = np.empty((M, N, 2))
    images[ids[:, 0], ids[:, 1]] = xy
    return images


# --------------------------------------------------------------------------- saving
def save_sequence(sequence: Sequence, path: str | os.PathLike) -> None:
    """Write `sequence` as .npz (a path ending in .npz) or as CSV (a folder, or the path of
    its tracks .csv file). Each file goes to a temporary file first, then is renamed."""
    p = os.path.expanduser(os.fspath(path))
    if p.lower().endswith(".npz"):
        _save_npz(sequence, p)
    elif p.lower().endswith(".csv"):
        _save_csv(sequence, p)
    else:
        _save_csv(sequence, os.path.join(p, "tracks.csv"))


def _arrays(sequence: Sequence) -> dict[str, np.ndarray]:
    out = {"tracks": sequence.tracks}
    tr = sequence.truth or Truth()
    for key, value in (("K", sequence.K), ("principal_point", sequence.principal_point),
                       ("image_size", sequence.image_size), ("points3d", tr.points),
                       ("R", tr.R), ("t", tr.t), ("tracks_true", tr.images)):
        if value is not None:
            out[key] = np.asarray(value, dtype=np.float64)
    return out


def _save_npz(sequence: Sequence, path: str) -> None:
    arrays = _arrays(sequence)
    arrays["name"] = np.array(str(sequence.name))
    if "frame_names" in sequence.meta:
        arrays["frame_names"] = np.array([str(n) for n in sequence.meta["frame_names"]])
    _write_atomic(path, "wb", lambda fh: np.savez(fh, **arrays))


def _save_csv(sequence: Sequence, tracks_path: str) -> None:
    folder = os.path.dirname(tracks_path) or "."
    arrays = _arrays(sequence)
    seen = sequence.observed()
    has_frames = any(k in arrays for k in ("R", "t")) or np.ndim(sequence.K) == 3
    # CSV sizes come from the largest ids unless points3d / per-frame arrays give them.
    if not has_frames and not seen[-1].any():
        raise _fail(tracks_path, f"cannot store as CSV: frame {sequence.frames - 1} has no "
                                 "observation and nothing else gives the number of frames; "
                                 "save as .npz")
    if "points3d" not in arrays and not seen[:, -1].any():
        raise _fail(tracks_path, f"cannot store as CSV: point {sequence.points - 1} is never "
                                 "seen and there is no points3d; save as .npz")
    m, n = np.nonzero(seen)
    rows = _track_rows(m, n, sequence.tracks[m, n])
    _write_atomic(tracks_path, "w", lambda fh: fh.write("\n".join(rows) + "\n"))
    points_path = os.path.join(folder, "points3d.csv")
    if "points3d" in arrays:
        rows = [",".join(POINTS_HEADER)]
        rows += [f"{i}," + ",".join(repr(float(v)) for v in X)
                 for i, X in enumerate(arrays["points3d"])]
        _write_atomic(points_path, "w", lambda fh: fh.write("\n".join(rows) + "\n"))
    elif os.path.exists(points_path):
        os.remove(points_path)  # stale: it would change the sequence read back
    images_path = os.path.join(folder, "tracks_true.csv")
    if "tracks_true" in arrays:
        m, n = np.nonzero(np.ones_like(seen))
        rows = _track_rows(m, n, arrays["tracks_true"][m, n])
        _write_atomic(images_path, "w", lambda fh: fh.write("\n".join(rows) + "\n"))
    elif os.path.exists(images_path):
        os.remove(images_path)
    cam = {k: arrays[k].tolist() for k in CAMERA_KEYS if k in arrays}
    cam["name"] = str(sequence.name)
    if "frame_names" in sequence.meta:
        cam["frame_names"] = [str(n) for n in sequence.meta["frame_names"]]
    _write_atomic(os.path.join(folder, "camera.json"), "w",
                  lambda fh: json.dump(cam, fh, indent=1))


def _track_rows(m: np.ndarray, n: np.ndarray, xy: np.ndarray) -> list[str]:
    """The lines of a tracks CSV: the header, then `frame,point,x,y` for frames m (R,),
    points n (R,) and pixels xy (R, 2), exactly (repr of the floats)."""
    rows = [",".join(TRACKS_HEADER)]
    rows += [f"{a},{b},{float(x)!r},{float(y)!r}" for a, b, (x, y) in zip(m, n, xy)]
    return rows


def save_text(path: str | os.PathLike, text: str) -> None:
    """Write a text file through a temporary file and a rename (nothing half-written)."""
    _write_atomic(os.fspath(path), "w", lambda fh: fh.write(text))


def _write_atomic(path: str, mode: str, write) -> None:
    """Call write(file) on a temporary file next to `path`, then rename it to `path`."""
    folder = os.path.dirname(path) or "."
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix="." + os.path.basename(path) + ".",
                               suffix=".tmp")
    try:
        with os.fdopen(fd, mode, **({} if "b" in mode else {"encoding": "utf-8",
                                                             "newline": ""})) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes it private; a sequence file is not secret
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


# --------------------------------------------------------------------------- dataset
@dataclass
class FileDataset:
    """A sequence file as a dataset (`dataset=file dataset.path=PATH`): every trial gives
    the same sequence.

    Parameters: path (mandatory): an .npz file, a CSV folder or its tracks .csv file
    (relative paths are taken from the current folder); max_bytes: a limit of the file's
    arrays below the memory-based one (load_sequence).
    """

    path: str
    max_bytes: int | str | None = None
    stochastic: ClassVar[bool] = False

    def sequence(self, rng: np.random.Generator | None = None) -> Sequence:
        if not isinstance(self.path, (str, os.PathLike)):
            raise ConfigError(f"file: `path` must be a file or folder path, got {self.path!r}")
        return load_sequence(self.path, self.max_bytes)
