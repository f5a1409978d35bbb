"""Perspective bundle adjustment with pycolmap, and the conversions between the harness's
arrays and a pycolmap.Reconstruction (used by methods.colmap and methods.colmap_db).

Keypoints: only observed entries become COLMAP keypoints. Keypoint k of frame m is track
`keypoint_tracks(observed)[m][k]`; the inverse map is `keypoint_index(observed)[m, n]`.
Image ids are frame index + 1; with one shared K the camera id is 1, with per-frame K
(M, 3, 3) frame m has camera m + 1.

The cost minimised is the plain (non-robust) sum of squared reprojection errors, i.e. the
maximum-likelihood estimate under Gaussian pixel noise; it is reported as the RMS over
observed coordinates (the definition of bench.scoring's pixel scores).
"""
from __future__ import annotations

import math

import numpy as np
import pycolmap

from bench.types import DegenerateError, InputError, Sequence


def keypoint_tracks(observed: np.ndarray) -> list[np.ndarray]:
    """observed: (M, N) bool -> per frame, the track ids of its keypoints, in order."""
    return [np.flatnonzero(o) for o in observed]


def keypoint_index(observed: np.ndarray) -> np.ndarray:
    """observed: (M, N) bool -> (M, N) int: keypoint index of track n in frame m (-1 if unseen)."""
    return np.where(observed, np.cumsum(observed, axis=1) - 1, -1)


def make_cameras(sequence: Sequence) -> tuple[list[pycolmap.Camera], np.ndarray]:
    """COLMAP cameras for the sequence's K and the camera id (M,) of every frame.

    SIMPLE_PINHOLE when fx == fy, else PINHOLE; COLMAP has no skew, so K with skew is
    refused. The image size (which COLMAP uses only for sanity checks and its visibility
    pyramid) is taken as twice the principal point, grown to cover every observation.
    """
    Ks = sequence.intrinsics()
    shared = np.ndim(sequence.K) == 2
    Ks = Ks[:1] if shared else Ks
    if np.any(Ks[:, 0, 1] != 0):
        raise InputError("K: has skew K[0, 1] != 0; COLMAP's pinhole models have none")
    far = np.nanmax(sequence.tracks, axis=(0, 1))
    cams = []
    for i, K in enumerate(Ks):
        fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
        width = int(math.ceil(max(2 * cx, far[0] + 1, 1)))
        height = int(math.ceil(max(2 * cy, far[1] + 1, 1)))
        model, params = (("SIMPLE_PINHOLE", [fx, cx, cy]) if fx == fy
                         else ("PINHOLE", [fx, fy, cx, cy]))
        cam = pycolmap.Camera(model=model, width=width, height=height, params=params,
                              camera_id=i + 1)
        cam.has_prior_focal_length = True
        cams.append(cam)
    cam_of = np.ones(sequence.frames, int) if shared else np.arange(1, sequence.frames + 1)
    return cams, cam_of


def build_reconstruction(sequence: Sequence, R: np.ndarray, t: np.ndarray,
                         points: np.ndarray) -> pycolmap.Reconstruction:
    """A pycolmap.Reconstruction of the frames with finite poses R (M,3,3), t (M,3) and the
    finite points (N,3) seen in at least two of those frames, observed at `sequence.tracks`."""
    return _build(sequence, R, t, points)[0]


