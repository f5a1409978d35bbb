"""The shared types of the harness: sequences, reconstructions, the method contract, errors.

This module imports nothing else of the project, so that `methods` and `datasets`
can depend on it without depending on the harness.

Conventions (used everywhere):
- tracks: (M, N, 2) float64 pixels, NaN where point n is not seen in frame m;
- poses are camera-from-world: x_cam = R @ X + t, R (M, 3, 3) proper rotations, t (M, 3);
- K: (3, 3) shared intrinsics or (M, 3, 3) per frame.
"""
from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import numpy as np

log = logging.getLogger(__name__)

SCHEMA_VERSION = 5

#: The columns that other tools rely on, in this order (docs/results.md).
RESULT_COLUMNS = (
    "method", "dataset", "trial", "seed", "status", "error",
    "shape_rms", "shape_rms_mirror", "mirror_ok", "rot_err_deg",
    "fit_px", "reproj_px", "truth_px", "truth_px_outside", "outside_entries", "iterations",
    "converged", "seconds", "frames", "points", "coverage", "frame_coverage", "completeness",
    "auc",
)

#: Method needs of the camera, weakest first.
CameraNeed = Literal["none", "principal_point", "intrinsics"]

MIN_FRAMES = 3
MIN_POINTS = 4


# --------------------------------------------------------------------------- errors
class HarnessError(Exception):
    """Root of the harness's own exceptions."""

    exit_code = 1


class InputError(HarnessError):
    """Bad input: a malformed file, NaN/inf, wrong shapes, too few frames or points."""

    exit_code = 2


class ConfigError(HarnessError):
    """A bad configuration: unknown name, wrong type, out-of-range parameter."""

    exit_code = 2


class DegenerateError(InputError):
    """The data cannot determine the answer (planar or rank-deficient configuration)."""


# --------------------------------------------------------------------------- checks
def check_array(name: str, a: Any, shape: tuple, *, finite: bool = True,
                allow_nan: bool = False) -> np.ndarray:
    """Return `a` as float64 with `shape` (None = any size), or raise InputError.

    The message names the array, the expected and the found shape, e.g.
    ``tracks: expected shape (M, N, 2), found (11, 50)``.
    """
    if type(a) is np.ndarray and a.dtype == np.float64:
        arr = a  # nothing to convert (the usual case)
    else:
        try:
            if np.iscomplexobj(a):  # a cast to float64 would drop the imaginary part silently
                raise InputError(f"{name}: expected real numbers, found a complex array")
            arr = np.asarray(a, dtype=np.float64)
        except (TypeError, ValueError, OverflowError) as exc:
            raise InputError(f"{name}: expected a numeric array, found {type(a).__name__} "
                             f"({exc})") from None
    if arr.shape != shape and (arr.ndim != len(shape) or any(
            s is not None and s != d for s, d in zip(shape, arr.shape))):
        expected = "(" + ", ".join("?" if s is None else str(s) for s in shape) + ")"
        raise InputError(f"{name}: expected shape {expected}, found {tuple(arr.shape)}")
    if finite and not np.isfinite(arr).all():  # one pass when all is finite (the usual case)
        bad = np.isinf(arr) if allow_nan else ~np.isfinite(arr)
        if bad.any():
            what = "inf" if allow_nan or np.isinf(arr).any() else "NaN"
            idx = tuple(int(i) for i in np.argwhere(bad)[0])
            raise InputError(f"{name}: contains {what} at index {idx}; values must be finite")
    return arr


