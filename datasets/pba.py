"""The Oxford VGG scenes of the projective bundle adjustment datasets (Hong, Zach, Fitzgibbon
and Cipolla, ECCV 2016), under `<root>/vgg-pba/<Scene>/<scene>.mat`.

Each MATLAB file holds `M` (2F, N) pixel tracks (rows x1, y1, x2, y2, ...), `W` (2F, N)
the visibility mask (1 = seen) and `M_true` (2F, N): the noise-free images of the
ground-truth 3-D points under the VGG cameras, every entry, seen or not. There are no
cameras and no 3-D points, so the truth is the images (`truth_px`); `shape_rms` is NaN.

The principal point is not given: it is taken at the image centre (width / 2, height / 2)
of `image_size`. The focal length is not given either: `f` (px) is an assumed value that
the methods needing K use (null: only the principal point is known, and those methods
skip). The sizes and the defaults of `f` are in bench/conf/dataset/<name>.yaml;
docs/datasets.md says how they were chosen.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bench.types import ConfigError, InputError, Sequence, Truth
from datasets.matfile import load_mat, matrix
from datasets.matrix import matrix_tracks
from datasets.recorded import Recorded, existing_file
from datasets.recorded import image_size as recorded_image_size
from datasets.scenes import intrinsics


def image_camera(dataset: str, image_size: Any, f: Any) -> tuple[np.ndarray | None, np.ndarray]:
    """(K (3, 3) or None, principal point (2,)) for an image of `image_size` [width, height]
    px with the principal point at its centre and an assumed focal length `f` px (None: no
    K); ConfigError naming the bad parameter."""
    w, h = recorded_image_size(dataset, image_size)
    if f is None:
        return None, np.array([w / 2.0, h / 2.0])
    if isinstance(f, bool) or not isinstance(f, (int, float)) or not f > 0:
        raise ConfigError(f"dataset {dataset}: f={f!r}; expected an assumed focal length in "
                          "pixels (> 0), or null")
    K = intrinsics(float(f), w, h)
    return K, K[:2, 2].copy()


def load_pba(path: Path, name: str, K: np.ndarray | None = None,
             principal_point: np.ndarray | None = None,
             image_size: tuple[float, float] | None = None) -> Sequence:
    """Tracks (F, N, 2) with NaN where W is 0, and the image truth (F, N, 2) from M_true;
    K (3, 3), principal_point (2,) and image_size (width, height) as given."""
    mat = load_mat(path, ("M", "W", "M_true"))
    W = matrix(path, "W", mat["W"], (None, None))
    shape = W.shape
    if shape[0] % 2 or shape[0] < 2:
        raise InputError(f"{path}: W has {shape[0]} rows; expected two (x, y) per frame")
    seen = W != 0
    if not (seen[0::2] == seen[1::2]).all():
        raise InputError(f"{path}: W marks x seen and y unseen (or the reverse) for some point")
    M = np.asarray(mat["M"], dtype=np.float64)
    if M.shape != shape:
        raise InputError(f"{path}: M: expected shape {shape} (as W), found {M.shape}")
    M = matrix(path, "M (where W is 1)", np.where(seen, M, 0.0), shape)
    truth = matrix(path, "M_true", mat["M_true"], shape)
    tracks = matrix_tracks(np.where(seen, M, np.nan))
    try:
        return Sequence(name, tracks, K, principal_point, Truth(images=matrix_tracks(truth)),
                        meta={"source": path.parent.name}, image_size=image_size)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None


@dataclass
class PbaScene(Recorded):
    """One vgg-pba scene: `label` its dataset name (in messages), `folder` under the root,
    `file` in it, `image_size` [width, height] px (the principal point is its centre), `f`
    an assumed focal length px (None: no K)."""

    label: str = ""
    file: str = ""
    image_size: Any = (1024, 768)
    f: Any = None

    def load(self, path: Path) -> Sequence:
        size = recorded_image_size(self.label, self.image_size)
        K, pp = image_camera(self.label, size, self.f)
        return load_pba(existing_file(path / self.file, self.label), self.label, K, pp, size)
