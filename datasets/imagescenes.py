"""Image sequences of the data root with their true cameras: tracks made from the images
(datasets/images.py) and scored against the cameras (docs/datasets.md).

Each scene's cameras are converted to COLMAP's pixels (the image's corner at (0, 0), the first
pixel's centre at (0.5, 0.5)) by adding `shift` to their image coordinates: 0.5 for the VGG
cameras, whose corner files put the first pixel's centre at (0, 0) (datasets/vgg.py). Every
track is triangulated with the true cameras (datasets.vgg.triangulate); its RMS reprojection
distance over its views is the track's residual, the check of the tracks on real data
(meta["track_quality"]). Where the cameras are Euclidean (K, R, t: Model House, Merton
College I, the Middlebury rings), the truth is R, t, the triangulated points and their true
images, and the sequence gets K; the VGG dinosaur's 36 cameras are projective (they
reproject well, but the K and R they decompose into are no real camera), so it gets the
image truth only.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from bench.types import ConfigError, InputError, Sequence, Truth, perspective_projection
from datasets.fetch import data_root
from datasets.images import FRAME_SUFFIXES, Options, Tracking, frame_names, make_tracks
from datasets.matfile import load_mat, matrix
from datasets.matrix import read_rows
from datasets.tracks import project
from datasets.vgg import metric_cameras, read_camera, triangulate


def vgg_cameras(pattern: str, first: int) -> Callable[[Path, list[str]], np.ndarray]:
    """Cameras from one file per view, `pattern` formatted with the view number from
    `first`, in frame order."""
    def read(root: Path, names: list[str]) -> np.ndarray:
        return np.stack([read_camera(root / pattern.format(k + first)) for k in range(len(names))])
    return read


def middlebury_cameras(par: str) -> Callable[[Path, list[str]], np.ndarray]:
    """Cameras K [R | t] from a Middlebury `*_par.txt` file (a count, then per image its name
    and the 21 numbers of K, R, t), matched to the frames by image name."""
    def read(root: Path, names: list[str]) -> np.ndarray:
        path = root / par
        cameras = {}
        for line, fields in read_rows(path)[1:]:
            if len(fields) != 22:
                raise InputError(f"{path}:{line}: expected an image name and 21 numbers "
                                 f"(K, R, t), found {len(fields)} fields")
            try:
                k, r, t = np.split(np.array(fields[1:], dtype=np.float64), [9, 18])
            except ValueError:
                raise InputError(f"{path}:{line}: K, R and t must be numbers") from None
            cameras[fields[0]] = k.reshape(3, 3) @ np.c_[r.reshape(3, 3), t]
        absent = [n for n in names if n not in cameras]
        if absent:
            raise InputError(f"{path}: no camera for the frame {absent[0]}")
        return np.stack([cameras[n] for n in names])
    return read


def mat_cameras(file: str) -> Callable[[Path, list[str]], np.ndarray]:
    """Cameras from the cell array `P` of a MATLAB file, in frame order."""
    def read(root: Path, names: list[str]) -> np.ndarray:
        path = root / file
        P = load_mat(path, ("P",))["P"].ravel()
        if len(P) != len(names):
            raise InputError(f"{path}: {len(P)} cameras for the {len(names)} frames")
        return np.stack([matrix(path, f"P{{{k + 1}}}", p, (3, 4)) for k, p in enumerate(P)])
    return read


@dataclass(frozen=True)
class Scene:
    """Where a scene's frames are (under the data root), its fetch name, its cameras'
    reader (from the data root and the names of all its frames, their cameras in that
    order), their pixel shift to COLMAP's, whether they are Euclidean, and the frames used
    by default (None: all)."""

    images: str
    fetch: str
    cameras: Callable[[Path, list[str]], np.ndarray]
    shift: float
    euclidean: bool = True
    frames: str | None = None


SCENES = {
    "house_images": Scene("model-house/images", "house",
                          vgg_cameras("model-house/house.{:03d}.P", 0), 0.5),
    "merton_images": Scene("merton-college-1/images", "merton",
                           vgg_cameras("merton-college-1/2D/{:03d}.P", 1), 0.5),
    # the longest run of evenly spaced views (19, 7.7 degrees apart); between other files
    # the ring has gaps of up to 107 degrees, which sequential matching does not bridge
    "temple_images": Scene("middlebury-temple-ring", "temple_ring",
                           middlebury_cameras("middlebury-temple-ring/templeR_par.txt"), 0.5,
                           frames="12-30"),
    # the views where the untextured dinosaur gives SIFT enough to link (see docs/datasets.md)
    "dinoring_images": Scene("middlebury-dino-ring", "dino_ring",
                             middlebury_cameras("middlebury-dino-ring/dinoR_par.txt"), 0.5,
                             frames="18-40"),
    "rotdino_images": Scene("rotdino/images", "dino", mat_cameras("rotdino/dino_Ps.mat"), 0.5,
                            euclidean=False),
}


#: The steps of making tracks that made.json times (datasets/images.py).
STEPS = ("extract", "match", "tracks")


def track_quality(cameras: np.ndarray, tracks: np.ndarray) -> tuple[np.ndarray, dict]:
    """Points (N, 3) triangulated with the true cameras (M, 3, 4) and the quality of the
    tracks (M, N, 2) against them: residual median and share within 1 px (RMS over a
    track's views), the number of tracks and their lengths in frames."""
    points, residual = triangulate(cameras, tracks)
    views = (~np.isnan(tracks[..., 0])).sum(axis=0)
    return points, {"tracks": int(tracks.shape[1]), "median_px": float(np.median(residual)),
                    "within_1px": float((residual <= 1.0).mean()),
                    "views_median": float(np.median(views)), "views_mean": float(views.mean()),
                    "views_max": int(views.max())}


def unchecked_quality(seq: Sequence, cameras: np.ndarray, min_views: int, seed: int) -> dict:
    """track_quality of the tracks linked from the same verified matches without the
    multi-view check (those seen in >= min_views frames), for comparison."""
    from datasets import colmapdb
    from datasets.tracks import link

    keypoints, matches, _ = colmapdb.read(Path(seq.meta["colmap_database"]),
                                          seq.meta["frame_names"], seed)
    tracks = link(keypoints, matches)
    return track_quality(cameras, tracks[:, (~np.isnan(tracks[..., 0])).sum(axis=0)
                                         >= min_views])[1]


def quality_table(sequences: list[Sequence]) -> list[str]:
    """The markdown table of the scenes' track quality (their meta["track_quality"])."""
    rows = ["| dataset | frames | tracks | views (median, mean, max) | median px | within 1 px "
            "| without the check: tracks, within 1 px | seconds: wall, CPU |",
            "|---|---|---|---|---|---|---|---|"]
    for seq in sequences:
        q, u = seq.meta["track_quality"], seq.meta["unchecked_quality"]
        rows.append(f"| `{seq.name}` | {seq.frames} | {q['tracks']} | {q['views_median']:g}, "
                    f"{q['views_mean']:.1f}, {q['views_max']} | {q['median_px']:.3f} | "
                    f"{100 * q['within_1px']:.1f}% | {u['tracks']}, {100 * u['within_1px']:.1f}% "
                    f"| {q['seconds']:.1f}, {q['cpu_seconds']:.1f} |")
    return rows


@dataclass(kw_only=True)
class SceneImages(Tracking):
    """A scene of SCENES: its tracks made from its images, with its true cameras as truth.
    frames: "default" (the scene's own choice, Scene.frames), null (all) or as Options."""

    root: str
    scene: str
    frames: Any = "default"

    def options(self) -> Options:
        options = super().options()
        if options.frames == "default":
            options.frames = SCENES[self.scene].frames
        return options

    def sequence(self, rng: np.random.Generator | None = None) -> Sequence:
        if self.scene not in SCENES:
            raise ConfigError(f"scene={self.scene!r}; valid: {', '.join(SCENES)}")
        scene = SCENES[self.scene]
        base = data_root(self.root)
        folder = base / scene.images
        if not folder.is_dir() or not any(p.suffix.lower() in FRAME_SUFFIXES
                                          for p in folder.iterdir()):
            raise ConfigError(f"dataset {self.scene}: images not found at {folder}; fetch them "
                              f"with `python -m datasets fetch {scene.fetch} --images`, or point "
                              "to a copy with data_root=PATH or the BENCH_DATA_ROOT environment "
                              "variable")
        start = time.perf_counter()
        seq = make_tracks(folder, self.options(), self.cache, self.progress)
        shift = np.array([[1.0, 0.0, scene.shift], [0.0, 1.0, scene.shift], [0.0, 0.0, 1.0]])
        every = frame_names(folder)  # the cameras are those of all the frames, in this order
        P = shift @ scene.cameras(base, every)[[every.index(n) for n in seq.meta["frame_names"]]]
        points, quality = track_quality(P, seq.tracks)
        made = seq.meta["made"]
        quality.update(seconds=sum(made[f"seconds_{k}"] for k in STEPS),
                       cpu_seconds=sum(made[f"cpu_{k}"] for k in STEPS),
                       seconds_this_run=time.perf_counter() - start)
        meta = dict(seq.meta, track_quality=quality, scene=self.scene, unchecked_quality=(
            unchecked_quality(seq, P, self.min_views, self.seed)))
        if not scene.euclidean:
            images = np.stack([project(p, points) for p in P])
            return Sequence(self.scene, seq.tracks, principal_point=seq.principal_point,
                            truth=Truth(images=images), meta=meta, image_size=seq.image_size)
        K, R, t, points, reflected = metric_cameras(
            P, points, seq.observed(), [f"{scene.images}: frame {n}" for n in
                                        seq.meta["frame_names"]], folder)
        meta["world_reflected"] = reflected
        return Sequence(self.scene, seq.tracks, K, truth=Truth(
            points, R, t, perspective_projection(points, R, t, K)), meta=meta,
            image_size=seq.image_size)