def _build(sequence: Sequence, R: np.ndarray, t: np.ndarray, points: np.ndarray
           ) -> tuple[pycolmap.Reconstruction, dict[int, int]]:
    """build_reconstruction, and the track id of each of its 3-D points {point3D id: n}."""
    observed = sequence.observed()
    kp, idx = keypoint_tracks(observed), keypoint_index(observed)
    cams, cam_of = make_cameras(sequence)
    rec = pycolmap.Reconstruction()
    for cam in cams:
        rec.add_camera_with_trivial_rig(cam)
    posed = np.isfinite(R).all(axis=(1, 2)) & np.isfinite(t).all(axis=1)
    poses = np.concatenate([R, t[:, :, None]], axis=2)
    for m in np.flatnonzero(posed):
        img = pycolmap.Image(name=f"frame{m:05d}", keypoints=sequence.tracks[m, kp[m]],
                             camera_id=int(cam_of[m]), image_id=int(m) + 1)
        rec.add_image_with_trivial_frame(img, pycolmap.Rigid3d(poses[m]))
    seen = observed & posed[:, None]
    used = np.flatnonzero(np.isfinite(points).all(axis=1) & (seen.sum(axis=0) >= 2))
    # every track's (frame, keypoint) elements at once, point by point, frames in order
    n_of, frame = np.nonzero(seen[:, used].T)
    images, keys = (frame + 1).tolist(), idx[frame, used[n_of]].tolist()
    ends = np.cumsum(seen[:, used].sum(axis=0)).tolist()
    track_of, start = {}, 0
    for n, end in zip(used.tolist(), ends):
        track = pycolmap.Track()
        for image_id, k in zip(images[start:end], keys[start:end]):
            track.add_element(image_id, k)
        track_of[rec.add_point3D(points[n], track)] = n
        start = end
    return rec, track_of


