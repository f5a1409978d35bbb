"""Whitespace-separated numeric text files, and the measurement-matrix format.

A measurement matrix (Tomasi-Kanade 1992; the Buchanan-Fitzgibbon 2005 data) is a text
file of 2M rows and N columns: row 2m holds the x and row 2m+1 the y coordinates of the N
points in frame m, and a marker value (0.0 in the rotating-dinosaur file) marks a point
that frame does not see.

Every malformed file raises bench.types.InputError with one line `FILE:LINE: what is wrong`.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from bench.types import InputError


def read_rows(path: str | Path) -> list[tuple[int, list[str]]]:
    """The non-blank lines of an ASCII text file as (line number from 1, tokens)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read the file ({exc.strerror or exc})") from None
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise InputError(f"{path}:{line}: not a text file (byte 0x{data[exc.start]:02x} is "
                         "not ASCII)") from None
    rows = [(i, line.split()) for i, line in enumerate(text.splitlines(), start=1)]
    return [(i, tokens) for i, tokens in rows if tokens]


def token_text(token: str) -> str:
    """A token for an error message: quoted, escaped to one line, at most 20 characters."""
    return repr(token if len(token) <= 20 else token[:17] + "...")


def check_columns(path: Path, line: int, tokens: list[str], columns: int) -> None:
    if len(tokens) != columns:
        raise InputError(f"{path}:{line}: expected {columns} columns, found {len(tokens)}")


def parse_number(path: Path, line: int, token: str, allow_nan: bool = False) -> float:
    """A finite float (or NaN when allowed) from a token, or InputError naming file and line."""
    try:
        value = float(token)
    except ValueError:
        raise InputError(f"{path}:{line}: {token_text(token)} is not a number") from None
    if math.isinf(value) or (math.isnan(value) and not allow_nan):
        raise InputError(f"{path}:{line}: {token_text(token)} is not a finite number")
    return value


def read_numbers(path: str | Path, columns: int | None = None, *,
                 allow_nan: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """A numeric table (L, columns) and the file line number (L,) of each row.

    columns=None takes the column count of the first row; every row must have it.
    """
    path = Path(path)
    rows = read_rows(path)
    if not rows:
        raise InputError(f"{path}: the file holds no numbers")
    columns = len(rows[0][1]) if columns is None else columns
    values = np.empty((len(rows), columns))
    for r, (line, tokens) in enumerate(rows):
        check_columns(path, line, tokens, columns)
        values[r] = [parse_number(path, line, tok, allow_nan) for tok in tokens]
    return values, np.array([line for line, _ in rows])


def load_measurement_matrix(path: str | Path, missing: float = 0.0) -> np.ndarray:
    """Tracks (M, N, 2) from a 2M x N measurement matrix, NaN where both x and y are `missing`.

    missing: the marker value (NaN allowed, then 'nan' tokens mark missing entries).
    A point with only one of its two coordinates equal to the marker is an error.
    """
    path = Path(path)
    marker_nan = math.isnan(missing)
    values, lines = read_numbers(path, allow_nan=marker_nan)
    if len(values) % 2:
        raise InputError(f"{path}: {len(values)} rows; a measurement matrix has two rows "
                         "(x, then y) per frame")
    W = values.reshape(len(values) // 2, 2, values.shape[1])  # (M, 2, N)
    gone = np.isnan(W) if marker_nan else W == missing
    half = gone[:, 0] != gone[:, 1]
    if half.any():
        m, n = (int(i) for i in np.argwhere(half)[0])
        row = 2 * m + int(not gone[m, 0, n])  # the row that holds the marker
        raise InputError(f"{path}:{lines[row]}: column {n + 1} holds the missing marker "
                         f"{missing!r} in only one of the x and y rows of frame {m}")
    tracks = matrix_tracks(values)
    tracks[gone.transpose(0, 2, 1)] = np.nan
    return tracks


def matrix_tracks(values: np.ndarray) -> np.ndarray:
    """Tracks (M, N, 2) of a 2M x N measurement matrix (row 2m: x, row 2m+1: y of frame m)."""
    M2, N = values.shape
    return values.reshape(M2 // 2, 2, N).transpose(0, 2, 1).copy()
