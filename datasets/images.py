"""Point tracks made from a folder of images or a video, cached (docs/datasets.md).

The frames of a folder are its image files (FRAME_SUFFIXES) in natural name order (frame2
before frame10); other files beside them (a README, the cameras) are ignored. A video
(VIDEO_SUFFIXES, datasets/video.py) gives every `step`-th frame, at most `max_frames`.
pycolmap extracts SIFT on the CPU into a COLMAP database, one image at a time (a progress
bar), matches each frame with the `overlap` next ones (`matching: sequential`) or every pair
(`exhaustive`), and verifies every pair's matches geometrically. datasets/tracks.py links the
verified matches into tracks and keeps the observations one projective reconstruction
explains within `max_px`, and the tracks seen in at least `min_views` frames. `frames`
chooses frames of a folder by number in that order (a list, a range "start-stop" with both
ends included, or null for all).

Pixels: COLMAP's, kept as they are: the image's top-left corner is (0, 0), so the centre of
the first pixel is (0.5, 0.5), x to the right, y down. The principal point is taken as the
image centre (width / 2, height / 2).

Cache: one folder per digest of the frames' bytes (or the video's) and the options that
shape the matching (DATABASE_OPTIONS), under `cache` (else BENCH_TRACKS_CACHE, else the
per-user cache folder affine-bench-tracks), holding `database.db` (the COLMAP database:
keypoints, matches, verified two-view geometries), `matched.json` (frame names, image size,
times) and, for a video, `frames/`; it is built in a temporary folder beside it and renamed
into place when complete. In it, per digest of all the options, `tracks-DIGEST.npz` (the
sequence file, with the frame names and the image size) and `tracks-DIGEST.json` (counts and
time), each written to a temporary file and renamed, the .json last. A failure leaves
nothing half-written.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import tempfile
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import platformdirs

from bench.types import MIN_POINTS, ConfigError, InputError, Sequence
from datasets.fetch import CACHE_NAME
from datasets.seqfile import load_sequence, save_sequence, save_text

FRAME_SUFFIXES = (".pgm", ".ppm", ".pnm", ".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp")
VIDEO_SUFFIXES = (".mp4", ".m4v", ".mov", ".avi", ".mkv", ".webm", ".mpg", ".mpeg")
CACHE_ENV = "BENCH_TRACKS_CACHE"
#: Part of every digest: a change of what the cache holds changes it.
CACHE_VERSION = 2
MATCHING = ("sequential", "exhaustive")


@dataclass(kw_only=True)
class Options:
    """How tracks are made; all of it enters the cache digest."""

    matching: str = "sequential"
    overlap: int = 3
    min_views: int = 3
    max_px: float = 1.0
    max_features: int = 8192
    step: int = 1
    max_frames: int | None = None
    seed: int = 0
    frames: Any = None

    def check(self) -> None:
        def count(key: str, low: int, value) -> None:
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise ConfigError(f"{key}={value!r}; expected an integer >= {low}")

        if self.matching not in MATCHING:
            raise ConfigError(f"matching={self.matching!r}; valid: {', '.join(MATCHING)}")
        for key, low in (("overlap", 1), ("min_views", 2), ("max_features", 100), ("step", 1),
                         ("seed", 0)):
            count(key, low, getattr(self, key))
        if self.max_frames is not None:
            count("max_frames", 2, self.max_frames)
        if isinstance(self.max_px, bool) or not isinstance(self.max_px, (int, float)) or not (
                0 < self.max_px < np.inf):
            raise ConfigError(f"max_px={self.max_px!r}; expected a distance in pixels (> 0)")


def _natural(name: str) -> list:
    return [int(p) if p.isdigit() else p.lower() for p in re.split(r"(\d+)", name)]


def frame_names(folder: str | os.PathLike) -> list[str]:
    """The image files of `folder`, in natural name order; InputError when there are none."""
    folder = Path(folder)
    names = sorted((p.name for p in folder.iterdir()
                    if p.is_file() and p.suffix.lower() in FRAME_SUFFIXES), key=_natural)
    if not names:
        raise InputError(f"{folder}: no image files (valid: {', '.join(FRAME_SUFFIXES)}); give "
                         "a folder of frames or a video file")
    return names


def image_size(folder: Path, names: list[str]) -> tuple[int, int]:
    """(width, height) shared by the frames, each decoded in full; InputError naming the
    first that does not decode or differs in size."""
    from PIL import Image

    size = None
    for name in names:
        try:
            with Image.open(folder / name) as im:
                im.load()
                found = im.size
        except Exception as exc:  # noqa: BLE001 - any decoder failure means a bad file
            raise InputError(f"{folder / name}: not a readable image ({type(exc).__name__}: "
                             f"{' '.join(str(exc).split())}); remove it or replace it") from None
        if size is None:
            size = found
        elif found != size:
            raise InputError(f"{folder / name}: {found[0]} x {found[1]} pixels, but "
                             f"{folder / names[0]} is {size[0]} x {size[1]}; every frame must "
                             "have the same size")
    return size


def cache_root(cache: str | os.PathLike | None = None) -> Path:
    """`cache`, else BENCH_TRACKS_CACHE, else the per-user cache folder (platformdirs)."""
    chosen = cache or os.environ.get(CACHE_ENV) or platformdirs.user_cache_dir(
        CACHE_NAME + "-tracks")
    return Path(os.path.expanduser(str(chosen)))


#: The options that shape the COLMAP database (the rest shape only the tracks).
DATABASE_OPTIONS = ("matching", "overlap", "max_features", "step", "max_frames", "seed",
                    "frames")


def _digest(options: dict, parts=()) -> str:
    h = hashlib.sha256(json.dumps({"version": CACHE_VERSION, **options}, sort_keys=True).encode())
    for name, path in parts:
        h.update(name.encode() + b"\0")
        with open(path, "rb") as fh:
            for chunk in iter(lambda: fh.read(2**20), b""):
                h.update(chunk)
    return h.hexdigest()[:32]


def make_tracks(source: str | os.PathLike, options: Options | None = None,
                cache: str | os.PathLike | None = None, progress: bool | None = None
                ) -> Sequence:
    """The sequence of tracks of a folder of frames or a video file, from the cache when it
    was made before from the same bytes with the same options (meta: see `_sequence`)."""
    options = options or Options()
    options.check()
    source = Path(os.path.expanduser(str(source))).resolve()
    chosen = asdict(options)
    if source.is_dir():
        names = frame_names(source)
        if options.frames is not None:
            from datasets.recorded import frame_indices  # with scipy: only when asked

            chosen["frames"] = frame_indices(options.frames, len(names), source.name).tolist()
            names = [names[i] for i in chosen["frames"]]
        parts = [(n, source / n) for n in names]
    elif options.frames is not None:
        raise ConfigError(f"frames={options.frames!r} chooses frames of a folder; for a video "
                          "use step and max_frames")
    elif source.is_file() and source.suffix.lower() in VIDEO_SUFFIXES:
        parts = [("video", source)]
    elif source.is_file():
        raise InputError(f"{source}: not a folder of frames or a video (valid video suffixes: "
                         f"{', '.join(VIDEO_SUFFIXES)})")
    else:
        raise InputError(f"{source}: no such folder or file; give a folder of frames or a "
                         "video file")
    entry = cache_root(cache) / _digest({k: chosen[k] for k in DATABASE_OPTIONS}, parts)
    if not (entry / "matched.json").is_file():
        _atomic_folder(entry, lambda work: _match(source, parts, options, work, progress))
    stem = "tracks-" + _digest(chosen)
    if not (entry / f"{stem}.json").is_file():
        _link(source, entry, stem, options)
    return _sequence(source, entry, stem)


def _clocks() -> tuple[float, float]:
    """Wall and CPU seconds (the CPU of all this process's threads, pycolmap's included)."""
    return time.perf_counter(), time.process_time()


def _atomic_folder(entry: Path, fill) -> None:
    """Call fill(folder) on a temporary folder beside `entry`, then rename it to `entry`;
    on any failure, remove it."""
    entry.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(dir=entry.parent, prefix=f".{entry.name}.", suffix=".tmp"))
    try:
        fill(work)
        try:
            os.rename(work, entry)
        except OSError:  # made meanwhile by another process: theirs is the same
            if not (entry / "matched.json").is_file():
                raise
            shutil.rmtree(work)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise


def _match(source: Path, parts: list, options: Options, work: Path, progress: bool | None
           ) -> None:
    """The frames (a video's into work/frames), their COLMAP database (work/database.db:
    keypoints, matches, verified two-view geometries) and matched.json (names, size, times)."""
    from datasets import colmapdb, video

    if source.is_dir():
        image_dir, names = source, [name for name, _ in parts]
    else:
        image_dir = work / "frames"
        names = video.extract_frames(source, image_dir, options.step, options.max_frames,
                                     progress)
    width, height = image_size(image_dir, names)
    start = _clocks()
    database = work / "database.db"
    colmapdb.extract(database, image_dir, names, options.max_features, progress)
    extracted = _clocks()
    colmapdb.match(database, names, options.matching, options.overlap, options.seed, progress)
    matched = _clocks()
    made = {"frame_names": names, "image_size": [width, height],
            "image_dir": None if image_dir == source else "frames",
            "seconds_extract": extracted[0] - start[0], "cpu_extract": extracted[1] - start[1],
            "seconds_match": matched[0] - extracted[0], "cpu_match": matched[1] - extracted[1]}
    (work / "matched.json").write_text(json.dumps(made, indent=1))


def _link(source: Path, entry: Path, stem: str, options: Options) -> None:
    """The tracks of the database of `entry` (datasets/tracks.py) into stem.npz, with their
    counts and time in stem.json (written last: its presence marks a complete result)."""
    from datasets import colmapdb
    from datasets.tracks import consistent, link

    made = json.loads((entry / "matched.json").read_text())
    names = made["frame_names"]
    start = _clocks()
    keypoints, matches, fundamentals = colmapdb.read(entry / "database.db", names, options.seed)
    if not matches:
        raise InputError(f"{source}: no pair of its {len(names)} frames has geometrically "
                         "verified matches; the frames must show the same scene with overlap "
                         f"(matching={options.matching}, overlap={options.overlap})")
    tracks = link(keypoints, matches)
    try:
        ok = consistent(tracks, fundamentals, options.max_px, options.min_views, options.seed)
    except InputError as exc:
        raise InputError(f"{source}: {exc}") from None
    keep = ok.sum(axis=0) >= options.min_views
    if keep.sum() < MIN_POINTS:
        raise InputError(f"{source}: {int(keep.sum())} tracks are seen in >= "
                         f"min_views={options.min_views} frames and fit the geometry within "
                         f"max_px={options.max_px}; at least {MIN_POINTS} are needed (frames "
                         "with more overlap, or a lower min_views)")
    empty = np.flatnonzero(~ok[:, keep].any(axis=1))
    if len(empty):
        raise InputError(f"{source}: frame {names[empty[0]]} keeps no track that fits the "
                         f"others ({len(empty)} such frames); remove it or add frames between")
    width, height = made["image_size"]
    seq = Sequence(source.stem if source.is_file() else source.name,
                   np.where(ok[..., None], tracks, np.nan)[:, keep],
                   principal_point=np.array([width / 2, height / 2]),
                   meta={"frame_names": names}, image_size=(width, height))
    save_sequence(seq, entry / f"{stem}.npz")
    end = _clocks()
    counts = {"keypoints": int(sum(len(k) for k in keypoints)), "verified_pairs": len(matches),
              "linked_tracks": int(tracks.shape[1]), "tracks": int(keep.sum()),
              "seconds_tracks": end[0] - start[0], "cpu_tracks": end[1] - start[1]}
    save_text(entry / f"{stem}.json", json.dumps(counts, indent=1))


def _sequence(source: Path, entry: Path, stem: str) -> Sequence:
    """The cached sequence (its `image_size` set) with its meta: `image_dir` (the frames as
    used: the folder, or for a video the cached frames), `frame_names`, `image_size`
    [width, height],
    `colmap_database`, `cache` (the entry) and `made` (counts and times)."""
    seq = load_sequence(entry / f"{stem}.npz")
    made = json.loads((entry / "matched.json").read_text())
    made.update(json.loads((entry / f"{stem}.json").read_text()))
    image_dir = made.pop("image_dir")
    for key in ("frame_names", "image_size"):
        made.pop(key)
    seq.meta.update(source=str(source), cache=str(entry), made=made,
                    image_size=[int(v) for v in seq.image_size],
                    colmap_database=str(entry / "database.db"),
                    image_dir=str(source if image_dir is None else entry / image_dir))
    return seq


@dataclass(kw_only=True)
class Tracking(Options):
    """A dataset's config keys: those of `Options`, `cache` (see cache_root) and
    `progress`."""

    cache: str | None = None
    progress: bool | None = None
    stochastic: ClassVar[bool] = False

    def options(self) -> Options:
        return Options(**{f.name: getattr(self, f.name) for f in fields(Options)})


@dataclass(kw_only=True)
class ImageFolder(Tracking):
    """A folder of frames or a video as a dataset (`dataset=images dataset.path=PATH`): the
    tracks are made once (cached); every trial gives the same sequence."""

    path: str

    def sequence(self, rng: np.random.Generator | None = None) -> Sequence:
        if not isinstance(self.path, (str, os.PathLike)):
            raise ConfigError(f"images: `path` must be a folder of frames or a video file, got "
                              f"{self.path!r}")
        return make_tracks(self.path, self.options(), self.cache, self.progress)
