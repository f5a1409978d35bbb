"""Synthetic sequences with known truth: a random 3-D object seen by a moving camera.

Every generator is a dataclass whose fields are its parameters (the YAML in
bench/conf/dataset/ sets them) and whose one call, `sequence(rng, model="perspective")`,
draws a Sequence:

- the object: `points` points uniform in a ball of `radius` (world units), centroid at
  the world origin; drawn from `numpy.random.default_rng(scene_seed)` when `scene_seed`
  is an integer (the same object in every trial, like the fixed sequences of Kanatani et
  al. Sect. 6), from `rng` when it is null (a new object per trial);
- the motion: camera-from-world poses R (M, 3, 3), t (M, 3), x_cam = R X + t, so t is the
  centroid in camera coordinates;
- the images: `model` "perspective" (Kanatani et al. Eq. 1), or the exact "orthographic",
  "weak" or "para" images of the same scene (Eqs. 3-5, datasets.projection; for
  orthographic the scene is rescaled to pixel units, see datasets.scenes.render), plus
  Gaussian noise of std `noise` px on x and y drawn from `rng` after the object; the
  noise-free images are the truth's `images` (for `truth_px`);
- K: focal length `f` px, square pixels, principal point at the centre of the
  `image_size` = [width, height] image.

Common parameters: frames (M >= 3), points (N >= 4), noise (px, >= 0), f (px),
image_size ([width, height] px), radius (world units), scene_seed (int or null).
Every point must be in front of the camera and its noise-free image inside the image in
every frame; parameters that break this raise bench.types.ConfigError naming them.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from bench.types import MIN_FRAMES, MIN_POINTS, ConfigError, Sequence
from datasets.scenes import (axis_rotation, integer, intrinsics, line_motion, number,
                             random_object, render, vector)


def _plain(value: Any) -> Any:
    """Parameters as plain Python values (Hydra passes ListConfig for lists)."""
    if value is None or isinstance(value, (int, float, str, bytes)):  # leaves, tested first
        return value
    if not hasattr(value, "__iter__"):
        return value
    return [_plain(v) for v in value]


@dataclass
class _Synthetic:
    """Parameters and drawing shared by all generators (see the module docstring)."""

    stochastic: ClassVar[bool] = True
    label: ClassVar[str] = ""
    #: What to change when a point leaves the image or gets behind the camera.
    hint: ClassVar[str] = ""

    frames: int = 11
    points: int = 50
    noise: float = 1.0
    f: float = 600.0
    image_size: Any = (600, 600)
    radius: float = 1.0
    scene_seed: int | None = None

    def params(self) -> dict:
        return {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}

    def sequence(self, rng: np.random.Generator, model: str = "perspective") -> Sequence:
        """Draw one sequence: tracks (M, N, 2), K (3, 3), truth points (N, 3), R, t."""
        gen = self.label
        M = integer(gen, "frames", self.frames, MIN_FRAMES)
        N = integer(gen, "points", self.points, MIN_POINTS)
        noise = number(gen, "noise", self.noise, 0.0, strict=False)
        radius = number(gen, "radius", self.radius, 0.0)
        size = _plain(self.image_size)
        if not isinstance(size, list) or len(size) != 2:
            raise ConfigError(f"{gen}: `image_size` must be [width, height] in pixels, "
                              f"got {self.image_size!r}")
        size = tuple(integer(gen, "image_size", v, 1) for v in size)
        f = self.focal(size)
        if self.scene_seed is None:
            scene_rng = rng
        else:
            scene_rng = np.random.default_rng(integer(gen, "scene_seed", self.scene_seed, 0))
        X = random_object(scene_rng, N, radius)
        R, t, extra = self.poses(M, X)
        meta = {"generator": gen, "params": self.params(), **extra}
        return render(gen, X, R, t, intrinsics(f, *size), size, noise, model, rng, meta,
                      self.hint)

    def focal(self, size: tuple[int, int]) -> float:
        """The focal length in px of an image of `size` (width, height)."""
        return number(self.label, "f", self.f, 0.0)

    def poses(self, frames: int, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
        """Poses R (M, 3, 3), t (M, 3) for the object X (N, 3), and extra meta."""
        raise NotImplementedError


@dataclass
class Approach(_Synthetic):
    """The object comes toward the camera off the optical axis while turning (the default).

    Its centroid moves on a straight line from (start_offset, start_distance) to
    (end_offset, end_distance) in camera coordinates: the distance halves, the line does
    not pass through the camera centre, and the image drifts across the frame so that the
    centroid's direction from the principal point changes. Meanwhile the object turns about
    its centroid by s * rotation (Euler angles in degrees about x, y, z; s = 0..1).

    Parameters (defaults): frames 11, points 50, noise 1.0 px, f 600 px,
    image_size [600, 600], radius 1.0, start_distance 15.0, end_distance 8.0,
    start_offset [-1.5, 0.8], end_offset [0.6, 0.5] (world units, x right, y down),
    rotation [30, 40, 20] degrees, scene_seed null. The centroid's image goes from
    (-60, 32) to (45, 38) px from the principal point while the object's image doubles
    (up to about 45, then 90 px in radius).
    """

    label: ClassVar[str] = "approach"
    hint: ClassVar[str] = ("increase `start_distance`/`end_distance` or reduce `radius`, "
                           "`start_offset`, `end_offset` or `f`")

    start_distance: float = 15.0
    end_distance: float = 8.0
    start_offset: Any = (-1.5, 0.8)
    end_offset: Any = (0.6, 0.5)
    rotation: Any = (30.0, 40.0, 20.0)

    def poses(self, frames, X):
        gen = self.label
        start = np.array([*vector(gen, "start_offset", self.start_offset, 2),
                          number(gen, "start_distance", self.start_distance, 0.0)])
        end = np.array([*vector(gen, "end_offset", self.end_offset, 2),
                        number(gen, "end_distance", self.end_distance, 0.0)])
        R, t = line_motion(frames, start, end, vector(gen, "rotation", self.rotation, 3))
        return R, t, {}


@dataclass
class Deep(Approach):
    """Strong perspective: a wide-angle camera close to a deep object that moves in depth.

    Same motion as `approach` (straight line plus rotation) with the object's depth extent
    (2 * radius = 2) close to its distance: it comes from 5 to 2.5 units, so in the last
    frame the nearest points are at about 1.6 units and the farthest at 3.3, a depth ratio
    near 2 within one frame, and every point's depth about halves over the sequence.
    f = 400 px on a 600 x 600 image (a 74-degree field of view) keeps the object, up to
    about 210 px in radius in the last image, inside it. Affine models fit these images badly: a stress test for the
    perspective-correcting methods.

    Parameters (defaults): frames 11, points 50, noise 1.0 px, f 400 px,
    image_size [600, 600], radius 1.0, start_distance 5.0, end_distance 2.5,
    start_offset [-0.6, -0.4], end_offset [0.4, 0.4], rotation [30, 40, 10] degrees,
    scene_seed null.
    """

    label: ClassVar[str] = "deep"

    f: float = 400.0
    start_distance: float = 5.0
    end_distance: float = 2.5
    start_offset: Any = (-0.6, -0.4)
    end_offset: Any = (0.4, 0.4)
    rotation: Any = (30.0, 40.0, 10.0)


@dataclass
class Axial(_Synthetic):
    """The object comes toward the camera along the optical axis while turning.

    The centroid stays on the optical axis (its image at the principal point) and moves
    from start_distance to end_distance; the object turns by s * rotation (Euler degrees
    about x, y, z; s = 0..1). This is the case where the symmetric affine camera's metric
    constraint Kanatani et al. Eq. (41) carries no information (its coefficients vanish
    when the centroid's image is at the principal point).

    Parameters (defaults): frames 11, points 50, noise 1.0 px, f 600 px,
    image_size [600, 600], radius 1.0, start_distance 15.0, end_distance 8.0,
    rotation [30, 40, 20] degrees, scene_seed null (as `approach`, without the offsets).
    """

    label: ClassVar[str] = "axial"
    hint: ClassVar[str] = "increase `end_distance` or reduce `radius` or `f`"

    start_distance: float = 15.0
    end_distance: float = 8.0
    rotation: Any = (30.0, 40.0, 20.0)

    def poses(self, frames, X):
        gen = self.label
        start = np.array([0.0, 0.0, number(gen, "start_distance", self.start_distance, 0.0)])
        end = np.array([0.0, 0.0, number(gen, "end_distance", self.end_distance, 0.0)])
        R, t = line_motion(frames, start, end, vector(gen, "rotation", self.rotation, 3))
        return R, t, {}


@dataclass
class Lateral(_Synthetic):
    """The object moves parallel to the image plane at a fixed depth while turning.

    The centroid moves on a straight line from (start_offset, distance) to
    (end_offset, distance) in camera coordinates; the object turns by s * rotation (Euler
    degrees about x, y, z; s = 0..1).

    Parameters (defaults): frames 11, points 50, noise 1.0 px, f 600 px,
    image_size [600, 600], radius 1.0, distance 10.0, start_offset [-2.0, -0.5],
    end_offset [2.0, 1.0] (world units), rotation [30, 40, 20] degrees, scene_seed null.
    """

    label: ClassVar[str] = "lateral"
    hint: ClassVar[str] = ("increase `distance` or reduce `radius`, `start_offset`, "
                           "`end_offset` or `f`")

    distance: float = 10.0
    start_offset: Any = (-2.0, -0.5)
    end_offset: Any = (2.0, 1.0)
    rotation: Any = (30.0, 40.0, 20.0)

    def poses(self, frames, X):
        gen = self.label
        z = number(gen, "distance", self.distance, 0.0)
        start = np.array([*vector(gen, "start_offset", self.start_offset, 2), z])
        end = np.array([*vector(gen, "end_offset", self.end_offset, 2), z])
        R, t = line_motion(frames, start, end, vector(gen, "rotation", self.rotation, 3))
        return R, t, {}


@dataclass
class Orbit(_Synthetic):
    """The camera circles the object at a fixed distance, looking down at it.

    Frame m: R = Rx(elevation) Ry(arc * (s - 1/2)), s = 0..1, t = (offset, distance):
    the camera centre -R^T t moves on a circle about the object's vertical (world y) axis,
    at the constant distance |t| from the centroid, sweeping `arc` degrees; `elevation`
    tilts the view down onto the object; `offset` keeps the centroid off the optical axis
    (its image away from the principal point).

    Parameters (defaults): frames 11, points 50, noise 1.0 px, f 600 px,
    image_size [600, 600], radius 1.0, distance 8.0, arc 60 degrees, elevation 20 degrees,
    offset [1.0, 0.5] (world units), scene_seed null.
    """

    label: ClassVar[str] = "orbit"
    hint: ClassVar[str] = "increase `distance` or reduce `radius`, `offset` or `f`"

    distance: float = 8.0
    arc: float = 60.0
    elevation: float = 20.0
    offset: Any = (1.0, 0.5)

    def poses(self, frames, X):
        gen = self.label
        t = np.array([*vector(gen, "offset", self.offset, 2),
                      number(gen, "distance", self.distance, 0.0)])
        arc = number(gen, "arc", self.arc)
        tilt = axis_rotation([1, 0, 0], number(gen, "elevation", self.elevation))
        s = np.linspace(-0.5, 0.5, frames)
        R = tilt @ axis_rotation([0, 1, 0], arc * s)
        return R, np.tile(t, (frames, 1)), {}


@dataclass
class Christy(_Synthetic):
    """The simulation protocol of Christy and Horaud (1996) Sect. 7.

    15 views of 42 points, u_c = v_c = 256 (a 512 x 512 image), alpha_u = alpha_v = 1000
    px, `step` = 2 degrees of rotation between views about `axis`, Gaussian noise sigma =
    1 px. D is their relative distance: the distance from the point set's centroid to the
    centre of projection divided by the diameter of the point set (its largest pairwise
    distance, computed from the drawn object). Units below are diameters.

    - motion "parallel": translation parallel to the image plane, along x, by
      `lateral_travel` in all, centred on the lateral position `offset`; D is reached at
      the middle of the path (frame 7 of 15, the closest approach when offset = 0);
    - motion "toward": toward the camera, parallel to the optical axis, with the centroid
      at the fixed lateral `offset`; the distance falls linearly by `depth_travel`, from
      D + depth_travel/2 to D - depth_travel/2, so D is the mean over the frames (and the
      middle frame's value). The default 0.5 keeps the change moderate (10 % at D = 5).

    The point set fills most of the image at small D: at D = 3 the default offset and
    travels are near the largest that fit.

    Parameters (defaults): frames 15, points 42, noise 1.0 px, f 1000 px,
    image_size [512, 512], radius 1.0, D 5.0, motion "parallel", offset [0.05, 0.05],
    lateral_travel 0.2, depth_travel 0.5, step 2.0 degrees, axis [1, 1, 0],
    scene_seed null.
    """

    label: ClassVar[str] = "christy"
    hint: ClassVar[str] = ("increase `D` or reduce `offset`, `lateral_travel`, `depth_travel` "
                           "or `f`")
    MOTIONS: ClassVar[tuple[str, ...]] = ("parallel", "toward")

    frames: int = 15
    points: int = 42
    f: float = 1000.0
    image_size: Any = (512, 512)
    D: float = 5.0
    motion: str = "parallel"
    offset: Any = (0.05, 0.05)
    lateral_travel: float = 0.2
    depth_travel: float = 0.5
    step: float = 2.0
    axis: Any = (1.0, 1.0, 0.0)

    def poses(self, frames, X):
        gen = self.label
        D = number(gen, "D", self.D, 0.0)
        off = vector(gen, "offset", self.offset, 2)
        lateral_travel = number(gen, "lateral_travel", self.lateral_travel, 0.0, strict=False)
        depth_travel = number(gen, "depth_travel", self.depth_travel, 0.0, strict=False)
        step = number(gen, "step", self.step)
        axis = vector(gen, "axis", self.axis, 3)
        if not np.linalg.norm(axis) > 0:
            raise ConfigError(f"{gen}: `axis` must be a non-zero 3-vector, got {self.axis!r}")
        if self.motion not in self.MOTIONS:
            raise ConfigError(f"{gen}: `motion` must be one of {', '.join(self.MOTIONS)}, "
                              f"got {self.motion!r}")
        diameter = float(np.max(np.linalg.norm(X[:, None] - X[None], axis=-1)))
        s = np.linspace(-0.5, 0.5, frames)
        lateral = float(np.hypot(*off))
        # Distance of the centroid from the centre of projection, in diameters, per frame.
        dist = D - depth_travel * s if self.motion == "toward" else np.full(frames, D)
        if not dist.min() > lateral:
            raise ConfigError(f"{gen}: the closest distance `D` - `depth_travel`/2 = "
                              f"{dist.min():g} must exceed the lateral `offset` ({lateral:g}) "
                              "(all in diameters); increase `D` or reduce `depth_travel`")
        if self.motion == "toward":
            t = np.column_stack([np.tile(off, (frames, 1)), np.sqrt(dist**2 - lateral**2)])
        else:
            z = np.sqrt(D**2 - lateral**2)
            t = np.column_stack([off[0] + lateral_travel * s, np.full(frames, off[1]),
                                 np.full(frames, z)])
        R = axis_rotation(axis, step * np.arange(frames))
        return R, t * diameter, {"diameter": diameter}


@dataclass
class Grid(_Synthetic):
    """One point of the map's grid (suite=map): a motion family at a chosen perspective
    strength, off-axis position, noise and share of missing entries.

    - `depth_ratio`: the centroid's depth (its distance along the optical axis) over the
      object's size (the ball's diameter, 2 * radius), at the closest frame: about 1 is
      strong perspective (the nearest points at half the centroid's depth), large values
      the weak-perspective limit;
    - `f`: null keeps the object's image the same size at every depth_ratio (its radius
      `image_radius` half-widths at the closest frame, so f = 2 * image_radius *
      half-width * depth_ratio px): only the perspective strength changes, not the image
      size against the noise; a number fixes the focal length instead;
    - `offset`: the centroid's image, in units of the image half-width, at (offset, y)
      from the principal point; y goes from -drift/2 to +drift/2 over the sequence
      (approach and lateral), so the direction of the centroid's image turns by less the
      farther off-axis it is (at offset 0 it passes through the principal point);
    - `motion`: approach (the object comes from twice the closest depth to it on a straight
      line while turning by `rotation`), lateral (at a fixed depth, moving along the image
      y axis while turning), orbit (the camera circles the object, `arc` degrees at
      `elevation`; the centroid's image stays at (offset, 0));
    - `missing`: the share of entries (frame, point) missing, at most (frames - 3) / frames:
      each track loses a run of frames at its start and/or its end (tracks that start late
      or end early), every track seen in at least 3 frames; drawn from `rng` after the
      noise, so the same trial differs between missing values only in what is dropped;
    - `model`: the images' camera model, perspective or the exact orthographic, weak or
      para images of the same scene (for tests: a model's own method is then exact).

    Parameters (defaults): frames 11, points 50, noise 1.0 px, image_size [600, 600],
    radius 1.0, scene_seed null, motion approach, depth_ratio 4.0, offset 0.3, drift 0.8,
    missing 0.0, image_radius 0.2, f null, rotation [30, 40, 20] degrees, arc 60 degrees,
    elevation 20 degrees, model perspective.
    """

    label: ClassVar[str] = "grid"
    hint: ClassVar[str] = "increase `depth_ratio` or reduce `offset`, `drift` or `image_radius`"
    MOTIONS: ClassVar[tuple[str, ...]] = ("approach", "lateral", "orbit")

    f: float | None = None
    motion: str = "approach"
    depth_ratio: float = 4.0
    offset: float = 0.3
    drift: float = 0.8
    missing: float = 0.0
    image_radius: float = 0.2
    rotation: Any = (30.0, 40.0, 20.0)
    arc: float = 60.0
    elevation: float = 20.0
    model: str = "perspective"

    def focal(self, size):
        """The focal length in px (see the class docstring)."""
        if self.f is not None:
            return super().focal(size)
        return (2.0 * number(self.label, "image_radius", self.image_radius, 0.0)
                * size[0] / 2.0 * number(self.label, "depth_ratio", self.depth_ratio, 0.5))

    def sequence(self, rng: np.random.Generator, model: str | None = None) -> Sequence:
        seq = super().sequence(rng, model or self.model)
        share = number(self.label, "missing", self.missing, 0.0, strict=False)
        M, N = seq.frames, seq.points
        if share > (M - 3) / M:
            raise ConfigError(f"{self.label}: `missing` must be at most (frames - 3) / frames "
                              f"= {(M - 3) / M:.3g} (every track seen in 3 frames), "
                              f"got {share:g}")
        if share > 0:
            tracks = seq.tracks.copy()
            tracks[~track_windows(rng, M, N, share)] = np.nan
            seq = Sequence(seq.name, tracks, seq.K, truth=seq.truth, meta=seq.meta,
                           image_size=seq.image_size)
        return seq

    def poses(self, frames, X):
        gen = self.label
        if self.motion not in self.MOTIONS:
            raise ConfigError(f"{gen}: `motion` must be one of {', '.join(self.MOTIONS)}, "
                              f"got {self.motion!r}")
        ratio = number(gen, "depth_ratio", self.depth_ratio, 0.5)
        offset = number(gen, "offset", self.offset, 0.0, strict=False)
        drift = number(gen, "drift", self.drift, 0.0, strict=False)
        depth = 2.0 * self.radius * ratio
        size = _plain(self.image_size)
        per = size[0] / 2.0 / self.focal(size)  # camera x per image half-width, at depth 1
        if self.motion == "orbit":
            tilt = axis_rotation([1, 0, 0], number(gen, "elevation", self.elevation))
            s = np.linspace(-0.5, 0.5, frames)
            R = tilt @ axis_rotation([0, 1, 0], number(gen, "arc", self.arc) * s)
            return R, np.tile([offset * per * depth, 0.0, depth], (frames, 1)), {}
        far = 2.0 * depth if self.motion == "approach" else depth
        start = np.array([offset * per * far, -drift / 2 * per * far, far])
        end = np.array([offset * per * depth, drift / 2 * per * depth, depth])
        R, t = line_motion(frames, start, end, vector(gen, "rotation", self.rotation, 3))
        return R, t, {}


def track_windows(rng: np.random.Generator, frames: int, points: int,
                  share: float) -> np.ndarray:
    """Observed mask (frames, points) with round(share * frames * points) entries missing:
    the missing count spread evenly over the tracks (the remainder on random ones), each
    track's split between a late start and an early end stratified over the tracks in a
    random order, so that the first and last frames, seen by the fewest, see about
    points / (missing per track + 1) each (a completion needs 4 in every frame)."""
    total = round(share * frames * points)
    lost = np.full(points, total // points)
    lost[rng.permutation(points)[:total % points]] += 1
    head = ((rng.permutation(points) + 0.5) / points * (lost + 1)).astype(int)
    m = np.arange(frames)[:, None]
    return (m >= head) & (m < frames - (lost - head))
