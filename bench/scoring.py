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

The image truth is scored on the image: `truth_px`, and the pixel completeness and auc,
count only the entries whose true image lies inside the image and, where there is 3-D truth,
in front of the camera (`visible`). What a method predicts for the others is extrapolation
to where no camera looked; it is reported apart (`truth_px_outside`, `outside_entries`).

Part of the kernel (docs/architecture.md): it imports only bench.types, so that the reports
(the leaderboard's re-scoring of saved reconstructions) score as the runner does.
"""
from __future__ import annotations

import math

import numpy as np

from bench.types import (DegenerateError, InputError, Reconstruction, Sequence, inside_image,
                         perspective_projection)

#: Bump when a definition below changes. 2: truth_px, completeness and auc on the image
#: truth inside the image and in front of the camera only (docs/results.md).
METRIC_VERSION = 2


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
    _, proper, best = aligned_residuals(truth, est)
    return _rms(proper), _rms(best)


def _rms(residuals: np.ndarray) -> float:
    return math.sqrt((residuals * residuals).sum() / len(residuals))


def aligned_residuals(truth: np.ndarray,
                      est: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(keep, proper, best): the mask (N,) of the rows finite in both, and the residuals
    (n, 3) of the kept true points after the alignment of `align_rms`, with a proper
    rotation and with the better of it and its mirror, in units of the kept truth's RMS
    radius."""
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
    mirrored = g - e @ Rt
    if _det3(Rt) >= 0:  # a rotation already: the same map for both
        return keep, mirrored, mirrored
    proper = g - e @ ((u * (1.0, 1.0, -1.0)) @ vt)
    better = proper if (proper * proper).sum() <= (mirrored * mirrored).sum() else mirrored
    return keep, proper, better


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


#: `completeness` counts a point within TOLERANCE of the truth, and `auc` is the mean of
#: that share over tolerances from 0 to TOLERANCE_MAX: in units of the true object's RMS
#: radius ("shape", 3-D truth) or in pixels ("px", image truth or the tracks).
TOLERANCE = {"shape": 0.05, "px": 2.0}
TOLERANCE_MAX = {"shape": 0.25, "px": 10.0}


def model_images(sequence: Sequence, rec: Reconstruction) -> np.ndarray | None:
    """The method's model images (M, N, 2), NaN where not reconstructed: its `fitted`
    images, else its perspective reprojection (when it gives one and the sequence has K),
    else None."""
    if rec.fitted is not None:
        return rec.fitted
    return _reprojection(sequence, rec)


def _reprojection(sequence: Sequence, rec: Reconstruction) -> np.ndarray | None:
    if rec.perspective and rec.R is not None and rec.t is not None and sequence.K is not None:
        return perspective_projection(rec.points, rec.R, rec.t, sequence.intrinsics())
    return None


def _radius(points: np.ndarray) -> float:
    c = points - points.mean(axis=0)
    return math.sqrt((c * c).sum() / len(c))


def shape_point_errors(truth: np.ndarray, keep: np.ndarray,
                       residuals: np.ndarray) -> np.ndarray:
    """Each point's distance (N,) from its true position after an alignment of
    aligned_residuals (`keep`, `residuals`), in units of the RMS radius of all the true
    points `truth` (N, 3); NaN where the method did not reconstruct it."""
    distances = np.sqrt((residuals * residuals).sum(axis=1))
    if len(residuals) == len(truth):  # every point kept: the units agree
        return distances
    errors = np.full(len(truth), np.nan)
    errors[keep] = distances * (_radius(truth[keep]) / _radius(truth))  # from the kept radius
    return errors


def image_point_errors(model: np.ndarray | None, target: np.ndarray) -> np.ndarray:
    """Each point's RMS over the frames (N,) of the image distance, pixels, between its
    model images (M, N, 2) and `target` (M, N, 2: the true images, or the tracks); frames
    where either is missing are left out, NaN where none is left (or no model)."""
    errors = np.full(target.shape[1], np.nan)
    if model is None:
        return errors
    d2 = ((model - target) ** 2).sum(axis=2)  # (M, N), NaN where either is missing
    seen = np.isfinite(d2)
    frames = seen.sum(axis=0)
    total = np.where(seen, d2, 0.0).sum(axis=0)
    some = frames > 0
    errors[some] = np.sqrt(total[some] / frames[some])
    return errors


def visible(images: np.ndarray, image_size: tuple[float, float] | None,
            points: np.ndarray | None = None, R: np.ndarray | None = None,
            t: np.ndarray | None = None) -> np.ndarray:
    """Mask (M, N) of the true images (M, N, 2) that lie inside the image `image_size`
    (width, height; None: unknown, all count as inside) and, with 3-D truth (points (N, 3)
    and poses R (M, 3, 3), t (M, 3)), in front of the camera (depth > 0)."""
    mask = inside_image(images, image_size)
    if points is not None and R is not None and t is not None:
        mask &= R[:, 2] @ points.T + t[:, 2:] > 0  # depth (M, N): row 3 of R X + t
    return mask


def split_truth(images: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(inside, outside): copies of the true images (M, N, 2) with NaN where `mask` (M, N)
    is False, and where it is True."""
    keep = mask[..., None]
    return np.where(keep, images, np.nan), np.where(keep, np.nan, images)


def threshold_scores(errors: np.ndarray, unit: str, total: int) -> tuple[float, float]:
    """(completeness, auc) of per-point errors (N,) over `total` scoreable points, a NaN
    error (not reconstructed) and every point not in `errors` counted as a miss:
    completeness is the share within TOLERANCE[unit]; auc the mean of that share over
    tolerances from 0 to TOLERANCE_MAX[unit], which is the mean over the points of
    max(0, 1 - error / TOLERANCE_MAX) (exact, no grid of tolerances)."""
    done = errors[np.isfinite(errors)]
    within = int(np.count_nonzero(done <= TOLERANCE[unit]))
    credit = float(np.maximum(0.0, 1.0 - done / TOLERANCE_MAX[unit]).sum())
    return within / total, credit / total


def score(sequence: Sequence, rec: Reconstruction, total_points: int | None = None) -> dict:
    """All scores of one reconstruction: shape_rms, shape_rms_mirror, mirror_ok,
    rot_err_deg, fit_px, reproj_px, truth_px, truth_px_outside, outside_entries, points,
    coverage, frame_coverage, completeness, auc (NaN / None where undefined).

    truth_px: RMS over every coordinate of every point and frame the method reconstructed,
    observed or not, of its model images (`fitted`, else the perspective reprojection)
    minus the noise-free true images (truth.images), on the entries whose true image is
    `visible` (inside the image, in front of the camera): how well it predicts where the
    true scene projects in the image, the unseen entries included. truth_px_outside: the
    same RMS over the other entries it reconstructed, outside_entries their number.

    total_points: the dataset's points when `sequence` holds only some of them (the
    complete block), for coverage (points / total_points), completeness and auc; a frame
    is reconstructed when the model images have a point in it (frame_coverage). Scored by
    the image truth, completeness and auc leave out the points of `sequence` with no
    visible true image."""
    rec.validate(sequence.frames, sequence.points)
    out = dict(shape_rms=math.nan, shape_rms_mirror=math.nan, mirror_ok=None,
               rot_err_deg=math.nan, fit_px=math.nan, reproj_px=math.nan, truth_px=math.nan,
               truth_px_outside=math.nan, outside_entries=None)
    out["points"] = int(np.count_nonzero(np.isfinite(rec.points).all(axis=1)))
    total = sequence.points if total_points is None else total_points
    out["coverage"] = out["points"] / total
    truth = sequence.truth
    errors = None
    if truth is not None and truth.points is not None:
        keep, proper, best = aligned_residuals(truth.points, rec.points)
        out["shape_rms"], out["shape_rms_mirror"] = _rms(proper), _rms(best)
        out["mirror_ok"] = bool(out["shape_rms"] <= out["shape_rms_mirror"] + 1e-12)
        errors, unit = shape_point_errors(truth.points, keep, best), "shape"
    if truth is not None and truth.R is not None and rec.R is not None:
        out["rot_err_deg"] = rotation_error_deg(truth.R, rec.R)
    model = rec.fitted
    if model is not None:
        out["fit_px"] = pixel_rms(model, sequence.tracks)
    proj = _reprojection(sequence, rec)
    if proj is not None:
        out["reproj_px"] = pixel_rms(proj, sequence.tracks)
        if model is None:  # the method's own model is this perspective camera
            out["fit_px"], model = out["reproj_px"], proj
    target, unseen = sequence.tracks, 0  # of the pixel threshold scores, without image truth
    if truth is not None and truth.images is not None:
        mask = visible(truth.images, sequence.image_size, truth.points, truth.R, truth.t)
        target, outside = split_truth(truth.images, mask)
        unseen = int(np.count_nonzero(~mask.any(axis=0)))  # points never in the image
        if model is not None:  # NaN model entries: not reconstructed, not scored
            out["truth_px"] = pixel_rms(model, target)
            out["truth_px_outside"] = pixel_rms(model, outside)
            out["outside_entries"] = int(np.count_nonzero(np.isfinite(model[..., 0]) & ~mask))
    out["frame_coverage"] = (math.nan if model is None else
                             float(np.isfinite(model[..., 0]).any(axis=1).mean()))
    if errors is None:  # no 3-D truth: the visible image truth, else the tracks
        errors, unit, total = image_point_errors(model, target), "px", total - unseen
    out["completeness"], out["auc"] = (threshold_scores(errors, unit, total) if total > 0
                                       else (math.nan, math.nan))
    return out
