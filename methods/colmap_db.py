"""COLMAP's mappers run on tracks alone (no images): the database, the incremental or
global mapper, and the coverage step's triangulation (COLMAP's own triangulator).

The database (in a temporary folder, removed even when the run fails) holds the cameras
of methods.colmap_ba.make_cameras, one image per frame, the observed track entries as
keypoints (missing entries are not written: keypoint indices are remapped, see
methods.colmap_ba), and for every chosen frame pair the tracks seen in both as matches.

Two-view geometry, `verify`:
- True: COLMAP's own geometric verification (RANSAC on E / F / H, 4 px threshold) decides
  the inlier matches and the pair's configuration. It rejects bad tracks and flags planar
  or pure-rotation pairs, as COLMAP does on real images; it costs a RANSAC per pair and
  can reject pairs with few shared tracks or very narrow baselines.
- False: every shared track is written as an inlier of a CALIBRATED pair. Faster and
  independent of RANSAC, but trusts the tracks: outliers reach the mapper, whose own
  RANSAC (initial pair, absolute pose) and filters must catch them.

Narrow baselines: the mapper needs an initial pair with a triangulation angle of about
16 degrees (`init_min_tri_angle`) and drops points whose angle is under 1.5 degrees. With
matches between adjacent frames only (`pairs: 1`) and a small rotation per frame, no pair
qualifies and the mapper fails (no reconstruction, DegenerateError) or registers a part;
matching all pairs (the default) lets it start from distant frames.
"""
from __future__ import annotations

import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pycolmap

from bench.types import DegenerateError, Sequence
from methods.colmap_ba import keypoint_index, keypoint_tracks, make_cameras


def frame_pairs(frames: int, pairs: str | int) -> list[tuple[int, int]]:
    """Frame pairs (a, b), a < b: all of them, or those with b - a <= window `pairs`."""
    window = frames if pairs == "all" else int(pairs)
    return [(a, b) for a in range(frames) for b in range(a + 1, min(a + window, frames - 1) + 1)]


def write_database(path: Path, sequence: Sequence, pairs: str | int, verify: bool) -> None:
    """Cameras, images, keypoints, matches and (unless `verify`) two-view geometries."""
    observed = sequence.observed()
    kp, idx = keypoint_tracks(observed), keypoint_index(observed)
    cams, cam_of = make_cameras(sequence)
    with pycolmap.Database.open(path) as db:
        for cam in cams:
            db.write_camera(cam, use_camera_id=True)
        for m in range(sequence.frames):
            db.write_image(pycolmap.Image(name=f"frame{m:05d}", camera_id=int(cam_of[m]),
                                          image_id=m + 1), use_image_id=True)
            db.write_keypoints(m + 1, sequence.tracks[m, kp[m]].astype(np.float32))
        for a, b in frame_pairs(sequence.frames, pairs):
            shared = observed[a] & observed[b]
            if not shared.any():
                continue
            matches = np.c_[idx[a, shared], idx[b, shared]].astype(np.uint32)
            db.write_matches(a + 1, b + 1, matches)
            if not verify:
                geometry = pycolmap.TwoViewGeometry()
                geometry.config = pycolmap.TwoViewGeometryConfiguration.CALIBRATED
                geometry.inlier_matches = matches
                db.write_two_view_geometry(a + 1, b + 1, geometry)


def mapper_options(seed: int, min_inliers: int) -> pycolmap.IncrementalPipelineOptions:
    """Incremental mapping with the intrinsics fixed, one thread, fixed seeds.

    COLMAP's inlier minima (100 for the initial pair, 30 per registered image, 15 matches
    per pair) are made for thousands of SIFT features; with tens of tracks they are all
    set to `min_inliers`."""
    o = pycolmap.IncrementalPipelineOptions()
    o.num_threads = 1
    o.random_seed = seed
    o.extract_colors = False
    o.min_num_matches = min_inliers
    o.min_model_size = 3
    o.ba_refine_focal_length = False
    o.ba_refine_principal_point = False
    o.ba_refine_extra_params = False
    o.mapper.init_min_num_inliers = min_inliers
    o.mapper.abs_pose_min_num_inliers = min_inliers
    o.mapper.abs_pose_refine_focal_length = False
    o.mapper.abs_pose_refine_extra_params = False
    o.mapper.num_threads = 1
    o.mapper.random_seed = seed
    o.triangulation.random_seed = seed
    return o