# --------------------------------------------------------------------------- geometry
def perspective_projection(points: np.ndarray, R: np.ndarray, t: np.ndarray,
                           K: np.ndarray) -> np.ndarray:
    """Pixels (M, N, 2) of points (N, 3) under x ~ K (R X + t), R (M, 3, 3), t (M, 3),
    K (M, 3, 3); NaN propagates (shared by the scoring and the methods)."""
    x = points @ (K @ R).transpose(0, 2, 1)
    x += (K @ t[..., None])[:, None, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        return x[..., :2] / x[..., 2:3]


def inside_image(pixels: np.ndarray, size: tuple[float, float] | None) -> np.ndarray:
    """Mask (...,) of the pixels (..., 2) inside the width x height image `size`, edges
    included (0 <= x <= width, 0 <= y <= height); all True when `size` is None (unknown)."""
    if size is None:
        return np.ones(pixels.shape[:-1], dtype=bool)
    x, y = pixels[..., 0], pixels[..., 1]
    return (x >= 0) & (x <= size[0]) & (y >= 0) & (y <= size[1])


# --------------------------------------------------------------------------- data
@dataclass
class Truth:
    """Ground truth: world points (N, 3) and, where known, poses R (M, 3, 3), t (M, 3);
    `images` (M, N, 2): the noise-free true images of every point in every frame, seen or
    not (for `truth_px`), where known."""

    points: np.ndarray | None = None
    R: np.ndarray | None = None
    t: np.ndarray | None = None
    images: np.ndarray | None = None


@dataclass
class Sequence:
    """Tracked feature points of one image sequence.

    tracks: (M, N, 2) pixels, NaN where unseen. K: (3, 3) or (M, 3, 3), or None;
    principal_point: (2,) when only that is known (derived from K when K is given);
    image_size: (width, height) px of the images, or None where the data does not say
    (then every true image counts as inside, see `inside_image`).
    """

    name: str
    tracks: np.ndarray
    K: np.ndarray | None = None
    principal_point: np.ndarray | None = None
    truth: Truth | None = None
    meta: dict = field(default_factory=dict)
    image_size: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        self.validate()

    @property
    def frames(self) -> int:
        return int(self.tracks.shape[0])

    @property
    def points(self) -> int:
        return int(self.tracks.shape[1])

    def validate(self) -> None:
        """Check shapes and values at the boundary; raise InputError naming the array."""
        self.tracks = check_array("tracks", self.tracks, (None, None, 2), allow_nan=True)
        M, N, _ = self.tracks.shape
        if M < MIN_FRAMES or N < MIN_POINTS:
            raise InputError(f"tracks: {M} frames x {N} points; at least {MIN_FRAMES} frames "
                             f"and {MIN_POINTS} points are needed")
        # A point is either seen (both coordinates) or not (both NaN).
        nan = np.isnan(self.tracks)
        if nan.any():
            half = nan[..., 0] != nan[..., 1]
            if half.any():
                m, n = (int(i) for i in np.argwhere(half)[0])
                raise InputError(f"tracks: frame {m} point {n} has one coordinate NaN and "
                                 "one not")
        if self.K is not None:
            try:
                ndim = np.asarray(self.K, dtype=np.float64).ndim
            except (TypeError, ValueError, OverflowError):
                ndim = 2  # check_array below says what is wrong
            K = self.K = check_array("K", self.K, (3, 3) if ndim == 2 else (M, 3, 3))
            focal = K.diagonal(0, -2, -1)[..., :2]
            if focal.min() <= 0 or np.abs(K[..., 2, :] - (0.0, 0.0, 1.0)).max() > 1e-12:
                raise InputError("K: expected upper-triangular intrinsics with positive focal "
                                 "lengths and last row (0, 0, 1)")
        if self.principal_point is not None:
            self.principal_point = check_array("principal_point", self.principal_point, (2,))
        if self.image_size is not None:
            size = check_array("image_size", self.image_size, (2,))
            if not (size > 0).all():
                raise InputError(f"image_size: expected (width, height) > 0 px, found "
                                 f"{tuple(size.tolist())}")
            self.image_size = (float(size[0]), float(size[1]))
        if self.truth is not None:
            tr = self.truth
            if tr.points is not None:
                tr.points = check_array("points3d", tr.points, (N, 3))
            if tr.R is not None:
                tr.R = check_array("R", tr.R, (M, 3, 3))
            if tr.t is not None:
                tr.t = check_array("t", tr.t, (M, 3))
            if tr.images is not None:
                tr.images = check_array("tracks_true", tr.images, (M, N, 2))
            if (tr.R is None) != (tr.t is None):
                raise InputError("R and t: give both camera-from-world poses or neither")
        if nan.any():
            self._check_observed(nan[..., 0])

    def _check_observed(self, unseen: np.ndarray) -> None:
        """Refuse a frame with no observed point (nothing to fit its camera to); drop, with
        a warning, the tracks never observed (no method can place them, and a points3d list
        longer than the tracked points is common). unseen: (M, N) mask."""
        empty = np.flatnonzero(unseen.all(axis=1))
        if empty.size:
            raise InputError(f"tracks: frame {int(empty[0])} has no observed point "
                             f"({empty.size} of {len(unseen)} frames are empty); every frame "
                             "needs at least one")
        never = unseen.all(axis=0)
        lost = np.flatnonzero(never)
        if lost.size == 0:
            return
        keep = np.flatnonzero(~never)
        log.warning("tracks: %d of %d points are never observed (first: point %d); they are "
                    "dropped and the others keep their order", lost.size, unseen.shape[1],
                    lost[0])
        if keep.size < MIN_POINTS:
            raise InputError(f"tracks: only {keep.size} of {unseen.shape[1]} points are ever "
                             f"observed; at least {MIN_POINTS} are needed")
        # subset makes a new Truth: the caller's may belong to other sequences too
        kept = self.subset(keep)
        self.tracks, self.truth = kept.tracks, kept.truth
        self.meta["unobserved_points"] = lost.tolist()

    def intrinsics(self) -> np.ndarray | None:
        """Per-frame intrinsics (M, 3, 3), or None when K is unknown."""
        if self.K is None:
            return None
        K = np.asarray(self.K, dtype=np.float64)
        return np.broadcast_to(K, (self.frames, 3, 3)) if K.ndim == 2 else K

    def principal_points(self) -> np.ndarray | None:
        """Per-frame principal points (M, 2), from K or from `principal_point`."""
        if self.K is not None:
            return self.intrinsics()[:, :2, 2].copy()
        if self.principal_point is not None:
            return np.broadcast_to(self.principal_point, (self.frames, 2)).copy()
        return None

    def observed(self) -> np.ndarray:
        """Mask (M, N): True where a point is seen."""
        return ~np.isnan(self.tracks[..., 0])

    def complete(self) -> bool:
        return bool(self.observed().all())

    def subset(self, points: np.ndarray | None = None, frames: np.ndarray | None = None,
               name: str | None = None) -> "Sequence":
        """A new sequence with the chosen point and frame indices (truth kept in step)."""
        p = slice(None) if points is None else np.asarray(points)
        f = slice(None) if frames is None else np.asarray(frames)
        K = self.K
        if K is not None and np.ndim(K) == 3:
            K = np.asarray(K)[f]
        truth = None
        if self.truth is not None:
            tr = self.truth
            truth = Truth(None if tr.points is None else tr.points[p],
                          None if tr.R is None else tr.R[f],
                          None if tr.t is None else tr.t[f],
                          None if tr.images is None else tr.images[f][:, p])
        return Sequence(name or self.name, self.tracks[f][:, p], K, self.principal_point,
                        truth, dict(self.meta), self.image_size)


@dataclass
class Reconstruction:
    """What a method returns.

    points: (N, 3), NaN rows for points the method did not reconstruct;
    R: (M, 3, 3) camera-from-world rotations, or None; NaN for frames it cannot determine;
    t: (M, 3), NaN for components it cannot determine (e.g. t_z of an affine camera);
    fitted: (M, N, 2) pixel positions predicted by the method's own camera model
        (for `fit_px`), or None; a perspective reconstruction leaves it None, its own
        model being the perspective camera of `reproj_px` (then fit_px = reproj_px);
    perspective: True when (R, t) with the sequence's K form a full perspective camera
        (then `reproj_px` is defined);
    info: diagnostics (iterations, converged, zeta, beta, eps, branch, ...); `seconds`,
        when given, is the record's time instead of the call's (an outside program's own
        wall time, without the harness writing its input and reading its output).
    """

    points: np.ndarray
    R: np.ndarray | None = None
    t: np.ndarray | None = None
    fitted: np.ndarray | None = None
    perspective: bool = False
    info: dict = field(default_factory=dict)

    def validate(self, frames: int, points: int) -> None:
        """Check the shapes against the sequence; raise InputError naming the array."""
        self.points = check_array("reconstruction points", self.points, (points, 3),
                                  allow_nan=True)
        if self.R is not None:
            self.R = check_array("reconstruction R", self.R, (frames, 3, 3), allow_nan=True)
        if self.t is not None:
            self.t = check_array("reconstruction t", self.t, (frames, 3), allow_nan=True)
        if self.fitted is not None:
            self.fitted = check_array("reconstruction fitted", self.fitted, (frames, points, 2),
                                      allow_nan=True)


# --------------------------------------------------------------------------- methods
class Method:
    """Base of all methods.

    A subclass's constructor only stores its parameters (no logic, no validation);
    the work happens in `reconstruct`. Class attributes declare its needs, which the
    runner checks before calling it:

    - `camera`: "none", "principal_point" or "intrinsics";
    - `accepts_missing`: whether `reconstruct` accepts NaN entries in `tracks`.

    Two more tell the conformance kit (bench/conformance.py) what to expect:
    - `exact_model`: the camera model ("orthographic", "weak", "para", "perspective")
      whose noise-free images the method must reconstruct exactly;
    - `expected_failures`: {check name: reason} for kit checks the method cannot pass;
    - `exact_params`: constructor parameters the kit's exactness check uses (e.g. a
      tighter iteration tolerance).

    `runs_program`: reconstruct runs an outside program and keeps the run's time limit
    itself (bench/command.py): the runner calls it as reconstruct(sequence, timeout=S) in
    its own process, not in a child process that it kills at the limit.
    """

    camera: ClassVar[CameraNeed] = "none"
    accepts_missing: ClassVar[bool] = False
    runs_program: ClassVar[bool] = False
    exact_model: ClassVar[str] = "perspective"
    expected_failures: ClassVar[dict] = {}
    exact_params: ClassVar[dict] = {}

    def reconstruct(self, sequence: Sequence) -> Reconstruction:  # pragma: no cover
        raise NotImplementedError

    def params(self) -> dict:
        """The constructor's parameters (dataclass fields or public attributes)."""
        if dataclasses.is_dataclass(self):
            return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        return {k: v for k, v in vars(self).items() if not k.startswith("_")}


def unmet_camera(method: Method, sequence: Sequence) -> str | None:
    """Why the sequence's camera cannot satisfy `method` (a skip reason), or None."""
    if method.camera == "intrinsics" and sequence.K is None:
        why = sequence.meta.get("why_no_K")  # e.g. the data's K is not a calibration
        return (f"{type(method).__name__} needs camera intrinsics K; the sequence has none"
                + (f" ({why})" if why else ""))
    if method.camera == "principal_point" and sequence.principal_points() is None:
        return (f"{type(method).__name__} needs a principal point; the sequence gives neither "
                "K nor a principal point")
    return None


def unmet_needs(method: Method, sequence: Sequence) -> str | None:
    """Why `method` cannot run on `sequence` as it is (a skip reason), or None when it can."""
    reason = unmet_camera(method, sequence)
    if reason is None and not method.accepts_missing and not sequence.complete():
        reason = (f"{type(method).__name__} needs complete tracks; the sequence has "
                  f"{int((~sequence.observed()).sum())} missing entries")
    return reason
