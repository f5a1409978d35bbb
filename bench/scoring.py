"""Scores of a reconstruction against the truth (DESIGN.md "Scoring").

The shape score is the similarity-aligned RMS error of Kanatani, Sugaya and Ackermann
(2007), Sect. 6: move both shapes' centroids to the origin, scale each so that the RMS
distance of its points from the origin is 1, rotate the reconstruction to minimise the RMS
distance between corresponding points, and report that RMS. The rotation is the
least-squares one of Kabsch / Umeyama (IEEE PAMI 13(4), 1991, Eqs. (38)-(43)): with
H = sum_n e_n g_n^T = U S V^T, R = V D U^T where D = diag(1, 1, sign det(V U^T)) for
proper rotations only; allowing D = I as well gives the better of the shape and its mirror.

Pixel scores are RMS over observed *coordinates* (x and y entries counted separately, as in
the matrix-factorization literature), so Gaussian noise of sigma px per coordinate gives
scores near sigma.
"""
from __future__ import annotations

import math

import numpy as np

from bench.types import (DegenerateError, InputError, Reconstruction, Sequence,
                         perspective_projection)

METRIC_VERSION = 1  # bump when a definition below changes


def _normalized(points: np.ndarray, name: str) -> np.ndarray:
    """Centroid to the origin, RMS radius 1; raise when the set has rank < 2."""
    c = points - points.mean(axis=0)
    s = np.sqrt(np.clip(np.linalg.eigvalsh(c.T @ c), 0.0, None))[::-1]  # singular values of c
    if s[0] == 0 or s[1] <= 1e-6 * s[0]:  # eigvalsh resolves s down to ~1e-8 s[0]
        raise DegenerateError(f"{name}: the point set has rank < 2 (collinear or coincident); "
                              "it cannot be aligned")
    return c / math.sqrt((c**2).sum() / len(c))


def align_rms(truth: np.ndarray, est: np.ndarray, mirror: bool = False) -> float:
    """Similarity-aligned RMS distance between est (N, 3) and truth (N, 3), in units of
    the truth's RMS radius (Kanatani et al. 2007, Sect. 6).

    NaN rows of `est` are left out. With mirror=True, the better of est and its mirror
    image is scored (the fair measure for methods that cannot resolve the reversal).
    """
    proper, mirrored = aligned_rms_pair(truth, est)
    return mirrored if mirror else proper


def aligned_rms_pair(truth: np.ndarray, est: np.ndarray) -> tuple[float, float]:
    """(proper rotations only, the better of est and its mirror) of `align_rms`, from one
    normalization and one SVD."""
    truth = np.asarray(truth, dtype=np.float64)
    est = np.asarray(est, dtype=np.float64)
    if truth.shape != est.shape or truth.ndim != 2 or truth.shape[1] != 3:
        raise InputError(f"align_rms: expected truth and est of one shape (N, 3), found "
                         f"{truth.shape} and {est.shape}")
    keep = np.isfinite(est).all(axis=1) & np.isfinite(truth).all(axis=1)
    if keep.sum() < 3:
        raise DegenerateError(f"align_rms: {int(keep.sum())} finite points; at least 3 needed")
    g = _normalized(truth[keep], "truth")
    e = _normalized(est[keep], "reconstruction")
    u, _, vt = np.linalg.svd(e.T @ g)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    rms = []
    for flip in ([1.0, 1.0, d], [1.0, 1.0, 1.0]):
        # R = V D U^T maps e onto g; the residual is formed explicitly (not as
        # sqrt(2 - 2 tr(S D) / n), which cancels below ~1e-8). D = I: any orthogonal map.
        R = (vt.T * flip) @ u.T
        rms.append(math.sqrt(((g - e @ R.T) ** 2).sum() / len(g)))
    return rms[0], min(rms)


def rotation_error_deg(R_true: np.ndarray, R_est: np.ndarray) -> float:
    """RMS angle (degrees) between relative rotations R_k R_0^T of est and truth, k >= 1.

    Frames with NaN rotations are left out (frame 0 must be known)."""
    ok = np.isfinite(R_est).all(axis=(1, 2))
    if not ok[0] or ok.sum() < 2:
        return math.nan
    rel_est = R_est[ok] @ R_est[0].T
    rel_true = R_true[ok] @ R_true[0].T
    # |A - B|_F = 2 sqrt(2) sin(theta / 2): accurate near 0, unlike arccos of the trace.
    chord = np.linalg.norm(rel_est - rel_true, axis=(1, 2)) / (2 * math.sqrt(2))
    ang = np.degrees(2 * np.arcsin(np.clip(chord, 0.0, 1.0)))[1:]
    return float(math.sqrt(np.mean(ang**2)))


def pixel_rms(predicted: np.ndarray, tracks: np.ndarray) -> float:
    """RMS over observed coordinates of predicted (M, N, 2) minus tracks (M, N, 2).

    Entries unseen in tracks are ignored; an observed entry the prediction lacks (NaN)
    is not scored either (the record's `points` says how many were)."""
    r = predicted - tracks
    r = r[np.isfinite(r)]
    return float(math.sqrt(np.mean(r**2))) if r.size else math.nan


def score(sequence: Sequence, rec: Reconstruction) -> dict:
    """All scores of one reconstruction: shape_rms, shape_rms_mirror, mirror_ok,
    rot_err_deg, fit_px, reproj_px, points (NaN / None where undefined)."""
    rec.validate(sequence.frames, sequence.points)
    out = dict(shape_rms=math.nan, shape_rms_mirror=math.nan, mirror_ok=None,
               rot_err_deg=math.nan, fit_px=math.nan, reproj_px=math.nan)
    have = np.isfinite(rec.points).all(axis=1)
    out["points"] = int(have.sum())
    truth = sequence.truth
    if truth is not None and truth.points is not None:
        out["shape_rms"], out["shape_rms_mirror"] = aligned_rms_pair(truth.points, rec.points)
        out["mirror_ok"] = bool(out["shape_rms"] <= out["shape_rms_mirror"] + 1e-12)
    if truth is not None and truth.R is not None and rec.R is not None:
        out["rot_err_deg"] = rotation_error_deg(truth.R, rec.R)
    if rec.fitted is not None:
        out["fit_px"] = pixel_rms(rec.fitted, sequence.tracks)
    if rec.perspective and rec.R is not None and rec.t is not None and sequence.K is not None:
        proj = perspective_projection(rec.points, rec.R, rec.t, sequence.intrinsics())
        out["reproj_px"] = pixel_rms(proj, sequence.tracks)
    return out