def read_reconstruction(rec: pycolmap.Reconstruction, observed: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """R (M,3,3), t (M,3), points (N,3) of `rec`, NaN for unregistered frames and for tracks
    without a 3-D point. If COLMAP split a track into several 3-D points, the one with the
    most observations is kept."""
    M, N = observed.shape
    kp = keypoint_tracks(observed)
    R, t = read_poses(rec, M)
    points, length = np.full((N, 3), np.nan), np.zeros(N, int)
    for p3 in rec.points3D.values():
        ns = [int(kp[el.image_id - 1][el.point2D_idx]) for el in p3.track.elements]
        n = max(set(ns), key=ns.count)  # one track id by construction of the matches
        if len(ns) > length[n]:
            points[n], length[n] = p3.xyz, len(ns)
    return R, t, points


def read_poses(rec: pycolmap.Reconstruction, frames: int) -> tuple[np.ndarray, np.ndarray]:
    """R (M,3,3), t (M,3) of the posed images of `rec` (image id m + 1 is frame m), NaN
    for the others."""
    R, t = np.full((frames, 3, 3), np.nan), np.full((frames, 3), np.nan)
    for image_id, image in rec.images.items():
        if image.has_pose:
            pose = image.cam_from_world().matrix()
            R[image_id - 1], t[image_id - 1] = pose[:, :3], pose[:, 3]
    return R, t


def check_determined(sequence: Sequence, R: np.ndarray, t: np.ndarray,
                     points: np.ndarray) -> None:
    """Raise DegenerateError when the start cannot determine a shape: the posed frames
    share one camera centre (no baseline, depths undetermined), or the observations of the
    distinct tracks are fewer than the unknowns (6 per frame + 3 per point - 7 of gauge)."""
    posed = np.isfinite(R).all(axis=(1, 2)) & np.isfinite(t).all(axis=1)
    seen = sequence.observed()[posed]
    used = np.isfinite(points).all(axis=1) & (seen.sum(axis=0) >= 2)
    centres = -np.einsum("mji,mj->mi", R[posed], t[posed])
    depth = np.linalg.norm(points[used][None] - centres[:, None], axis=2).mean()
    if np.linalg.norm(centres - centres[0], axis=1).max() <= 1e-9 * depth:
        raise DegenerateError("bundle adjustment: all frames share one camera centre (no "
                              "baseline); the depths of the points are undetermined")
    # Identical tracks (coincident points) count once.
    columns = np.where(seen[..., None], sequence.tracks[posed], np.inf)[:, used]
    distinct = np.unique(columns.transpose(1, 0, 2).reshape(int(used.sum()), -1), axis=0)
    observations = int(np.isfinite(distinct).sum())  # two per observed entry
    unknowns = 6 * int(posed.sum()) + 3 * len(distinct) - 7
    if observations < unknowns:
        raise DegenerateError(f"bundle adjustment: {observations // 2} observations of "
                              f"{len(distinct)} distinct tracks in {int(posed.sum())} frames "
                              f"cannot determine {unknowns} unknowns")


def bundle_adjust(sequence: Sequence, R: np.ndarray, t: np.ndarray, points: np.ndarray, *,
                  max_iterations: int, tolerance: float, poses: bool = True
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """Bundle adjustment of poses R (M,3,3), t (M,3) and points (N,3) with the intrinsics
    held fixed, the gauge fixed by COLMAP's TWO_CAMS_FROM_WORLD (first pose and the scale
    of the second), Ceres single-threaded; with `poses` false the poses are held too (each
    point is then triangulated on its own). NaN frames and points stay out and stay NaN.

    Returns R, t, points and info: cost_before, cost_after (RMS px), iterations, converged.
    """
    rec, track_of = _build(sequence, R, t, points)
    if rec.num_reg_images() < 2 or rec.num_points3D() < 3:
        raise DegenerateError(f"bundle adjustment: {rec.num_reg_images()} posed frames and "
                              f"{rec.num_points3D()} points seen twice; at least 2 and 3 needed")
    check_determined(sequence, R, t, points)
    options = pycolmap.BundleAdjustmentOptions(
        refine_focal_length=False, refine_principal_point=False, refine_extra_params=False)
    options.print_summary = False
    options.refine_rig_from_world = poses
    solver = options.ceres.solver_options
    solver.num_threads = 1
    solver.max_num_iterations = max_iterations
    solver.function_tolerance = solver.gradient_tolerance = solver.parameter_tolerance = tolerance
    config = pycolmap.BundleAdjustmentConfig()
    for image_id in rec.reg_image_ids():
        config.add_image(image_id)
    for camera_id in rec.cameras:
        config.set_constant_cam_intrinsics(camera_id)
    if poses:
        config.fix_gauge(pycolmap.BundleAdjustmentGauge.TWO_CAMS_FROM_WORLD)
    summary = pycolmap.create_default_bundle_adjuster(options, config, rec).solve()
    ceres = summary.ceres_summary
    # The adjustment keeps every track: read the points by id (read_reconstruction would
    # find each one's track again from its elements).
    R1, t1 = read_poses(rec, sequence.frames)
    X1 = np.full((sequence.points, 3), np.nan)
    for point_id, n in track_of.items():
        X1[n] = rec.point3D(point_id).xyz
    info = dict(
        cost_before=math.sqrt(2 * ceres.initial_cost / summary.num_residuals),
        cost_after=math.sqrt(2 * ceres.final_cost / summary.num_residuals),
        iterations=int(ceres.num_successful_steps + ceres.num_unsuccessful_steps),
        converged=summary.termination_type == pycolmap.BundleAdjustmentTerminationType.CONVERGENCE,
    )
    return R1, t1, X1, info


def undetermined(sequence: Sequence, R: np.ndarray, t: np.ndarray, points: np.ndarray,
                 min_angle: float) -> np.ndarray:
    """(N,) bool: the finite points whose depth the posed frames that see them do not
    determine: behind one of those frames (a non-positive depth), or seen under a largest
    triangulation angle (between the rays from two camera centres) under `min_angle` degrees."""
    posed = np.isfinite(R).all(axis=(1, 2)) & np.isfinite(t).all(axis=1)
    seen = sequence.observed() & posed[:, None] & np.isfinite(points).all(axis=1)
    R, t = R[posed], t[posed]
    seen = seen[posed]
    X = np.nan_to_num(points)
    depth = np.einsum("mj,nj->mn", R[:, 2], X) + t[:, None, 2]
    behind = (seen & (depth <= 0)).any(axis=0)
    centres = -np.einsum("mji,mj->mi", R, t)
    rays = X[None] - centres[:, None]  # (M, N, 3)
    rays /= np.linalg.norm(rays, axis=2, keepdims=True)
    cos = np.einsum("anj,bnj->nab", rays, rays)  # (N, M, M)
    pair = seen.T[:, :, None] & seen.T[:, None, :]
    largest = np.degrees(np.arccos(np.clip(np.where(pair, cos, 1.0), -1, 1))).max(axis=(1, 2))
    return seen.any(axis=0) & (behind | (largest < min_angle))
