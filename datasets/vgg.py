"""The Oxford VGG multi-view format (Model House, Merton College I) and its cameras.

Files of one sequence (names per `Layout`): per view a 3x4 camera `P` and a `corners`
file (x y pixels per line; top-left pixel centre (0, 0), x right, y down: the corners
match P's projections directly, with no half-pixel shift); one `nview-corners` file, a row
per 3-D point and a column per view holding the 0-based index of the point's corner in
that view, `*` where the view does not see it; one `p3d` file of 3-D points (x y z per
line), row n the preimage of row n of `nview-corners`.

Cameras: P = lambda K [R | t] is split by RQ decomposition into K with positive focal
lengths (K[2, 2] = 1), and the sign of lambda is the one that puts the points in front
(Hartley-Zisserman 2003, Sect. 6.2.4). The Model House cameras then have det R = -1: its
world frame is a mirror image of a right-handed camera frame. The loader reflects the world,
X -> D X, R -> R D with D = diag(1, 1, -1), which leaves every projection unchanged and
gives proper rotations, so a correct reconstruction matches the truth without a mirror.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.linalg

from bench.types import InputError, Sequence, Truth
from datasets.matrix import check_columns, read_numbers, read_rows, token_text

#: The world reflection applied when the data's frame is left-handed.
REFLECTION = np.diag([1.0, 1.0, -1.0])


@dataclass(frozen=True)
class Layout:
    """File names of one sequence; `{}` is the view number, counted from `first`."""

    cameras: str
    corners: str
    matches: str
    points: str
    first: int


HOUSE = Layout("house.{:03d}.P", "house.{:03d}.corners", "house.nview-corners", "house.p3d", 0)
MERTON = Layout("2D/{:03d}.P", "2D/{:03d}.corners", "2D/nview-corners", "3D/p3d", 1)


def read_matches(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Corner indices (N, V), -1 where missing, and the file line number of each row (N,)."""
    path = Path(path)
    rows = read_rows(path)
    if not rows:
        raise InputError(f"{path}: the file holds no matches")
    views = len(rows[0][1])
    index = np.empty((len(rows), views), dtype=np.int64)
    for r, (line, tokens) in enumerate(rows):
        check_columns(path, line, tokens, views)
        for v, tok in enumerate(tokens):
            if tok == "*":
                index[r, v] = -1
            elif tok.isascii() and tok.isdigit() and len(tok) < 19:  # fits in int64
                index[r, v] = int(tok)
            else:
                raise InputError(f"{path}:{line}: {token_text(tok)} in column {v + 1} is not a "
                                 "corner index (a non-negative integer, or * for missing)")
    return index, np.array([line for line, _ in rows])


def read_camera(path: str | Path) -> np.ndarray:
    """A 3x4 camera matrix P from a text file of 3 lines of 4 numbers."""
    P, _ = read_numbers(path, 4)
    if P.shape != (3, 4):
        raise InputError(f"{path}: expected 3 rows of a 3x4 camera matrix, found {len(P)}")
    return P


