"""Hopkins 155 (Tron and Vidal, CVPR 2007), one file per sequence under
`<root>/hopkins155/<sequence>/<sequence>_truth.mat`: points tracked through every frame of 2-5 rigidly moving groups, labelled.

`Hopkins(sequence, body)` is the tracks of one motion group (`body`, 0-based: label s =
body + 1) of one sequence: complete tracks, no 3-D truth, scored by the pixel fits. The
file's `y` (3, P, F) holds homogeneous pixels; its K is the normalization between `y` and
`x`, not a calibration: the principal point is taken at the image centre (width / 2,
height / 2, equal to that K's), the focal length is unknown, so K is known only with an
assumed `f` (px); without it the methods that need K skip, saying so.

Hopkins 155's own sub-sequences (`<name>_g12`, ...) repeat two groups of a three-group
sequence: they are refused here (use the parent with `body`) and left out of the suite.
Categories (README.txt of the data): traffic (cars*, truck*, kanatani1-2), articulated
(arm, articulated, dancing, head, kanatani3, people1-2, two_cranes), checkerboard (the
rest: the numbered sequences and three-cars).
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bench.types import ConfigError, InputError, Sequence
from datasets.matfile import load_mat, matrix
from datasets.pba import image_camera
from datasets.recorded import Recorded, data_folder, existing_file

FOLDER = "hopkins155"
_SUB = re.compile(r"_g\d\d$")
_TRAFFIC = re.compile(r"^(cars.*|truck.*|kanatani[12])$")
_ARTICULATED = {"arm", "articulated", "dancing", "head", "kanatani3", "people1", "people2",
                "two_cranes"}
NO_K = ("Hopkins 155's K is a normalization: the focal length is unknown; give an assumed one "
        "with dataset.f=PX")


def category(sequence: str) -> str:
    """checkerboard, traffic or articulated (the data's README.txt; bench.kernel.CATEGORIES);
    it goes into the sequence's meta, and from there into its rows' run_params."""
    if _TRAFFIC.match(sequence):
        return "traffic"
    return "articulated" if sequence in _ARTICULATED else "checkerboard"


def sequences(root: str) -> list[str]:
    """The sequence names under the root, sub-sequences left out, sorted."""
    folder = data_folder(root, FOLDER, "hopkins")
    return sorted(p.name for p in folder.iterdir() if p.is_dir() and not _SUB.search(p.name))


def load_group(path: Path, body: int, f: Any, name: str) -> Sequence:
    """Tracks (F, P_body, 2) of motion group `body` (label body + 1) in a *_truth.mat file."""
    mat = load_mat(path, ("y", "s", "width", "height"))
    y = matrix(path, "y", mat["y"], (3, None, None))
    labels = matrix(path, "s", mat["s"], (y.shape[1], 1))[:, 0]
    groups = np.unique(labels).astype(int)
    if not np.array_equal(groups, np.arange(1, len(groups) + 1)) or (labels % 1).any():
        raise InputError(f"{path}: s: expected group labels 1, 2, ..., found {groups.tolist()}")
    if isinstance(body, bool) or not isinstance(body, (int, np.integer)) or not (
            0 <= body < len(groups)):
        raise ConfigError(f"dataset hopkins: body={body!r}; {name} has {len(groups)} motion "
                          f"groups: body 0..{len(groups) - 1}")
    if not (y[2] > 0).all():
        raise InputError(f"{path}: y: the homogeneous coordinate must be positive")
    size = (matrix(path, "width", mat["width"], (1, 1)).item(),
            matrix(path, "height", mat["height"], (1, 1)).item())
    K, principal_point = image_camera("hopkins", size, f)
    keep = labels == body + 1
    tracks = (y[:2, keep] / y[2, keep]).transpose(2, 1, 0)
    try:
        return Sequence(name, tracks, K, principal_point, meta={
            "source": path.name, "category": category(name),
            **({} if K is not None else {"why_no_K": NO_K})}, image_size=size)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None


class Hopkins(Recorded):
    """One motion group of a Hopkins 155 sequence: `sequence` (a folder name, e.g. 1R2RC),
    `body` (0-based group), `f` (assumed focal length px, or null: no K); `frames`,
    `complete`, `min_views` as for every recorded dataset (the tracks are complete).

    Not a dataclass: its `sequence` parameter would hide the `sequence(rng)` call."""

    def __init__(self, root: str, sequence: Any = "1R2RC", body: Any = 0, f: Any = None,
                 folder: str = FOLDER, frames: Any = None, complete: bool = False,
                 min_views: int = 2):
        super().__init__(root, folder, frames, complete, min_views)
        self.name, self.body, self.f = sequence, body, f

    def load(self, path: Path) -> Sequence:
        name = str(self.name)
        if _SUB.search(name):
            raise ConfigError(f"dataset hopkins: sequence={name!r} is one of Hopkins 155's "
                              "sub-sequences, which repeat groups of their parent: use "
                              f"sequence={_SUB.sub('', name)} with dataset.body")
        if "/" in name or name.startswith(".") or not (path / name).is_dir():
            raise ConfigError(f"dataset hopkins: unknown sequence {name!r}; valid: "
                              f"{', '.join(sequences(self.root))}")
        file = existing_file(path / name / f"{name}_truth.mat", "hopkins")
        seq = load_group(file, self.body, self.f, name)
        seq.meta.update(sequence=name, body=int(self.body))
        return seq
