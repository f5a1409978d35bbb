"""Recorded sequences read from the data root: Model House, Merton College I, the dinosaur.

The data stay outside the repository, in `<root>/<folder>` (config: `root: ${data_root}`,
set by `data_root=PATH` or BENCH_DATA_ROOT, else the cache that datasets/fetch.py fills; the
loaders never download). Every dataset chooses frames (`frames`: a list of
0-based frame numbers, a range "start-stop" with both ends included, or null for all) and
tracks: with `complete: true` only those seen in every chosen frame, otherwise those seen
in at least `min_views` of them (others carry too little to reconstruct).

- `House`: Oxford VGG Model House, 10 frames, 672 tracks, 42% observed; default frames
  0-4 complete (182 tracks); K, R, t and the points as truth (vgg.py).
- `Merton`: Oxford VGG Merton College I, 3 frames, 717 tracks (241 seen in all three).
- `Dino`: the Buchanan-Fitzgibbon rotating-dinosaur measurement matrix, 36 frames, 319
  tracks, 23% observed, with the 36 VGG Dinosaur cameras (dino_Ps.mat; frame k is P{k+1}):
  each track is triangulated with them (vgg.triangulate) and K, R, t come from the same
  decomposition as Model House's (vgg.metric_cameras). The truth keeps the tracks whose
  triangulated point reprojects within `max_truth_px` (RMS over its views); the others,
  mismatched tracks, leave the sequence (meta["dropped_tracks"]).
"""
from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from bench.types import MIN_FRAMES, MIN_POINTS, ConfigError, InputError, Sequence, Truth
from datasets.fetch import data_root
from datasets.matfile import load_mat, matrix
from datasets.matrix import load_measurement_matrix
from datasets.vgg import HOUSE, MERTON, load_vgg, metric_cameras, triangulate

_RANGE = re.compile(r"^\s*(\d+)\s*-\s*(\d+)\s*$")


def _not_found(dataset: str, where: str) -> ConfigError:
    return ConfigError(f"dataset {dataset}: recorded data not found at {where}; fetch it with "
                       f"`python -m datasets fetch {dataset}`, or point to a copy with "
                       "data_root=PATH or the BENCH_DATA_ROOT environment variable")


def data_folder(root: str | os.PathLike | None, folder: str, dataset: str) -> Path:
    """The resolved `<root>/<folder>` (root None or "": BENCH_DATA_ROOT, else the fetch
    cache), or ConfigError saying where it looked and how to fix it."""
    path = data_root(root).joinpath(folder).resolve()
    if not path.is_dir():
        raise _not_found(dataset, str(path))
    return path


def existing_file(file: Path, dataset: str) -> Path:
    """`file` (inside a folder found by data_folder), or ConfigError as data_folder's."""
    if not file.is_file():
        raise _not_found(dataset, str(file))
    return file


def data_file(root: str | os.PathLike | None, path: str, dataset: str) -> Path:
    """The resolved `<root>/<path>` of one file, or ConfigError as data_folder's."""
    folder, _, name = str(path).rpartition("/")
    return existing_file(data_folder(root, folder, dataset) / name, dataset)


def image_size(dataset: str, value: Any) -> tuple[float, float]:
    """(width, height) px from a config's `image_size` [width, height], or ConfigError."""
    try:
        w, h = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(f"dataset {dataset}: image_size={value!r}; expected [width, "
                          "height] in pixels") from None
    if not (w > 0 and h > 0 and math.isfinite(w) and math.isfinite(h)):
        raise ConfigError(f"dataset {dataset}: image_size={value!r}; expected positive "
                          "[width, height] in pixels")
    return w, h


def frame_indices(frames: Any, total: int, dataset: str) -> np.ndarray:
    """Sorted 0-based frame numbers from a list, a "start-stop" range or None (all)."""
    if frames is None:
        chosen = list(range(total))
    elif isinstance(frames, str):
        match = _RANGE.match(frames)
        if not match:
            raise ConfigError(f"dataset {dataset}: frames={frames!r}; expected a list of frame "
                              "numbers or a range 'start-stop' such as '0-4'")
        chosen = list(range(int(match[1]), int(match[2]) + 1))
    else:
        try:
            chosen = list(frames)
        except TypeError:
            chosen = [frames]
        if not all(isinstance(f, (int, np.integer)) and not isinstance(f, bool) for f in chosen):
            raise ConfigError(f"dataset {dataset}: frames={chosen!r}; expected integer frame "
                              "numbers")
    bad = [int(f) for f in chosen if not 0 <= f < total]
    if bad or len(set(chosen)) != len(chosen) or len(chosen) < MIN_FRAMES:
        raise ConfigError(f"dataset {dataset}: frames {frames!r}; expected at least {MIN_FRAMES} "
                          f"distinct frames numbered 0..{total - 1}")
    return np.array(sorted(int(f) for f in chosen))