def decompose_camera(P: np.ndarray, points: np.ndarray, path: str | Path = "P"
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """K (3, 3), R (3, 3), t (3,) with P ~ K [R | t], K[2, 2] = 1, positive focal lengths
    and the points (n, 3) in front (depth > 0). det R may be -1 (a left-handed world)."""
    scale = np.linalg.norm(P)  # P's scale is free: divide it out to avoid overflow
    if not 0 < scale < np.inf or abs(np.linalg.det(P[:, :3] / scale)) <= 1e-12:
        raise InputError(f"{path}: the left 3x3 block of the camera matrix is singular")
    K, R = scipy.linalg.rq(P[:, :3] / scale)
    S = np.diag(np.sign(np.diag(K)))  # K S S R = K R, with S K's diagonal made positive
    K, R = K @ S, S @ R
    t = np.linalg.solve(K, P[:, 3] / scale)
    K = K / K[2, 2]  # P = K[2, 2] * K_normalized [R | t]: t keeps its scale
    depth = points @ R[2] + t[2]
    if (depth < 0).sum() > len(depth) / 2:  # P and -P are one camera: keep points in front
        R, t, depth = -R, -t, -depth
    if (depth <= 0).any():
        raise InputError(f"{path}: {int((depth <= 0).sum())} of the {len(depth)} points seen "
                         "in this view lie behind the camera")
    return K, R, t


def metric_cameras(cameras: np.ndarray, points: np.ndarray, seen: np.ndarray, paths: list,
                   where: str | Path) -> tuple:
    """K (V, 3, 3), R (V, 3, 3), t (V, 3), points (N, 3) and whether the world was
    reflected, from cameras P (V, 3, 4) and the points (N, 3) seen (V, N) in each view:
    each P by `decompose_camera`, then one world reflection when the frame is left-handed
    (see the module docstring). `paths` (V,) and `where` name the files in errors."""
    V = len(cameras)
    K, R, t = np.empty((V, 3, 3)), np.empty((V, 3, 3)), np.empty((V, 3))
    for v in range(V):
        K[v], R[v], t[v] = decompose_camera(cameras[v], points[seen[v]], paths[v])
    handed = np.sign(np.linalg.det(R))
    if not (handed == handed[0]).all():
        raise InputError(f"{where}: the cameras disagree on the handedness of the world frame "
                         "(det R is +1 for some views and -1 for others)")
    reflected = bool(handed[0] < 0)
    if reflected:
        points, R = points @ REFLECTION, R @ REFLECTION
    return K, R, t, points, reflected


def triangulate(cameras: np.ndarray, tracks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, 3) by linear triangulation (Hartley-Zisserman 2003, Sect. 12.2, each row
    of the DLT system scaled to unit length) of tracks (V, N, 2), NaN where unseen, with
    cameras P (V, 3, 4); and each point's RMS reprojection distance over its views (N,), px.
    A track seen in fewer than two views raises InputError."""
    seen = ~np.isnan(tracks[..., 0])
    few = np.flatnonzero(seen.sum(axis=0) < 2)
    if len(few):
        raise InputError(f"track {int(few[0])} is seen in fewer than 2 views; it cannot be "
                         "triangulated")
    # all tracks at once: a track's rows of unseen views are zero, which leaves its null
    # vector unchanged
    x, y = (np.nan_to_num(tracks[..., i]).T[:, :, None] for i in (0, 1))
    A = np.concatenate([x * cameras[None, :, 2] - cameras[None, :, 0],
                        y * cameras[None, :, 2] - cameras[None, :, 1]], axis=1)  # (N, 2V, 4)
    with np.errstate(invalid="ignore", divide="ignore"):  # the camera of an unseen view
        A = np.where(np.tile(seen.T, 2)[..., None], A / np.linalg.norm(A, axis=2, keepdims=True),
                     0.0)
    h = np.linalg.svd(A, full_matrices=False)[2][:, -1]
    X = h[:, :3] / h[:, 3:]
    proj = np.einsum("vij,nj->vni", cameras, h)
    with np.errstate(invalid="ignore"):
        d = proj[..., :2] / proj[..., 2:] - tracks
    err = np.sqrt(np.nanmean((d * d).sum(axis=2), axis=0))
    return X, err


def load_vgg(folder: str | Path, layout: Layout, name: str,
             image_size: tuple[float, float] | None = None) -> Sequence:
    """All views and tracks of a VGG multi-view sequence in `folder`, truth in the harness's
    convention (proper rotations, see the module docstring); meta['world_reflected'];
    `image_size` (width, height) px of its images."""
    folder = Path(folder)
    matches_path = folder / layout.matches
    index, lines = read_matches(matches_path)
    points_path = folder / layout.points
    points, _ = read_numbers(points_path, 3)
    N, V = index.shape
    if len(points) != N:
        raise InputError(f"{points_path}: {len(points)} points, but {matches_path} has {N} rows "
                         "of matches (one per point)")
    tracks = np.full((V, N, 2), np.nan)
    cameras = np.empty((V, 3, 4))
    paths = [folder / layout.cameras.format(v + layout.first) for v in range(V)]
    for v in range(V):
        corners_path = folder / layout.corners.format(v + layout.first)
        corners, _ = read_numbers(corners_path, 2)
        seen = index[:, v] >= 0
        over = np.flatnonzero(index[:, v] >= len(corners))
        if len(over):
            r = over[0]
            raise InputError(f"{matches_path}:{lines[r]}: corner index {index[r, v]} in column "
                             f"{v + 1} is out of range; {corners_path} has {len(corners)} corners")
        tracks[v, seen] = corners[index[seen, v]]
        cameras[v] = read_camera(paths[v])
    K, R, t, points, reflected = metric_cameras(cameras, points, ~np.isnan(tracks[..., 0]),
                                                paths, folder)
    try:
        return Sequence(name, tracks, K, truth=Truth(points, R, t),
                        meta={"source": folder.name, "world_reflected": reflected},
                        image_size=image_size)
    except InputError as exc:
        raise InputError(f"{folder}: {exc}") from None
