"""COLMAP, through pycolmap 4.x: the perspective maximum-likelihood reference.

Three modes, all with the intrinsics K held fixed:

- `mapper`: COLMAP's incremental mapper on the tracks alone (methods.colmap_db), then a
  bundle adjustment on the float64 tracks (the database stores float32 keypoints, which
  alone limit the result to ~1e-5 px) from the mapper's result and from its mirror
  reversal (below), keeping the lower cost: under near-affine viewing COLMAP's two-view
  initialisation lands in the reversed local minimum on about a third of the `approach`
  trials (shape error ~0.9 against the bound's 0.04, at a higher reprojection cost);
- `refine`: perspective bundle adjustment started from another method's result (`init`).
  This is the "iterative non-linear computation based on perspective projection" that
  Kanatani, Sugaya and Ackermann (2007, Sect. 7) recommend after affine factorization;
- `bound`: the same bundle adjustment started from the truth: the accuracy that a
  perspective maximum-likelihood estimate reaches on that very trial.

An affine seed (not a perspective camera, or t_z unknown) is turned into a perspective
start by keeping its rotations and shape and refitting, per frame, the weak-perspective
camera of Kanatani et al. (2007) Eq. (4) with the known K: normalized image points
q_mn = s_m R_m[:2] (X_n - c) + b_m (least squares in s_m, b_m; c the shape's centroid),
so that the centroid's depth is t'_z = 1 / s_m and t' = (b_m / s_m, 1 / s_m). Such a
seed is only determined up to the mirror reversal (Kanatani et al. Sect. 5, indeterminacy
3; Christy and Horaud 1996, Sect. 5): X -> 2c - X with R_m -> diag(-1, -1, 1) R_m gives
the same affine images, so both branches are refined and the lower final cost is kept
(info: branch, branch_costs). A perspective seed (perspective=True, t finite) is refined
as given.

info also holds cost_before / cost_after (RMS reprojection px over observed coordinates),
iterations, converged, and unregistered_frames / untriangulated_points (indices, NaN rows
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
                         Sequence, check_array, unmet_camera, unmet_needs)
from methods import colmap_db
from methods.colmap_ba import (build_reconstruction, bundle_adjust, read_reconstruction,
                               undetermined)
from methods.completion import complete

log = logging.getLogger(__name__)

MODES = ("mapper", "global", "refine", "bound")
COVERS = ("triangulate", "joint", "none")
INIT_MISSING = (None, "block", "complete", "skip")
MIRROR = np.diag([-1.0, -1.0, 1.0])


def quiet() -> None:
    """COLMAP's log: warnings and errors (minloglevel 1), to stderr (glog writes no files).

    Set before every run: pycolmap.bundle_adjustment() resets these flags."""
    pycolmap.logging.minloglevel = 1
    pycolmap.logging.logtostderr = True


quiet()


def perspective_translations(sequence: Sequence, R: np.ndarray, points: np.ndarray
                             ) -> np.ndarray:
    """t (M, 3) of a perspective start for rotations R (M,3,3) and shape points (N,3) of an
    affine seed: the per-frame weak-perspective fit of Kanatani et al. (2007) Eq. (4) with
    the known K, in least squares over the observed entries (see the module docstring)."""
    Kinv = np.linalg.inv(sequence.intrinsics())
    q = np.einsum("mij,mnj->mni", Kinv[:, :2, :2], sequence.tracks) + Kinv[:, None, :2, 2]
    c = np.nanmean(points, axis=0)
    p = np.einsum("mij,nj->mni", R[:, :2], points - c)  # (M, N, 2)
    posed = np.isfinite(R).all(axis=(1, 2))
    w = (sequence.observed() & np.isfinite(points).all(axis=1) & posed[:, None])[..., None]
    cnt = w.sum(axis=1)  # (M, 1)
    if np.any(cnt[posed] < 2):
        raise DegenerateError("refine: a frame of the seed sees fewer than 2 of its points; "
                              "its camera cannot be fitted")
    with np.errstate(invalid="ignore", divide="ignore"):  # unposed frames give NaN
        qbar = np.where(w, q, 0).sum(axis=1) / cnt
        pbar = np.where(w, p, 0).sum(axis=1) / cnt
        dq, dp = np.where(w, q - qbar[:, None], 0), np.where(w, p - pbar[:, None], 0)
        s = np.where(posed, (dq * dp).sum(axis=(1, 2)) / (dp * dp).sum(axis=(1, 2)), np.nan)
    bad = posed & ~(s > 0)
    if bad.any():
        raise DegenerateError(f"refine: the seed's camera of frame {int(np.flatnonzero(bad)[0])} "
                              "has a non-positive scale; it cannot be made a perspective camera")
    b = qbar - s[:, None] * pbar
    t_c = np.c_[b / s[:, None], 1 / s]  # pose relative to the centroid
    return t_c - R @ c


def reversals(R: np.ndarray, t: np.ndarray, points: np.ndarray) -> dict:
    """The start and its mirror reversal about the centroid c: points 2c - X, rotations
    diag(-1, -1, 1) R, the centroid's camera coordinates t + R c kept (the same affine
    images; Kanatani et al. 2007 Sect. 5, Christy and Horaud 1996 Sect. 5)."""
    c = np.nanmean(points, axis=0)
    Rm = MIRROR @ R
    return {"given": (R, t, points), "mirrored": (Rm, t + R @ c - Rm @ c, 2 * c - points)}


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


def init_input(init: Method, sequence: Sequence, missing: str | None
               ) -> tuple[Sequence, np.ndarray | None]:
    """What refine's init reconstructs, and the indices of its points in `sequence` (None:
    all of them): the sequence itself, or, when the init needs complete tracks and the
    sequence has missing entries, as a cell with that `missing` gives them: the affine
    completion of the tracks ("complete", methods.completion) or the complete tracks alone
    ("block"). Raises InputError when the init cannot run on it."""
    needs_complete = not init.accepts_missing and not sequence.complete()
    if needs_complete and unmet_camera(init, sequence) is None:
        if missing == "complete":
            filled = complete(sequence.tracks).tracks
            return Sequence(sequence.name, filled, sequence.K, sequence.principal_point,
                            sequence.truth, dict(sequence.meta)), None
        if missing == "block":
            keep = np.flatnonzero(sequence.observed().all(axis=0))
            return sequence.subset(keep), keep
    why = unmet_needs(init, sequence)
    if why is not None:
        hint = "; missing=complete or missing=block adapts the tracks" if needs_complete else ""
        raise InputError(f"colmap mode=refine: its init cannot run: {why}{hint}")
    return sequence, None


@dataclass
class Colmap(Method):
    """COLMAP reference (modes mapper / global / refine / bound, see the module docstring).

    mode: "mapper", "global", "refine" or "bound"; pairs: "all" or a window w (frames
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

    def reconstruct(self, sequence: Sequence) -> Reconstruction:
        """tracks: (M, N, 2), K: (3, 3) or (M, 3, 3) -> R (M,3,3), t (M,3), points (N,3)."""
        self._check()
        check_array("tracks", sequence.tracks, (None, None, 2), allow_nan=True)
        given, sequence = sequence, pinhole_view(sequence)
        quiet()
        pycolmap.set_random_seed(self.seed)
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
        return bundle_adjust(sequence, R, t, X, max_iterations=self.max_iterations,
                             tolerance=self.tolerance, poses=poses)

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
                info: dict) -> Reconstruction:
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
        # No `fitted`: the model's own images are the reprojection the scoring makes.
        return Reconstruction(points=X, R=R, t=t, perspective=True, info=info)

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
