"""COLMAP's incremental mapper on the images themselves: the full-pipeline reference for a
sequence made from images (methods.colmap, mode `images`).

Such a sequence's meta names the COLMAP database its tracks were built from
(`colmap_database`: every image's SIFT keypoints, the matches and the verified two-view
geometries), the folder of its frames (`image_dir`) and their names in frame order
(`frame_names`). The mapper runs on a copy of that database, so it builds its own tracks
from all the verified matches, as COLMAP does on photos; the sequence's tracks only decide
where its result is scored:

- Intrinsics. With the sequence's K, the copy's cameras become one zero-skew PINHOLE camera
  K0 (frame 0's K without skew, its principal point moved into the image when outside, as
  methods.colmap.pinhole_view does) held fixed, and frame m's keypoints are moved by
  K0 K_m^-1 (an exact change of image coordinates that keeps the normalized ones, so the
  poses and points are those of the cameras K_m). Without K, each camera becomes a
  SIMPLE_PINHOLE camera whose focal length the mapper refines (starting from COLMAP's guess),
  principal point at the image centre; info `K` holds the result in the tracks' pixels.
- Pixels. The tracks may put the image corner elsewhere than COLMAP (whose keypoints put the
  top-left corner at (0, 0)): the shift (0, or +-0.5 px on both axes) is the one under which
  the tracks' entries are keypoints of their frames, found by lookup; fewer than 99% of the
  entries found under every shift raise InputError (the tracks are not this database's).
- Back to the tracks. Each observed entry (frame m, track n) is keypoint k of image m; a
  3-D point of COLMAP whose track holds (m, k) is a vote for track n. Track n gets the
  3-D point with the most votes when at least two of its entries vote for it (ties: the
  lower point id); the other tracks stay NaN rows (partial), listed in info.
"""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np
import pycolmap

from bench.types import DegenerateError, InputError, Sequence, perspective_projection
from methods import colmap_db

#: Pixel shifts tried between the tracks and COLMAP's keypoints (tracks = keypoints + shift).
SHIFTS = (0.0, -0.5, 0.5)
#: The share of observed entries that must be keypoints of their frame.
MIN_FOUND = 0.99
#: Coordinates equal to this (px) are the same keypoint (float32 keypoints of <= 1e5 px).
SAME = 1e-2


def source(sequence: Sequence) -> tuple[Path, Path, list[str]]:
    """The database, the image folder and the frame names a sequence was made from, or
    InputError saying what mode images needs."""
    meta = sequence.meta
    if not meta.get("colmap_database"):
        raise InputError(f"colmap mode=images needs a sequence made from images (dataset=images "
                         f"or a video: their meta names the COLMAP database); sequence "
                         f"{sequence.name!r} has none; use mode=mapper on tracks")
    db, images = Path(meta["colmap_database"]), Path(meta.get("image_dir") or "")
    names = list(meta.get("frame_names") or [])
    if not db.is_file():
        raise InputError(f"colmap mode=images: the sequence's COLMAP database {db} is missing; "
                         "make the sequence again")
    if len(names) != sequence.frames:
        raise InputError(f"colmap mode=images: the sequence has {sequence.frames} frames but "
                         f"its meta names {len(names)} frame_names")
    return db, images, names


def entry_keypoints(tracks: np.ndarray, keypoints: list[np.ndarray]
                    ) -> tuple[list[list[np.ndarray]], float]:
    """For frame m and track n, the indices of the keypoints of image m at the entry
    (several keypoints may share a place: SIFT gives one per orientation), as lists
    [m][n]; and the shift tracks - keypoints found (SHIFTS). InputError when fewer than
    MIN_FOUND of the entries are keypoints under every shift."""
    from scipy.spatial import cKDTree  # here: 0.1 s of imports that only images need

    observed = np.isfinite(tracks[..., 0])
    trees = [cKDTree(k) for k in keypoints]
    best = None
    for shift in SHIFTS:
        found = []
        for m, tree in enumerate(trees):
            at = tracks[m, observed[m]] - shift
            found.append(tree.query_ball_point(at, SAME) if len(at) else [])
        share = sum(1 for f in found for hits in f if hits) / max(1, int(observed.sum()))
        if best is None or share > best[0]:
            best = (share, shift, found)
    share, shift, found = best
    if share < MIN_FOUND:
        raise InputError(f"colmap mode=images: only {share:.0%} of the tracks' entries are "
                         f"keypoints of the sequence's COLMAP database (at least "
                         f"{MIN_FOUND:.0%} needed): the tracks were not made from it")
    out = []
    for m in range(len(trees)):
        row = [np.empty(0, int)] * tracks.shape[1]
        for n, hits in zip(np.flatnonzero(observed[m]), found[m]):
            row[n] = np.asarray(hits, int)
        out.append(row)
    return out, shift