@dataclass
class Recorded:
    """Base of the recorded datasets: choose frames and tracks of the whole sequence."""

    root: str
    folder: str = ""
    frames: Any = None
    complete: bool = False
    min_views: int = 2

    stochastic: ClassVar[bool] = False
    #: The dataset's config name (and `python -m datasets fetch` name) when it is not the
    #: class name in lower case.
    label: ClassVar[str] = ""

    def load(self, path: Path) -> Sequence:  # pragma: no cover
        raise NotImplementedError

    def sequence(self, rng: np.random.Generator | None = None) -> Sequence:
        """The chosen frames and tracks (the same every call: `rng` is not used)."""
        name = self.label or type(self).__name__.lower()
        whole = self.load(data_folder(self.root, self.folder, name))
        frames = frame_indices(self.frames, whole.frames, name)
        if not isinstance(self.complete, bool):
            raise ConfigError(f"dataset {name}: complete={self.complete!r}; expected true or false")
        need = len(frames) if self.complete else self.min_views
        if not isinstance(need, (int, np.integer)) or isinstance(need, bool) or not (
                1 <= need <= len(frames)):
            raise ConfigError(f"dataset {name}: min_views={self.min_views!r}; expected an integer "
                              f"in 1..{len(frames)} (the number of chosen frames)")
        views = whole.observed()[frames].sum(axis=0)
        keep = np.flatnonzero(views >= need)
        if len(keep) < MIN_POINTS:
            raise ConfigError(f"dataset {name}: frames {frames.tolist()} keep {len(keep)} tracks "
                              f"seen in >= {need} of them; at least {MIN_POINTS} are needed "
                              "(choose other frames, or complete=false)")
        seq = whole.subset(points=keep, frames=frames, name=name)
        seq.meta.update(frames=frames.tolist(), points_total=whole.points)
        return seq


@dataclass
class House(Recorded):
    """Oxford VGG Model House: 10 frames; default frames 0-4, complete tracks (182);
    `image_size` [width, height] px: its images' (house.00N.pgm)."""

    folder: str = "model-house"
    frames: Any = "0-4"
    complete: bool = True
    image_size: Any = (768, 576)

    def load(self, path: Path) -> Sequence:
        return load_vgg(path, HOUSE, "house", image_size("house", self.image_size))


@dataclass
class Merton(Recorded):
    """Oxford VGG Merton College I: 3 frames, 717 tracks; `image_size` [width, height] px:
    its images' (00N.jpg)."""

    folder: str = "merton-college-1"
    image_size: Any = (1024, 768)

    def load(self, path: Path) -> Sequence:
        return load_vgg(path, MERTON, "merton", image_size("merton", self.image_size))


@dataclass
class Dino(Recorded):
    """Buchanan-Fitzgibbon rotating dinosaur: 36 frames x 319 tracks; with `cameras` (a .mat
    file of the 36 cameras, or null: no camera, no truth) K, R, t and triangulated points,
    keeping the tracks that reproject within `max_truth_px` (null: all); `image_size`
    [width, height] px: its images' (images/viff.0NN.ppm)."""

    folder: str = "rotdino"
    file: str = "rotdino.M_inliers.txt"
    missing: float = 0.0
    cameras: str | None = "dino_Ps.mat"
    max_truth_px: float | None = 2.0
    image_size: Any = (720, 576)

    def load(self, path: Path) -> Sequence:
        size = image_size("dino", self.image_size)
        if isinstance(self.missing, bool) or not isinstance(self.missing, (int, float)):
            raise ConfigError(f"dataset dino: missing={self.missing!r}; expected the number that "
                              "marks a missing entry (e.g. 0.0, or .nan)")
        limit = self.max_truth_px
        if limit is not None and (isinstance(limit, bool) or not isinstance(limit, (int, float))
                                  or not limit > 0):
            raise ConfigError(f"dataset dino: max_truth_px={limit!r}; expected a distance in "
                              "pixels (> 0), or null to keep every track")
        tracks = load_measurement_matrix(path / self.file, float(self.missing))
        try:
            seq = Sequence("dino", tracks, meta={"source": path.name}, image_size=size)
        except InputError as exc:
            raise InputError(f"{path / self.file}: {exc}") from None
        if self.cameras is None:
            return seq
        file = existing_file(path / self.cameras, "dino")
        P = load_mat(file, ("P",))["P"].ravel()
        if len(P) != seq.frames:
            raise InputError(f"{file}: {len(P)} cameras for the {seq.frames} frames of "
                             f"{path / self.file}")
        P = np.stack([matrix(file, f"P{{{k + 1}}}", p, (3, 4)) for k, p in enumerate(P)])
        try:
            points, err = triangulate(P, tracks)
        except InputError as exc:
            raise InputError(f"{path / self.file}: {exc}") from None
        keep = np.flatnonzero(err <= (np.inf if limit is None else limit))
        seq = seq.subset(points=keep)
        K, R, t, points, reflected = metric_cameras(
            P, points[keep], seq.observed(), [f"{file}: P{{{k + 1}}}" for k in range(len(P))],
            file)
        dropped = np.setdiff1d(np.arange(len(err)), keep)
        return Sequence("dino", seq.tracks, K, truth=Truth(points, R, t), meta={
            "source": path.name, "world_reflected": reflected,
            "dropped_tracks": dropped.tolist(), "truth_px_median": float(np.median(err[keep]))},
            image_size=size)
