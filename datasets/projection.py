"""Camera models that turn world points into pixels: perspective and its affine approximations.

The affine models follow Kanatani, Sugaya and Ackermann (2007), Eqs. (3)-(5), with the
reference point at the centroid of the points (their Sect. 3): for a frame with camera
coordinates X_c of the points and c = (c_x, c_y, c_z) those of the centroid,

- orthographic (3): x = X_c[:2] (world units are pixels; then shifted by the principal point);
- weak perspective (4): x = X_c[:2] / c_z;
- paraperspective (5): x = X_c[:2] / c_z - c[:2] * (Z_c - c_z) / c_z**2;
- perspective (1): x = X_c[:2] / Z_c;

in normalized coordinates, then mapped to pixels by K (all but orthographic).
"""
from __future__ import annotations

import numpy as np

MODELS = ("perspective", "orthographic", "weak", "para")


def camera_points(points: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Camera coordinates (M, N, 3) of world points (N, 3) under poses R (M,3,3), t (M,3)."""
    out = points @ R.transpose(0, 2, 1)  # matmul: much faster than einsum at large sizes
    out += t[:, None, :]
    return out


def project(points: np.ndarray, R: np.ndarray, t: np.ndarray, K: np.ndarray,
            model: str = "perspective") -> np.ndarray:
    """Pixels (M, N, 2) of points (N, 3) seen by cameras R (M,3,3), t (M,3), K (3,3) or (M,3,3)."""
    if model not in MODELS:
        raise ValueError(f"unknown camera model {model!r}; valid: {', '.join(MODELS)}")
    Xc = camera_points(points, R, t)
    K = np.asarray(K)
    pp = K[..., None, :2, 2]  # principal points, (1, 2) or (M, 1, 2)
    if model == "orthographic":
        return Xc[..., :2] + pp
    if model == "perspective":
        xy = Xc[..., :2] / Xc[..., 2:3]
    else:
        c = camera_points(points.mean(axis=0, keepdims=True), R, t)  # (M, 1, 3)
        cz = c[..., 2:3]
        if model == "weak":
            xy = Xc[..., :2] / cz
        else:
            xy = Xc[..., :2] / cz - c[..., :2] * (Xc[..., 2:3] - cz) / cz**2
    out = xy @ K[..., :2, :2].swapaxes(-1, -2)
    out += pp
    return out


def depths(points: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Depths Z_c (M, N) of the points in every camera."""
    return R[:, 2] @ np.asarray(points).T + t[:, 2:]  # the third rows of the poses only
