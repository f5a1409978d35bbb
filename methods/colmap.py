"""COLMAP, through pycolmap 4.x: the perspective maximum-likelihood reference.

Five modes, all but `images` without K with the intrinsics K held fixed:

- `mapper`: COLMAP's incremental mapper on the tracks alone (methods.colmap_db), then a
  bundle adjustment on the float64 tracks (the database stores float32 keypoints, which
  alone limit the result to ~1e-5 px) from the mapper's result and from its mirror
  reversal (below), keeping the lower cost: under near-affine viewing COLMAP's two-view
  initialisation lands in the reversed local minimum on about a third of the `approach`
  trials (shape error ~0.9 against the bound's 0.04, at a higher reprojection cost);
- `global`: the same with COLMAP's global mapper (GLOMAP) in place of the incremental one;
- `refine`: perspective bundle adjustment started from another method's result (`init`).
  This is the "iterative non-linear computation based on perspective projection" that
  Kanatani, Sugaya and Ackermann (2007, Sect. 7) recommend after affine factorization.
  An init that needs complete tracks gets them as a cell with `init_missing` (the cell's
  `missing` when run by the harness) would give them: affine completion or the block;
- `bound`: the same bundle adjustment started from the truth: the accuracy that a
  perspective maximum-likelihood estimate reaches on that very trial;
- `images`: the incremental mapper on the images themselves, for a sequence made from
  images (methods.colmap_images): the database of its SIFT keypoints and verified
  matches, COLMAP's points mapped back onto the tracks; without K it estimates the focal
  length.

The mappers keep out the tracks seen in two frames only (COLMAP's default) and those
seen under less than 1.5 degrees of triangulation angle: on the recorded scenes, most
of them (12% kept on Library). The coverage step, after the float64 adjustment, gives
COLMAP's own triangulator (pycolmap.triangulate_points) those tracks with the poses held,
two-view tracks allowed and `min_angle` (0.1 degrees) as its least angle, and adjusts every
point: with the poses held (`cover` triangulate, the default: the mapper's points and
poses stay what they were, each added point is its own maximum-likelihood triangulation),
or jointly with them (`cover` joint: the maximum-likelihood estimate on every track).
A point whose depth stays undetermined (behind a frame that sees it, or under `min_angle`)
is taken out; every track seen in two registered frames without a point is listed in
info `undetermined_points`, with the count `undetermined`.

Multi-start: the mapper runs from seeds seed, seed + 1, ..., seed + starts - 1 (one
database, verified once), each start with its coverage step; the start that registers the
most frames, then reconstructs the most points, then has the lowest final cost (RMS px;
costs within 1e-9 px count as equal, the first start wins) is kept (info: start, the index
of the winner; start_seeds; start_costs, None for a start that failed; start_errors).
On the VGG dinosaur, seed 0 ends in a local minimum at 0.90 px and seeds 1 to 3 in the
truth's basin at 0.344 px.

An affine seed is made a perspective start, from both mirror branches, by
methods.colmap_seed.

info also holds cost_before / cost_after (RMS reprojection px over observed coordinates,
of the last adjustment), iterations, converged, mapped_points / mapped_cost (the mapper's
own points and their cost), and unregistered_frames / untriangulated_points (indices, NaN rows
in the result), with partial=True and partial_reason when either is not empty.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

try:
    import pycolmap
except ImportError as exc:  # pragma: no cover - depends on the installation
    raise ImportError("methods.colmap needs pycolmap 4.x: pip install 'pycolmap>=4,<5'") from exc
if int(pycolmap.__version__.split(".")[0]) != 4:  # pragma: no cover
    raise ImportError(f"methods.colmap needs pycolmap 4.x; found {pycolmap.__version__}: "
                      "pip install 'pycolmap>=4,<5'")

from bench.types import (ConfigError, DegenerateError, InputError, Method, Reconstruction,
                         Sequence, check_array)
from methods import colmap_db, colmap_images
from methods.colmap_ba import (build_reconstruction, bundle_adjust, read_reconstruction,
                               undetermined)
from methods.colmap_seed import init_input, perspective_translations, reversals

log = logging.getLogger(__name__)

MODES = ("mapper", "global", "refine", "bound", "images")
COVERS = ("triangulate", "joint", "none")
INIT_MISSING = (None, "block", "complete", "skip")


def quiet() -> None:
    """COLMAP's log: warnings and errors (minloglevel 1), to stderr (glog writes no files).

    Set before every run: pycolmap.bundle_adjustment() resets these flags."""
    pycolmap.logging.minloglevel = 1
    pycolmap.logging.logtostderr = True


quiet()


def pinhole_view(sequence: Sequence) -> Sequence:
    """The sequence (tracks (M, N, 2), K (3, 3) or (M, 3, 3)) seen by zero-skew cameras
    with the same focal lengths whose principal points lie in COLMAP's image: u' = K0 K^-1 u,
    an exact affine change of image coordinates per frame that keeps the normalized
    coordinates (so the poses and points are those of the original). COLMAP's pinhole
    models have no skew, and its mapper reconstructed nothing (on the VGG dinosaur, whose K
    has y = -1071 px, and in tests/test_colmap.py) from a principal point outside the image
    it is given ([0, 2 c] grown to the tracks, methods.colmap_ba), i.e. with a negative
    coordinate: such a principal point moves to the centre of the observed tracks' bounding
    box (one outside that box but in the image, as on `orbit`, stays). Reprojection
    is then minimized in u': a shift keeps distances, removing skew changes them by about
    skew / f (3% on Model House). The sequence itself when nothing changes."""
    Ks = sequence.intrinsics()
    if Ks is None:
        return sequence
    outside = (Ks[:, :2, 2] < 0).any(axis=1)  # (M,)
    if not np.any(Ks[:, 0, 1]) and not outside.any():
        return sequence
    seen = sequence.tracks[sequence.observed()]  # (P, 2)
    K0 = Ks.copy()
    K0[:, 0, 1] = 0.0
    K0[outside, :2, 2] = (seen.min(axis=0) + seen.max(axis=0)) / 2
    A = K0 @ np.linalg.inv(Ks)  # (M, 3, 3), last row (0, 0, 1)
    tracks = np.einsum("mij,mnj->mni", A[:, :2, :2], sequence.tracks) + A[:, None, :2, 2]
    K = K0[0] if np.ndim(sequence.K) == 2 else K0
    return Sequence(sequence.name, tracks, K, None, sequence.truth, dict(sequence.meta))


@dataclass
class Colmap(Method):
    """COLMAP reference (modes mapper / global / refine / bound / images, see the module
    docstring).

    mode: "mapper", "global", "refine", "bound" or "images"; pairs: "all" or a window w (frames
    a < b matched when b - a <= w); verify: COLMAP's RANSAC verification of the matches, or
    write them as two-view inliers directly (see methods.colmap_db); init: the seed method
    instance for refine; init_missing: how that init gets incomplete tracks when it needs
    complete ones ("complete" or "block", as the cell's `missing`); seed: COLMAP's random
    seed; starts: mapper runs, from seeds seed, seed + 1, ...; min_angle: the least
    triangulation angle (degrees) of the coverage step; min_inliers: the mapper's inlier
    minima; max_iterations, tolerance: Ceres's iteration limit and function / gradient /
    parameter tolerances.
    """

    camera: ClassVar[str] = "intrinsics"
    accepts_missing: ClassVar[bool] = True
    exact_model: ClassVar[str] = "perspective"  # for the conformance kit

    mode: str = "mapper"
    pairs: Any = "all"
    verify: bool = True
    init: Any = None
    init_missing: Any = None
    seed: int = 0
    starts: int = 4
    min_angle: float = 0.1
    cover: str = "triangulate"
    min_inliers: int = 15
    max_iterations: int = 200
    tolerance: float = 1e-12

    def __post_init__(self) -> None:
        if self.mode == "images":  # it estimates the focal length when the sequence has no K
            self.camera = "none"

    def reconstruct(self, sequence: Sequence) -> Reconstruction:
        """tracks: (M, N, 2), K: (3, 3) or (M, 3, 3) -> R (M,3,3), t (M,3), points (N,3)."""
        self._check()
        check_array("tracks", sequence.tracks, (None, None, 2), allow_nan=True)
        quiet()
        pycolmap.set_random_seed(self.seed)
        if self.mode == "images":
            return self._images(sequence)
        given, sequence = sequence, pinhole_view(sequence)
        if self.mode in ("mapper", "global"):
            R, t, X, info = self._map(sequence)
        elif self.mode == "bound":
            truth = sequence.truth
            if truth is None or truth.points is None or truth.R is None:
                raise InputError("colmap mode=bound needs the truth (points, R, t); "
                                 f"sequence {sequence.name!r} has none")
            R, t, X, info = self._adjust(sequence, {"given": (truth.R, truth.t, truth.points)})
        else:
            R, t, X, info = self._refine(sequence)
        return self._result(given, R, t, X, info)

    def _map(self, sequence: Sequence) -> tuple:
        """Every start on one database; the one covering the most frames, then the most
        points, then with the lowest final cost wins. The points whose depth it leaves
        undetermined are then taken out (with `cover` joint, the rest adjusted again)."""
        hint = "" if self.pairs == "all" else "; try pairs=all"
        seeds = list(range(self.seed, self.seed + self.starts))
        runs, errors = {}, {}
        with colmap_db.database(sequence, pairs=self.pairs, verify=self.verify,
                                min_inliers=self.min_inliers, seed=self.seed) as folder:
            for seed in seeds:
                try:
                    runs[seed] = self._start(sequence, folder, seed, hint)
                except DegenerateError as exc:
                    errors[seed] = str(exc)
        if not runs:
            raise DegenerateError(errors[seeds[0]])

        def rank(seed: int) -> tuple:  # costs equal to 1e-9 px: the first start
            R, _, X, info = runs[seed]
            return (-np.isfinite(R).all(axis=(1, 2)).sum(), -np.isfinite(X).all(axis=1).sum(),
                    round(info["cost_after"], 9), seed)

        won = min(runs, key=rank)
        R, t, X, info = runs[won]
        info.update(start=won - self.seed, start_seeds=seeds, start_errors=errors,
                    start_costs=[runs[s][3]["cost_after"] if s in runs else None for s in seeds])
        if self.cover == "none":
            return R, t, X, info
        bad = undetermined(sequence, R, t, X, self.min_angle)
        if bad.any():
            X = np.where(bad[:, None], np.nan, X)
            if self.cover == "joint":
                R, t, X, again = self._bundle(sequence, R, t, X)
                info.update(again)
        # Seen in two registered frames, yet no point: left out by the triangulator (under
        # min_angle, or over its 4 px) or taken out above.
        seen = (sequence.observed() & np.isfinite(R).all(axis=(1, 2))[:, None]).sum(axis=0)
        left = np.flatnonzero((seen >= 2) & ~np.isfinite(X).all(axis=1)).tolist()
        info.update(undetermined_points=left, undetermined=len(left))
        if np.isfinite(X).all(axis=1).sum() < 3:
            raise DegenerateError(f"colmap {self.mode}: the depths of {len(left)} of the "
                                  f"{int((seen >= 2).sum())} tracks seen twice are undetermined "
                                  "and fewer than 3 points remain (baselines too narrow)")
        return R, t, X, info

    def _start(self, sequence: Sequence, folder, seed: int, hint: str) -> tuple:
        """One start: the mapper from `seed` and the bundle adjustment of its result (from
        both mirror branches), then the coverage step: COLMAP's triangulator adds the tracks
        the mapper left out with those poses held, and every point is adjusted with the
        poses held (`cover` triangulate) or jointly with them (`cover` joint); `cover` none
        keeps the mapper's points alone."""
        pycolmap.set_random_seed(seed)
        options = dict(min_inliers=self.min_inliers, seed=seed)
        rec, models = colmap_db.run_mapper(folder, mode=self.mode, hint=hint, **options)
        R, t, X, info = self._adjust(sequence, reversals(*read_reconstruction(
            rec, sequence.observed())))
        mapped = np.isfinite(X).all(axis=1)
        info.update(models=models, mapped_points=int(mapped.sum()), mapped_cost=info["cost_after"])
        if self.cover == "none":
            return R, t, X, info
        rec = colmap_db.triangulate_rest(folder, build_reconstruction(sequence, R, t, X),
                                         min_angle=self.min_angle, **options)
        added = read_reconstruction(rec, sequence.observed())[2]
        X = np.where(mapped[:, None], X, added)
        R, t, X, final = self._bundle(sequence, R, t, X, poses=self.cover == "joint")
        info.update(final)
        return R, t, X, info

    def _bundle(self, sequence: Sequence, R, t, X, poses: bool = True) -> tuple:
        """bundle_adjust with this method's Ceres settings (`poses` false: points only)."""
        return bundle_adjust(sequence, R, t, X, max_iterations=self.max_iterations,
                             tolerance=self.tolerance, poses=poses)

    def _images(self, sequence: Sequence) -> Reconstruction:
        """The mapper on the sequence's images from every start (methods.colmap_images); the
        start registering the most frames, then placing the most tracks, then with the lowest
        mean reprojection error of COLMAP's own points wins."""
        seeds = list(range(self.seed, self.seed + self.starts))
        runs, errors = {}, {}
        for seed in seeds:
            pycolmap.set_random_seed(seed)
            try:
                runs[seed] = colmap_images.run(sequence, seed=seed, min_inliers=self.min_inliers)
            except DegenerateError as exc:
                errors[seed] = str(exc)
        if not runs:
            raise DegenerateError(errors[seeds[0]])

        def rank(seed: int) -> tuple:
            R, _, X, _, info = runs[seed]
            return (-np.isfinite(R).all(axis=(1, 2)).sum(), -np.isfinite(X).all(axis=1).sum(),
                    round(info["colmap_reproj_px"], 9), seed)

        won = min(runs, key=rank)
        R, t, X, fitted, info = runs[won]
        info.update(start=won - self.seed, start_seeds=seeds, start_errors=errors,
                    start_costs=[runs[s][4]["colmap_reproj_px"] if s in runs else None
                                 for s in seeds])
        return self._result(sequence, R, t, X, info, fitted)

    def _refine(self, sequence: Sequence) -> tuple:
        given, keep = init_input(self.init, sequence, self.init_missing)
        start = time.perf_counter()
        seed = self.init.reconstruct(given)
        init_seconds = time.perf_counter() - start
        if seed.R is None or seed.t is None:
            raise InputError(f"colmap mode=refine: init {type(self.init).__name__} gives no "
                             "camera poses to start from")
        R, X = np.asarray(seed.R, float), np.asarray(seed.points, float)
        if keep is not None:  # the block's points; the other tracks stay untriangulated
            X = np.full((sequence.points, 3), np.nan)
            X[keep] = seed.points
        if seed.perspective and np.isfinite(seed.t).all():
            starts = {"given": (R, np.asarray(seed.t, float), X)}
        else:
            starts = reversals(R, perspective_translations(sequence, R, X), X)
        R, t, X, info = self._adjust(sequence, starts)
        info.update(init=type(self.init).__name__, init_seconds=init_seconds)
        return R, t, X, info

    def _adjust(self, sequence: Sequence, starts: dict) -> tuple:
        """Bundle adjustment from every start {branch: (R, t, points)}; the lowest cost wins."""
        results = {name: self._bundle(sequence, *s) for name, s in starts.items()}
        branch = min(results, key=lambda k: results[k][3]["cost_after"])
        R, t, X, info = results[branch]
        info.update(branch=branch, branch_costs={k: r[3]["cost_after"] for k, r in results.items()})
        return R, t, X, info

    def _result(self, sequence: Sequence, R: np.ndarray, t: np.ndarray, X: np.ndarray,
                info: dict, fitted: np.ndarray | None = None) -> Reconstruction:
        """The Reconstruction (its fit is its reprojection) and the partial-result report."""
        unregistered = np.flatnonzero(~np.isfinite(R).all(axis=(1, 2))).tolist()
        untriangulated = np.flatnonzero(~np.isfinite(X).all(axis=1)).tolist()
        info.update(unregistered_frames=unregistered, untriangulated_points=untriangulated,
                    partial=bool(unregistered or untriangulated), mode=self.mode)
        if info["partial"]:
            info["partial_reason"] = (
                f"colmap {self.mode}: {len(unregistered)} of {sequence.frames} frames not "
                f"registered, {len(untriangulated)} of {sequence.points} tracks not triangulated"
                + (f" ({info['undetermined']} of them seen twice, depth undetermined)"
                   if info.get("undetermined") else ""))
            log.warning("%s (sequence %s)", info["partial_reason"], sequence.name)
        # Without `fitted`, the model's own images are the reprojection the scoring makes
        # (mode images gives them: its K may be its own estimate).
        return Reconstruction(points=X, R=R, t=t, fitted=fitted, perspective=True, info=info)

    def _check(self) -> None:
        """Validate the parameters (here, not in the constructor); raise ConfigError."""
        if self.mode not in MODES:
            raise ConfigError(f"colmap: unknown mode {self.mode!r}; valid: {', '.join(MODES)}")
        if self.pairs != "all" and (isinstance(self.pairs, bool) or not isinstance(
                self.pairs, (int, np.integer)) or self.pairs < 1):
            raise ConfigError(f"colmap: pairs must be 'all' or a window >= 1; got {self.pairs!r}")
        if not isinstance(self.verify, (bool, np.bool_)):
            raise ConfigError(f"colmap: verify must be true or false; got {self.verify!r}")
        for name, low in (("seed", 0), ("starts", 1), ("min_inliers", 8), ("max_iterations", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise ConfigError(f"colmap: {name} must be an integer >= {low}; got {value!r}")
        if not (isinstance(self.tolerance, (int, float)) and 0 < self.tolerance < 1):
            raise ConfigError(f"colmap: tolerance must be in (0, 1); got {self.tolerance!r}")
        if isinstance(self.min_angle, bool) or not (isinstance(self.min_angle, (int, float))
                                                     and 0 <= self.min_angle < 90):
            raise ConfigError(f"colmap: min_angle must be in [0, 90) degrees; got {self.min_angle!r}")
        if self.cover not in COVERS:
            raise ConfigError(f"colmap: unknown cover {self.cover!r}; valid: {', '.join(COVERS)}")
        if self.init_missing not in INIT_MISSING:
            raise ConfigError(f"colmap: init_missing must be null or one of block, complete, "
                              f"skip; got {self.init_missing!r}")
        if self.mode == "refine":
            if isinstance(self.init, str):
                raise ConfigError(f"colmap: init is the name {self.init!r}; the runner must "
                                  "resolve it into a method instance (method/<name>.yaml)")
            if not isinstance(self.init, Method):
                raise ConfigError("colmap mode=refine needs init: a method to start from, "
                                  f"e.g. init=affine_iterative; got {self.init!r}")