def common_pinhole(Ks: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """K0 (3, 3), zero skew, principal point in the image (else its centre), and the maps
    A (M, 3, 3) = K0 K_m^-1 of every frame."""
    K0 = Ks[0].copy()
    K0[0, 1] = 0.0
    if (K0[:2, 2] < 0).any() or K0[0, 2] > size[0] or K0[1, 2] > size[1]:
        K0[:2, 2] = np.array(size, float) / 2
    return K0, K0 @ np.linalg.inv(Ks)


def prepare_database(folder: Path, sequence: Sequence, db: Path, names: list[str],
                     shift: float) -> tuple[dict, np.ndarray | None]:
    """The database copied into `folder` with its cameras and keypoints set (module
    docstring); returns the frame of every image id and K0 (None: estimated)."""
    copy = folder / "database.db"
    shutil.copyfile(db, copy)
    Ks = sequence.intrinsics()
    with pycolmap.Database.open(copy) as d:
        images = {img.name: img for img in d.read_all_images()}
        missing = [n for n in names if n not in images]
        if missing:
            raise InputError(f"colmap mode=images: frame {missing[0]!r} is not an image of the "
                             f"sequence's COLMAP database")
        frame_of = {images[n].image_id: m for m, n in enumerate(names)}
        cameras = d.read_all_cameras()
        size = (cameras[0].width, cameras[0].height)
        K0 = None
        if Ks is not None:
            K0, A = common_pinhole(Ks, size)
            for m, name in enumerate(names):
                kp = d.read_keypoints(images[name].image_id).copy()
                xy = kp[:, :2].astype(np.float64) + shift  # in the tracks' pixels
                kp[:, :2] = xy @ A[m, :2, :2].T + A[m, :2, 2] - shift
                d.update_keypoints(images[name].image_id, kp.astype(np.float32))
        for cam in cameras:
            if K0 is not None:
                cam.model = "PINHOLE"
                cam.params = [K0[0, 0], K0[1, 1], K0[0, 2] - shift, K0[1, 2] - shift]
                cam.has_prior_focal_length = True
            else:
                focal = cam.mean_focal_length()
                cam.model = "SIMPLE_PINHOLE"
                cam.params = [focal, cam.width / 2, cam.height / 2]
            d.update_camera(cam)
    return frame_of, K0


def run(sequence: Sequence, *, seed: int, min_inliers: int) -> tuple:
    """The mapper from `seed` on the images: R (M, 3, 3), t (M, 3), points (N, 3) on the
    tracks, K (M, 3, 3) in the tracks' pixels, and info."""
    db, image_dir, names = source(sequence)
    with pycolmap.Database.open(db) as d:
        ids = {img.name: img.image_id for img in d.read_all_images()}
        keypoints = [d.read_keypoints(ids[n])[:, :2].astype(np.float64) if n in ids
                     else np.empty((0, 2)) for n in names]
    entries, shift = entry_keypoints(sequence.tracks, keypoints)
    with tempfile.TemporaryDirectory(prefix="colmap-images-") as tmp:
        folder = Path(tmp)
        frame_of, K0 = prepare_database(folder, sequence, db, names, shift)
        options = colmap_db.mapper_options(seed, min_inliers)
        if K0 is None:
            options.ba_refine_focal_length = True
            options.mapper.abs_pose_refine_focal_length = True
        out = folder / "sparse"
        out.mkdir()
        models = pycolmap.incremental_mapping(folder / "database.db", image_dir, out, options)
        usable = [r for r in models.values() if r.num_reg_images() >= 2 and r.num_points3D() >= 3]
        if not usable:
            raise DegenerateError(f"COLMAP's mapper made {len(models)} reconstructions of the "
                                  "images, none with 2 frames and 3 points")
        rec = max(usable, key=lambda r: (r.num_reg_images(), r.num_points3D()))
        return read(rec, sequence, frame_of, entries, shift, K0, len(models))


def read(rec: pycolmap.Reconstruction, sequence: Sequence, frame_of: dict, entries: list,
         shift: float, K0: np.ndarray | None, models: int) -> tuple:
    """Poses per frame, the points on the tracks (module docstring) and the intrinsics."""
    M, N = sequence.frames, sequence.points
    R, t = np.full((M, 3, 3), np.nan), np.full((M, 3), np.nan)
    K = np.full((M, 3, 3), np.nan) if K0 is None else sequence.intrinsics().copy()
    votes = [dict() for _ in range(N)]
    for image_id, img in rec.images.items():
        if not img.has_pose or image_id not in frame_of:
            continue
        m = frame_of[image_id]
        pose = img.cam_from_world().matrix()
        R[m], t[m] = pose[:, :3], pose[:, 3]
        if K0 is None:
            K[m] = rec.cameras[img.camera_id].calibration_matrix()
            K[m, :2, 2] += shift
        point_of = {k: p.point3D_id for k, p in enumerate(img.points2D) if p.has_point3D()}
        for n, hits in enumerate(entries[m]):
            ids = {point_of[k] for k in hits.tolist() if k in point_of}
            for pid in ids:
                votes[n][pid] = votes[n].get(pid, 0) + 1
    X = np.full((N, 3), np.nan)
    for n, v in enumerate(votes):
        if v:
            pid, count = min(v.items(), key=lambda item: (-item[1], item[0]))
            if count >= 2:
                X[n] = rec.points3D[pid].xyz
    if K0 is None and np.isnan(K).any():  # unregistered frames: their camera's first value
        K[np.isnan(K[:, 0, 0])] = K[np.flatnonzero(~np.isnan(K[:, 0, 0]))[0]]
    fitted = perspective_projection(X, R, t, K)
    info = dict(models=models, colmap_points=int(rec.num_points3D()),
                colmap_reproj_px=float(rec.compute_mean_reprojection_error()),
                pixel_shift=shift, intrinsics="given" if K0 is not None else "estimated",
                K=K.tolist())
    return R, t, X, fitted, info
