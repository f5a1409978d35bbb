"""MATLAB .mat files (the vgg-pba scenes, the dinosaur's cameras, Hopkins 155), read with
scipy.io.loadmat; every failure is one InputError line naming the file."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import scipy.io

from bench.types import InputError, check_array


def load_mat(path: str | Path, keys: tuple[str, ...]) -> dict:
    """The variables `keys` of a MATLAB v5 .mat file (numeric arrays as float64, cell
    arrays as object arrays); InputError when the file is unreadable or lacks a key."""
    path = Path(path)
    try:
        data = scipy.io.loadmat(path, variable_names=list(keys))
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except Exception as exc:  # noqa: BLE001 - scipy's parser fails in many ways on bad bytes
        raise InputError(f"{path}: not a readable MATLAB .mat file ({type(exc).__name__}: "
                         f"{' '.join(str(exc).split())})") from None
    missing = [k for k in keys if k not in data]
    if missing:
        raise InputError(f"{path}: no variable {missing[0]!r} (expected {', '.join(keys)})")
    return {k: data[k] if data[k].dtype == object else data[k].astype(np.float64)
            for k in keys}


def matrix(path: str | Path, name: str, value, shape: tuple) -> np.ndarray:
    """`value` as a finite float64 array of `shape` (None = any size), or InputError naming
    the file and the variable."""
    try:
        return check_array(name, value, shape)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
