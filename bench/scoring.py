"""Scores of a reconstruction against the truth (docs/results.md, "Scoring").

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


def _rank_2(gram: list) -> bool:
    """Whether a centred point set with Gram matrix `gram` (3 x 3, nested lists) has singular
    values s[1] > 1e-6 s[0]. Its invariants answer for every set far from that limit; only
    near it does eigvalsh decide (its call costs as much as ten array operations)."""
    (a, b, c), (_, d, e), (_, _, f) = gram
    trace = a + d + f  # s0^2 + s1^2 + s2^2 >= s0^2
    minors = a * d - b * b + a * f - c * c + d * f - e * e  # sum of s_i^2 s_j^2 <= 3 s0^2 s1^2
    if minors > 1e-9 * trace * trace:  # so s1^2 / s0^2 > 3e-10 >> 1e-12, rounding included
        return True
    s = np.sqrt(np.clip(np.linalg.eigvalsh(gram), 0.0, None))[::-1]
    return not (s[0] == 0 or s[1] <= 1e-6 * s[0])  # eigvalsh resolves s down to ~1e-8 s[0]


def _normalized(truth: np.ndarray, est: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both point sets (N, 3) with centroid at the origin and RMS radius 1; raise when
    either has rank < 2 (truth checked first)."""
    c = np.array((truth, est))
    c -= c.sum(axis=1, keepdims=True) / c.shape[1]
    grams = (c.transpose(0, 2, 1) @ c).tolist()
    for gram, name in zip(grams, ("truth", "reconstruction")):
        if not _rank_2(gram):
            raise DegenerateError(f"{name}: the point set has rank < 2 (collinear or "
                                  "coincident); it cannot be aligned")
    n = c.shape[1]
    radii = [math.sqrt((m[0][0] + m[1][1] + m[2][2]) / n) for m in grams]  # trace = n r^2
    return c[0] / radii[0], c[1] / radii[1]


def _det3(m: np.ndarray) -> float:
    """Determinant of a 3 x 3 matrix (np.linalg.det costs more than the whole formula)."""
    (a, b, c), (d, e, f), (g, h, i) = m.tolist()
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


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
    n = int(np.count_nonzero(keep))
    if n < 3:
        raise DegenerateError(f"align_rms: {n} finite points; at least 3 needed")
    if n < len(keep):
        truth, est = truth[keep], est[keep]
    g, e = _normalized(truth, est)
    u, _, vt = np.linalg.svd(e.T @ g)
    # R = V D U^T maps e onto g: D = I for any orthogonal map, D = diag(1, 1, det(V U^T))
    # for rotations only. The residuals are formed explicitly (not as sqrt(2 - 2 tr(S D) / n),
    # which cancels below ~1e-8).
    Rt = u @ vt  # R^T for D = I
    r = g - e @ Rt
    mirrored = math.sqrt((r * r).sum() / n)
    if _det3(Rt) >= 0:  # a rotation already: the same map for both
        return mirrored, mirrored
    r = g - e @ ((u * (1.0, 1.0, -1.0)) @ vt)
    proper = math.sqrt((r * r).sum() / n)
    return proper, min(proper, mirrored)


def rotation_error_deg(R_true: np.ndarray, R_est: np.ndarray) -> float:
    """RMS angle (degrees) between relative rotations R_k R_0^T of est and truth, k >= 1.

    Frames with NaN rotations are left out (frame 0 must be known)."""
    ok = np.isfinite(R_est).all(axis=(1, 2))
    known = np.count_nonzero(ok)
    if not ok[0] or known < 2:
        return math.nan
    if known < len(ok):
        R_true, R_est = R_true[ok], R_est[ok]
    diff = R_est @ R_est[0].T - R_true @ R_true[0].T
    # |A - B|_F = 2 sqrt(2) sin(theta / 2): accurate near 0, unlike arccos of the trace.
    chord = np.sqrt((diff * diff).sum(axis=(1, 2))[1:]) / (2 * math.sqrt(2))
    half = np.arcsin(np.minimum(chord, 1.0))  # chord >= 0; half the angles, radians
    return math.degrees(2 * math.sqrt((half * half).sum() / len(half)))


#: Entries of the (frames, N, 2) blocks in which pixel_rms works (4 MB of float64).
RMS_BLOCK = 2**19


def pixel_rms(predicted: np.ndarray, tracks: np.ndarray) -> float:
    """RMS over observed coordinates of predicted (M, N, 2) minus tracks (M, N, 2).

    Entries unseen in tracks are ignored; an observed entry the prediction lacks (NaN)
    is not scored either (the record's `points` says how many were). Computed a block of
    frames at a time: whole-array temporaries of a large sequence (three of the tracks'
    size) cost more in fresh memory than the arithmetic."""
    step = max(1, RMS_BLOCK // max(tracks[0].size, 1)) if len(tracks) else 1
    total, count = 0.0, 0
    for i in range(0, len(tracks), step):
        r = predicted[i:i + step] - tracks[i:i + step]
        r = r[np.isfinite(r)]
        total += (r * r).sum()
        count += r.size
    return math.sqrt(total / count) if count else math.nan


def score(sequence: Sequence, rec: Reconstruction) -> dict:
    """All scores of one reconstruction: shape_rms, shape_rms_mirror, mirror_ok,
    rot_err_deg, fit_px, reproj_px, truth_px, points (NaN / None where undefined).

    truth_px: RMS over every coordinate of every point and frame the method reconstructed,
    observed or not, of its model images (`fitted`, else the perspective reprojection)
    minus the noise-free true images (truth.images): how well it predicts where the true
    scene projects, the unseen entries included."""
    rec.validate(sequence.frames, sequence.points)
    out = dict(shape_rms=math.nan, shape_rms_mirror=math.nan, mirror_ok=None,
               rot_err_deg=math.nan, fit_px=math.nan, reproj_px=math.nan, truth_px=math.nan)
    out["points"] = int(np.count_nonzero(np.isfinite(rec.points).all(axis=1)))
    truth = sequence.truth
    if truth is not None and truth.points is not None:
        out["shape_rms"], out["shape_rms_mirror"] = aligned_rms_pair(truth.points, rec.points)
        out["mirror_ok"] = bool(out["shape_rms"] <= out["shape_rms_mirror"] + 1e-12)
    if truth is not None and truth.R is not None and rec.R is not None:
        out["rot_err_deg"] = rotation_error_deg(truth.R, rec.R)
    model = rec.fitted
    if model is not None:
        out["fit_px"] = pixel_rms(model, sequence.tracks)
    if rec.perspective and rec.R is not None and rec.t is not None and sequence.K is not None:
        proj = perspective_projection(rec.points, rec.R, rec.t, sequence.intrinsics())
        out["reproj_px"] = pixel_rms(proj, sequence.tracks)
        if model is None:  # the method's own model is this perspective camera
            out["fit_px"], model = out["reproj_px"], proj
    if model is not None and truth is not None and truth.images is not None:
        out["truth_px"] = pixel_rms(model, truth.images)  # NaN model entries: not reconstructed
    return out
