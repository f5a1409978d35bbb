"""The COLMAP database of an image sequence: SIFT extraction, matching and geometric
verification by pycolmap (CPU), and reading back keypoints and verified matches.

pycolmap is imported here only (it takes a quarter of a second). One camera (PINHOLE) is
shared by all the frames, as the incremental mapper expects of one video.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from tqdm import tqdm


def _quiet():
    import pycolmap

    pycolmap.logging.minloglevel = 2  # warnings and errors only
    pycolmap.logging.logtostderr = True  # no log files in the temporary folder
    return pycolmap


def extract(database: Path, image_dir: Path, names: list[str], max_features: int,
            progress: bool | None) -> None:
    """SIFT keypoints and descriptors of every frame into `database`, as many frames a call
    as there are cores (they are extracted in parallel; the progress bar moves per call)."""
    pycolmap = _quiet()
    options = pycolmap.FeatureExtractionOptions()
    options.num_threads = os.cpu_count() or 1
    options.sift.max_num_features = max_features
    with tqdm(total=len(names), desc="extract", unit="frame", leave=False,
              disable=None if progress is None else not progress) as bar:
        for start in range(0, len(names), options.num_threads):
            chunk = names[start:start + options.num_threads]
            reader = pycolmap.ImageReaderOptions()
            reader.camera_model = "PINHOLE"
            if start:
                reader.existing_camera_id = 1
            pycolmap.extract_features(str(database), str(image_dir), image_names=chunk,
                                      camera_mode=pycolmap.CameraMode.SINGLE,
                                      reader_options=reader, extraction_options=options,
                                      device=pycolmap.Device.cpu)
            bar.update(len(chunk))


def pairs(count: int, matching: str, overlap: int) -> list[list[tuple[int, int]]]:
    """The frame pairs to match, grouped by their first frame: each frame with the `overlap`
    next ones (sequential) or with every later one (exhaustive)."""
    reach = count if matching == "exhaustive" else overlap
    return [[(i, j) for j in range(i + 1, min(i + 1 + reach, count))] for i in range(count - 1)]


def match(database: Path, names: list[str], matching: str, overlap: int, seed: int,
          progress: bool | None) -> None:
    """Match the pairs (see `pairs`) and verify them, a frame's pairs per call."""
    pycolmap = _quiet()
    options = pycolmap.FeatureMatchingOptions()
    options.num_threads = os.cpu_count() or 1
    verify = pycolmap.TwoViewGeometryOptions()
    verify.ransac.random_seed = seed
    listing = database.with_name("pairs.txt")
    for group in tqdm(pairs(len(names), matching, overlap), desc="match", unit="frame",
                      leave=False, disable=None if progress is None else not progress):
        listing.write_text("".join(f"{names[a]} {names[b]}\n" for a, b in group))
        pycolmap.match_image_pairs(
            str(database), matching_options=options,
            pairing_options=pycolmap.ImportedPairingOptions(match_list_path=str(listing)),
            verification_options=verify, device=pycolmap.Device.cpu)
    listing.unlink(missing_ok=True)


def read(database: Path, names: list[str], seed: int) -> tuple[list[np.ndarray], dict, dict]:
    """Keypoints (per frame in the order of `names`, (K, 2) pixels), the verified matches
    {(a, b): (K, 2) keypoint indices} of frame pairs a < b, and the fundamental matrices
    {(a, b): F} (x_b^T F x_a = 0) of the pairs verified with one; when none is (every pair
    planar or panoramic: a homography explains most matches), F estimated (LO-RANSAC, seeded)
    from the verified matches of each pair."""
    pycolmap = _quiet()
    general = (pycolmap.TwoViewGeometryConfiguration.UNCALIBRATED,
               pycolmap.TwoViewGeometryConfiguration.CALIBRATED)
    with pycolmap.Database.open(str(database)) as db:
        frame = {im.image_id: names.index(im.name) for im in db.read_all_images()}
        order = sorted(frame, key=frame.get)
        keypoints = [db.read_keypoints(i)[:, :2].astype(np.float64) for i in order]
        pair_ids, geometries = db.read_two_view_geometries()
    matches, fundamentals = {}, {}
    for pair_id, geometry in zip(pair_ids, geometries):
        a, b = (frame[i] for i in pycolmap.pair_id_to_image_pair(pair_id))
        inliers = np.asarray(geometry.inlier_matches, dtype=np.int64).reshape(-1, 2)
        if not len(inliers):
            continue
        F = None if geometry.F is None else np.asarray(geometry.F, dtype=np.float64)
        if a > b:  # F: x_2^T F x_1 = 0 for image ids 1 < 2
            a, b, inliers = b, a, inliers[:, ::-1]
            F = None if F is None else F.T
        matches[a, b] = inliers
        if geometry.config in general:
            fundamentals[a, b] = F
    if not fundamentals:
        ransac = pycolmap.RANSACOptions()
        ransac.random_seed = seed
        for (a, b), pairs in matches.items():
            found = pycolmap.estimate_fundamental_matrix(
                keypoints[a][pairs[:, 0]], keypoints[b][pairs[:, 1]], ransac)
            if found is not None:
                fundamentals[a, b] = np.asarray(found["F"], dtype=np.float64)
    return keypoints, matches, fundamentals
