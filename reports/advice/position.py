"""Where a sequence sits on the map, from COLMAP's reconstruction of it (its saved
reconstruction, reconstructions/colmap-0.npz: the tracks, K, its points and poses), in the
`grid` generator's terms (datasets.synthetic.Grid, docs/map.md):

- the object: COLMAP's points, as the ball of the same RMS radius (a ball of radius r has
  RMS radius r sqrt(3/5)), the grid's object;
- depth_ratio: the centroid's least depth over the frames, over the ball's diameter;
- offset: the least distance over the frames of the centroid's image from the principal
  point, in image half-widths (the grid's offset: its path passes the principal point at
  that distance);
- noise: COLMAP's RMS reprojection error over the observed coordinates, made unbiased for
  the parameters fitted (x sqrt(2P / (2P - 6M - 3N + 7)), P observed entries), in pixels
  of the grid's image: scaled by the grid's object image radius (image_radius half-widths,
  60 px) over the sequence's (f r / the least depth), since the error that matters is the
  noise against the object's image;
- missing: the share of entries (frame, track) not seen;
- motion: approach when the centroid's depth changes by a factor of sqrt(2) or more (the
  grid's approach halves it), else lateral when its image moves across by 0.4 half-widths
  or more (the grid's lateral drifts by 0.8), else orbit (the grid's orbit holds it still).

The nearest grid point: per axis the nearest value (depth_ratio and noise on a log scale,
offset and missing on a linear one), the same motion. An axis lies outside the grid when
its value is beyond the grid's end by more than half the last step (in that scale).
"""
from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np

from bench.types import InputError

LOG_AXES = ("depth_ratio", "noise")
NUMERIC = ("depth_ratio", "offset", "noise", "missing")
APPROACH_DEPTH = math.sqrt(2.0)
LATERAL_DRIFT = 0.4


def load_reference(path: Path) -> dict:
    """COLMAP's saved reconstruction (bench.runner.save_reconstruction) as this module
    reads it: tracks, K, points3d, R, t (NaN rows: not reconstructed)."""
    with np.load(path, allow_pickle=False) as f:
        return {"tracks": f["tracks"], "K": f["K"], "points3d": f["rec_points3d"],
                "R": f["rec_R"], "t": f["rec_t"]}


def estimate(ref: dict, image_size: list | None, fixed: dict) -> dict:
    """The map's axes of the reference (module docstring), with what they come from."""
    tracks, X = ref["tracks"], ref["points3d"]
    M = len(tracks)
    K = np.broadcast_to(ref["K"], (M, 3, 3))
    posed = np.isfinite(ref["R"]).all(axis=(1, 2))
    placed = np.isfinite(X).all(axis=1)
    if posed.sum() < 2 or placed.sum() < 4:
        raise InputError("COLMAP's reference has fewer than 2 frames or 4 points: it places "
                         "the sequence nowhere on the map")
    R, t, K = ref["R"][posed], ref["t"][posed], K[posed]
    pts = X[placed]
    c = pts.mean(axis=0)
    rms = math.sqrt(((pts - c) ** 2).sum(axis=1).mean())
    radius = rms * math.sqrt(5.0 / 3.0)
    cam = R @ c + t  # (F, 3) the centroid in each registered frame
    depth = cam[:, 2]
    image = (K @ cam[:, :, None])[:, :, 0]
    image = image[:, :2] / image[:, 2:]
    pp = K[:, :2, 2]
    width = image_size[0] if image_size else 2.0 * float(pp[0, 0])
    half = width / 2.0
    closest = int(np.argmin(depth))
    focal = float(K[closest, 0, 0] + K[closest, 1, 1]) / 2.0
    image_radius_px = focal * radius / depth[closest]
    grid_radius_px = fixed["image_radius"] * fixed["image_size"][0] / 2.0
    sigma = reprojection_sigma(ref, posed, placed)
    drift = float(np.ptp(image, axis=0).max()) / half
    ratio = float(depth.max() / depth.min())
    motion = ("approach" if ratio >= APPROACH_DEPTH else
              "lateral" if drift >= LATERAL_DRIFT else "orbit")
    observed = np.isfinite(tracks[..., 0])
    return {"motion": motion,
            "depth_ratio": float(depth.min() / (2.0 * radius)),
            "offset": float(np.linalg.norm(image - pp, axis=1).min() / half),
            "noise": sigma * grid_radius_px / image_radius_px,
            "missing": float(1.0 - observed.mean()),
            "sigma_px": sigma, "image_radius_px": image_radius_px, "depth_change": ratio,
            "drift": drift, "frames": M, "tracks": int(tracks.shape[1]),
            "registered": int(posed.sum()), "placed": int(placed.sum()),
            "image_width": width, "image_width_from": "the data" if image_size
            else "twice the principal point"}


def reprojection_sigma(ref: dict, posed: np.ndarray, placed: np.ndarray) -> float:
    """COLMAP's per-coordinate noise estimate (module docstring) on its frames and points."""
    tracks = ref["tracks"][posed][:, placed]
    K = np.broadcast_to(ref["K"], (len(ref["tracks"]), 3, 3))[posed]
    x = ref["points3d"][placed] @ ref["R"][posed].transpose(0, 2, 1) + ref["t"][posed][:, None]
    x = x @ K.transpose(0, 2, 1)
    d = x[..., :2] / x[..., 2:] - tracks
    seen = np.isfinite(d).all(axis=2)
    P = int(seen.sum())
    dof = 2 * P - (6 * len(tracks) + 3 * tracks.shape[1] - 7)
    if dof <= 0:
        raise InputError("COLMAP's reference has no more observations than unknowns: its "
                         "noise cannot be estimated")
    return math.sqrt(float((d[seen] ** 2).sum()) / dof)


def _scale(axis: str, v: float) -> float:
    return math.log(max(v, 1e-12)) if axis in LOG_AXES else v


def nearest(position: dict, axes: dict) -> tuple[dict, list[str]]:
    """The nearest grid point ({axis: value}) and why the position is outside the grid (one
    sentence per axis; none inside)."""
    point, outside = {"motion": position["motion"]}, []
    if position["motion"] not in axes["motion"]:
        raise InputError(f"motion {position['motion']!r} is not an axis value of the stored "
                         f"map ({', '.join(axes['motion'])})")
    for axis in NUMERIC:
        values, v = axes[axis], position[axis]
        s = [_scale(axis, g) for g in values]
        x = _scale(axis, v)
        point[axis] = values[int(np.argmin([abs(x - g) for g in s]))]
        low_step = (s[1] - s[0]) / 2 if len(s) > 1 else 0.0
        high_step = (s[-1] - s[-2]) / 2 if len(s) > 1 else 0.0
        if x < s[0] - low_step:
            outside.append(f"{axis} {v:.3g} is below the grid's least, {values[0]:g}")
        elif x > s[-1] + high_step:
            outside.append(f"{axis} {v:.3g} is above the grid's largest, {values[-1]:g}")
    return point, outside


def neighbours(position: dict, axes: dict) -> list[dict]:
    """The grid points around the position: per numeric axis the grid values on either
    side of it (the end value beyond an end), the same motion."""
    sides = []
    for axis in NUMERIC:
        values, v = axes[axis], position[axis]
        below = [g for g in values if g <= v]
        above = [g for g in values if g >= v]
        sides.append(sorted({below[-1] if below else values[0],
                             above[0] if above else values[-1]}))
    return [{"motion": position["motion"], **dict(zip(NUMERIC, combo))}
            for combo in itertools.product(*sides)]
