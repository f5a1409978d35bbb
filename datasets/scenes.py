"""Scene, motion and rendering helpers shared by the synthetic generators.

Poses are camera-from-world, x_cam = R X + t (bench.types); the world origin is the
object's centroid, so t (M, 3) is the centroid in camera coordinates and R (M, 3, 3) the
object's orientation as the camera sees it.
"""
from __future__ import annotations

import math

import numpy as np

from bench.types import ConfigError, Sequence, Truth, inside_image
from datasets.projection import MODELS, depths, project


# --------------------------------------------------------------------------- parameters
def integer(gen: str, param: str, value, minimum: int) -> int:
    """`value` as an int >= minimum, or ConfigError naming `param` of generator `gen`."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ConfigError(f"{gen}: `{param}` must be an integer >= {minimum}, got {value!r}")
    return int(value)


def number(gen: str, param: str, value, low: float | None = None, *,
           strict: bool = True) -> float:
    """`value` as a finite float (> low, or >= low when not strict), or ConfigError."""
    ok = not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))
    if ok:
        value = float(value)
        ok = math.isfinite(value) and (low is None or (value > low if strict else value >= low))
    if not ok:
        bound = "" if low is None else f" {'>' if strict else '>='} {low:g}"
        raise ConfigError(f"{gen}: `{param}` must be a finite number{bound}, got {value!r}")
    return value


def vector(gen: str, param: str, value, n: int) -> np.ndarray:
    """`value` (a list, tuple or Hydra ListConfig) as a finite float array (n,), or ConfigError."""
    try:
        items = list(value)
        arr = np.array([number(gen, param, v) for v in items], dtype=np.float64)
    except (TypeError, ConfigError):
        arr = None
    if arr is None or arr.shape != (n,):
        raise ConfigError(f"{gen}: `{param}` must be a list of {n} finite numbers, got {value!r}")
    return arr


# --------------------------------------------------------------------------- geometry
def random_object(rng: np.random.Generator, n: int, radius: float) -> np.ndarray:
    """n points (n, 3) uniform in a ball of `radius`, shifted so their centroid is the origin."""
    d = rng.standard_normal((n, 3))
    d /= np.sqrt((d * d).sum(axis=1, keepdims=True))  # = np.linalg.norm, with less overhead
    X = d * (radius * rng.uniform(size=(n, 1)) ** (1.0 / 3.0))
    return X - X.sum(axis=0) / n  # = X.mean(axis=0), without its per-call overhead


def axis_rotation(axis: np.ndarray, degrees) -> np.ndarray:
    """Rotations (..., 3, 3) by `degrees` (a number or an array (...)) about `axis` (3,)."""
    # imported here: scipy takes 0.3 s to import, and only orbit and christy need this
    from scipy.spatial.transform import Rotation

    k = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    return Rotation.from_rotvec(np.multiply.outer(np.radians(degrees), k)).as_matrix()


def euler_rotation(degrees: np.ndarray) -> np.ndarray:
    """Rotations (..., 3, 3) Rz(c) Ry(b) Rx(a) for degrees (..., 3) = (a, b, c) about x, y, z
    (extrinsic x, then y, then z; scipy's Rotation.from_euler("xyz"), without its overhead)."""
    d = np.asarray(degrees, dtype=np.float64)
    r = np.radians(d.reshape(-1, 3))
    (ca, cb, cc), (sa, sb, sc) = np.cos(r).T, np.sin(r).T
    ccsb, scsb = cc * sb, sc * sb
    entries = (cc * cb, ccsb * sa - sc * ca, ccsb * ca + sc * sa,  # Rz @ Ry @ Rx multiplied out
               sc * cb, scsb * sa + cc * ca, scsb * ca - cc * sa,
               -sb, cb * sa, cb * ca)
    return np.array(entries).T.reshape(d.shape[:-1] + (3, 3))


def line_motion(frames: int, start: np.ndarray, end: np.ndarray,
                rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centroid on a straight line from `start` to `end` (camera coordinates, (3,)) while the
    object turns by s * rotation (Euler degrees about x, y, z), s = 0..1 over the frames.

    Returns R (M, 3, 3), t (M, 3).
    """
    s = np.arange(frames) / max(frames - 1, 1)  # np.linspace(0, 1, frames), less overhead
    R = euler_rotation(s[:, None] * np.asarray(rotation, dtype=np.float64))
    t = start + s[:, None] * (end - start)
    return R, t


def intrinsics(f: float, width: float, height: float) -> np.ndarray:
    """K (3, 3): focal length f px, square pixels, principal point at the image centre."""
    return np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])


# --------------------------------------------------------------------------- rendering
def check_visible(gen: str, points: np.ndarray, R: np.ndarray, t: np.ndarray,
                  pixels: np.ndarray, size: tuple[int, int], hint: str) -> None:
    """Raise ConfigError unless every point is in front of the camera and its noise-free image
    pixels (M, N, 2) lies inside the width x height image in every frame; `hint` names the
    parameters to change."""
    z = depths(points, R, t)
    if not (z > 0).all():
        m, n = (int(i) for i in np.argwhere(~(z > 0))[0])
        raise ConfigError(f"{gen}: point {n} is behind the camera in frame {m} "
                          f"(depth {z[m, n]:.3g}); {hint}")
    w, h = size
    inside = inside_image(pixels, size)
    if not inside.all():
        m, n = (int(i) for i in np.argwhere(~inside)[0])
        x, y = pixels[m, n]
        raise ConfigError(f"{gen}: point {n} leaves the {w}x{h} image in frame {m} "
                          f"(at {x:.0f}, {y:.0f} px); {hint}")


def render(gen: str, points: np.ndarray, R: np.ndarray, t: np.ndarray, K: np.ndarray,
           size: tuple[int, int], noise: float, model: str, rng: np.random.Generator,
           meta: dict, hint: str) -> Sequence:
    """The Sequence of points (N, 3) seen by cameras R (M,3,3), t (M,3), K (3,3) under `model`,
    with Gaussian noise of std `noise` px on x and y drawn from rng.

    For the orthographic model (Kanatani et al. Eq. 3, image units = world units) the scene
    is first expressed in pixel units, scaled by f / (mean centroid depth), so that its
    images have the size of the perspective ones; the truth is given in those units
    (meta["scale"]).
    """
    if model not in MODELS:
        raise ConfigError(f"{gen}: unknown camera model {model!r}; valid: {', '.join(MODELS)}")
    scale = 1.0
    if model == "orthographic":
        scale = K[0, 0] / t[:, 2].mean()
        points, t = points * scale, t * scale
    pixels = project(points, R, t, K, model)
    check_visible(gen, points, R, t, pixels, size, hint)
    tracks = pixels + noise * rng.standard_normal(pixels.shape)
    return Sequence(gen, tracks, K, truth=Truth(points, R, t, pixels),
                    meta={**meta, "model": model, "scale": scale}, image_size=size)
