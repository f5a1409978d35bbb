"""The starts of COLMAP's bundle adjustment (methods.colmap): what refine's init
reconstructs, an affine seed made a perspective start, and the mirror reversal.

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
"""
from __future__ import annotations

import numpy as np

from bench.types import (DegenerateError, InputError, Method, Sequence, unmet_camera,
                         unmet_needs)
from methods.completion import complete

MIRROR = np.diag([-1.0, -1.0, 1.0])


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
                            sequence.truth, dict(sequence.meta), sequence.image_size), None
        if missing == "block":
            keep = np.flatnonzero(sequence.observed().all(axis=0))
            return sequence.subset(keep), keep
    why = unmet_needs(init, sequence)
    if why is not None:
        hint = "; missing=complete or missing=block adapts the tracks" if needs_complete else ""
        raise InputError(f"colmap mode=refine: its init cannot run: {why}{hint}")
    return sequence, None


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