def global_options(seed: int, min_inliers: int) -> pycolmap.GlobalPipelineOptions:
    """COLMAP's global mapper (GLOMAP) with the intrinsics fixed, one thread, on the CPU,
    fixed seeds; `min_inliers` as for the incremental mapper."""
    o = pycolmap.GlobalPipelineOptions()
    o.num_threads = o.mapper.num_threads = 1
    o.random_seed = o.mapper.random_seed = seed
    o.min_num_matches = min_inliers
    o.min_model_size = 3
    o.mapper.rotation_averaging.random_seed = seed
    o.mapper.global_positioning.random_seed = seed
    o.mapper.global_positioning.use_gpu = False
    o.mapper.retriangulation.random_seed = seed
    ba = o.mapper.bundle_adjustment
    ba.refine_focal_length = ba.refine_principal_point = ba.refine_extra_params = False
    ba.ceres.use_gpu = False
    return o


def relaxed_options(seed: int, min_inliers: int, min_angle: float
                    ) -> pycolmap.IncrementalPipelineOptions:
    """The mapper's options with the triangulator relaxed for the coverage step: two-view
    tracks kept (COLMAP ignores them by default) and `min_angle` degrees, instead of 1.5,
    as the least triangulation angle at creation and in the filters. The reprojection
    thresholds stay COLMAP's (4 px)."""
    o = mapper_options(seed, min_inliers)
    o.triangulation.ignore_two_view_tracks = False
    o.triangulation.min_angle = min_angle
    o.mapper.filter_min_tri_angle = min_angle
    return o


@contextmanager
def errors_only() -> Iterator[None]:
    """COLMAP's log at error level inside the block (the images are absent by design)."""
    level, pycolmap.logging.minloglevel = pycolmap.logging.minloglevel, 2
    try:
        yield
    finally:
        pycolmap.logging.minloglevel = level


@contextmanager
def database(sequence: Sequence, *, pairs: str | int, verify: bool, min_inliers: int,
             seed: int) -> Iterator[Path]:
    """A temporary folder (removed even when a run fails) with the sequence's database,
    verified by COLMAP's RANSAC when `verify` (seeded by `seed`), and an empty images/."""
    with tempfile.TemporaryDirectory(prefix="colmap-") as tmp:
        folder = Path(tmp)
        (folder / "images").mkdir()
        write_database(folder / "database.db", sequence, pairs, verify)
        if verify:
            geometry = pycolmap.TwoViewGeometryOptions()
            geometry.min_num_inliers = min_inliers
            geometry.ransac.random_seed = seed
            geometry.ransac.num_threads = 1
            pycolmap.geometric_verification(
                folder / "database.db", pycolmap.GeometricVerifierOptions(num_threads=1),
                pycolmap.ExistingMatchedPairingOptions(), geometry)
        yield folder


def run_mapper(folder: Path, *, mode: str, min_inliers: int, seed: int, hint: str = ""
               ) -> tuple[pycolmap.Reconstruction, int]:
    """COLMAP's incremental (mode "mapper") or global (mode "global") mapper on the
    database in `folder`: the largest of its reconstructions and how many it made."""
    out = Path(tempfile.mkdtemp(prefix=f"{mode}-{seed}-", dir=folder))
    args = (folder / "database.db", folder / "images", out)
    if mode == "global":
        with errors_only():  # it warns once per frame that the image file cannot be read
            models = pycolmap.global_mapping(*args, global_options(seed, min_inliers))
    else:
        models = pycolmap.incremental_mapping(*args, mapper_options(seed, min_inliers))
    # With narrow baselines the mapper may register frames but filter every point out.
    usable = [r for r in models.values() if r.num_reg_images() >= 2 and r.num_points3D() >= 3]
    if not usable:
        name = "global mapper" if mode == "global" else "mapper"
        raise DegenerateError(f"COLMAP's {name} made {len(models)} reconstructions, none with "
                              "2 frames and 3 points (baselines too narrow: points under 1.5 "
                              f"degrees of triangulation angle are dropped, or too few shared "
                              f"tracks{hint})")
    return max(usable, key=lambda r: (r.num_reg_images(), r.num_points3D())), len(models)


def triangulate_rest(folder: Path, rec: pycolmap.Reconstruction, *, min_inliers: int,
                     seed: int, min_angle: float) -> pycolmap.Reconstruction:
    """The coverage step: COLMAP's own triangulator (relaxed_options) adds, with the poses
    of `rec` fixed, the database's tracks that `rec` left out; its points are kept."""
    out = Path(tempfile.mkdtemp(prefix=f"triangulated-{seed}-", dir=folder))
    with errors_only():  # it warns once per frame that the image file cannot be read
        return pycolmap.triangulate_points(rec, folder / "database.db", folder / "images", out,
                                           clear_points=False,
                                           options=relaxed_options(seed, min_inliers, min_angle))
