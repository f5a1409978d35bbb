"""The conformance kit: checks every method must pass (like scikit-learn's check_estimator).

Each check is a named callable `check(method, rng=None)` that builds its own seeded data,
runs `method.reconstruct` and raises ConformanceError (an AssertionError) with a one-line
message when the method misbehaves, or CheckSkipped when it does not apply. The checks:

- check_output: a Reconstruction with points (N, 3), R (M, 3, 3) proper rotations where
  finite, t (M, 3), fitted (M, N, 2), info a dict;
- check_fitted: the model images that fit_px and truth_px score (`fitted`, or the
  perspective reprojection) are images of the returned `points` under the method's camera:
  for a perspective reconstruction the projection of the points with its (R, t) and the
  sequence's K, otherwise an affine image of them (a least-squares affine map of the points
  per frame), to rounding; a method that reshapes its points and keeps the images fitted to
  the old ones fails (an affine reshape cannot be told from an affine camera);
- check_exact: noise-free images from the method's own camera model (`exact_model`:
  orthographic, weak or para images of a generic moving object, datasets.synthetic.Approach;
  "perspective": far perspective images, Christy-Horaud's scene at D = 20) are
  reconstructed exactly: aligned shape error (bench.scoring.align_rms, the better of the
  result and its mirror for affine models, the result itself for perspective ones) and the
  fit of `fitted` below 1e-6; the method is run with its `exact_params` (e.g. a tighter
  iteration tolerance) when it declares them;
- check_point_order: permuting the points of a noisy sequence permutes the result;
- check_determinism: two calls on one sequence give identical arrays;
- check_rejects_nan: a NaN entry is refused with InputError (skipped for methods that
  accept missing entries, for which NaN means unseen);
- check_rejects_inf: an inf entry is refused with InputError;
- check_too_few: sequences of the minimal size (3 frames, 4 points) that carry too little
  to determine a shape (identical frames; two of the four points coincide; for affine
  models, coplanar points) are refused with InputError or DegenerateError.

A method lists the checks it cannot pass in its class attribute `expected_failures`
{check name: reason}; they are reported as xfailed (xpassed when they pass after all).
`check_method(method)` runs them all; `parametrize_with_checks(methods)` makes one pytest
test per (method, check):

    @parametrize_with_checks({"mine": MyMethod()})
    def test_conformance(method, check):
        check(method)
"""
from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass
from typing import Callable, Iterable, Mapping

import numpy as np

from bench.scoring import align_rms, model_images, pixel_rms, score
from bench.types import (DegenerateError, InputError, Method, Reconstruction, Sequence, Truth,
                         perspective_projection)
from datasets.projection import MODELS, project
from datasets.synthetic import Approach, Christy

SEED = 0
SHAPE_TOL = 1e-6  # aligned shape error, in units of the truth's RMS radius
FIT_TOL_PX = 1e-6
ROTATION_TOL = 1e-9
NOISE_PX = 0.5  # for the checks that want a generic (not exact) sequence


class ConformanceError(AssertionError):
    """A method failed a conformance check (the message says which and why)."""


class CheckSkipped(Exception):
    """The check does not apply to this method (the message says why)."""


@dataclass(frozen=True)
class Check:
    """A named conformance check: call it as check(method, rng=None)."""

    name: str
    run: Callable[[Method, np.random.Generator], None]

    def __call__(self, method: Method, rng: np.random.Generator | None = None) -> None:
        self.run(method, np.random.default_rng(SEED) if rng is None else rng)

    def __repr__(self) -> str:
        return self.name


# --------------------------------------------------------------------------- data
def model_sequence(model: str, rng: np.random.Generator, noise: float = 0.0) -> Sequence:
    """A sequence (tracks (M, N, 2), K, truth) whose images follow `model` exactly, plus
    Gaussian noise of `noise` px. "perspective": far data, Christy-Horaud's Sect. 7 scene
    at D = 20 (8 frames 4 degrees apart, 24 points, to keep COLMAP quick); otherwise a
    generic approaching object (datasets.synthetic.Approach, 8 frames, 20 points)."""
    if model not in MODELS:
        raise ConformanceError(f"exact_model {model!r} is not a camera model; valid: "
                               f"{', '.join(MODELS)}")
    if model == "perspective":
        return Christy(D=20.0, frames=8, points=24, step=4.0, noise=noise).sequence(rng)
    return Approach(frames=8, points=20, noise=noise).sequence(rng, model=model)


def _minimal(model: str, points: np.ndarray, poses: tuple[np.ndarray, np.ndarray],
             name: str) -> Sequence:
    """3 frames of the given points (N, 3) under `model`, noise-free."""
    R, t = poses
    K = np.array([[600.0, 0.0, 300.0], [0.0, 600.0, 300.0], [0.0, 0.0, 1.0]])
    if model == "orthographic":  # world units = pixels for the orthographic camera
        points, t = points * 100.0, t * 100.0
    tracks = project(points, R, t, K, model)
    return Sequence(name, tracks, K, truth=Truth(points, R, t))


# --------------------------------------------------------------------------- helpers
def _run(method: Method, sequence: Sequence, what: str) -> Reconstruction:
    """method.reconstruct(sequence), its failures reported as ConformanceError."""
    try:
        rec = method.reconstruct(sequence)
    except Exception as exc:  # any failure on valid data is the method's failure
        raise ConformanceError(f"{what}: reconstruct raised {type(exc).__name__}: {exc}") from exc
    if not isinstance(rec, Reconstruction):
        raise ConformanceError(f"{what}: reconstruct returned {type(rec).__name__}, "
                               "expected bench.types.Reconstruction")
    return rec


def _refused(method: Method, sequence: Sequence, what: str,
             errors: tuple[type, ...] = (InputError,)) -> None:
    """Require method.reconstruct(sequence) to raise one of `errors`."""
    names = " or ".join(e.__name__ for e in errors)
    try:
        method.reconstruct(sequence)
    except errors:
        return
    except Exception as exc:
        raise ConformanceError(f"{what}: raised {type(exc).__name__} ({exc}), expected "
                               f"{names}") from exc
    raise ConformanceError(f"{what}: returned a result, expected {names}")


def with_params(method: Method, params: Mapping) -> Method:
    """A copy of `method` with some constructor parameters replaced."""
    if not params:
        return method
    if dataclasses.is_dataclass(method):
        return dataclasses.replace(method, **params)
    out = copy.copy(method)
    for k, v in params.items():
        setattr(out, k, v)
    return out


def _same(a, b) -> bool:
    return (a is None and b is None) or (
        a is not None and b is not None and np.array_equal(a, b, equal_nan=True))


# --------------------------------------------------------------------------- checks
def check_output(method: Method, rng: np.random.Generator) -> None:
    seq = model_sequence(method.exact_model, rng, NOISE_PX)
    rec = _run(method, seq, "noisy data")
    M, N = seq.frames, seq.points
    try:
        rec.validate(M, N)
    except InputError as exc:
        raise ConformanceError(f"output: {exc}") from exc
    if not isinstance(rec.info, dict):
        raise ConformanceError(f"output: info is {type(rec.info).__name__}, expected dict")
    if not isinstance(rec.perspective, (bool, np.bool_)):
        raise ConformanceError(f"output: perspective is {rec.perspective!r}, expected a bool")
    if rec.R is not None:
        R = rec.R[np.isfinite(rec.R).all(axis=(1, 2))]
        err = np.abs(R @ R.transpose(0, 2, 1) - np.eye(3)).max(initial=0.0)
        if err > ROTATION_TOL or np.any(np.linalg.det(R) < 0):
            raise ConformanceError(f"output: R is not a proper rotation in every frame "
                                   f"(|R R^T - I| up to {err:.1e}, det min "
                                   f"{np.linalg.det(R).min(initial=1.0):.3f})")


def affine_images(points: np.ndarray, images: np.ndarray) -> np.ndarray:
    """The affine images (M, N, 2) of `points` (N, 3) nearest to `images` (M, N, 2): per
    frame the least-squares map x = A X + b over the entries where both are finite; NaN
    where a point is."""
    X = np.column_stack([points, np.ones(len(points))])
    out = np.full(images.shape, np.nan)
    for f, frame in enumerate(images):
        use = np.isfinite(X).all(axis=1) & np.isfinite(frame).all(axis=1)
        if use.any():
            out[f] = X @ np.linalg.lstsq(X[use], frame[use], rcond=None)[0]
    return out


def check_fitted(method: Method, rng: np.random.Generator) -> None:
    seq = model_sequence(method.exact_model, rng, NOISE_PX)
    rec = _run(method, seq, "noisy data")
    images = model_images(seq, rec)
    if images is None:
        raise CheckSkipped("no model images: no fitted, and no perspective camera")
    points = np.asarray(rec.points, dtype=np.float64)
    images = np.asarray(images, dtype=np.float64)
    if rec.perspective and rec.R is not None and rec.t is not None and seq.K is not None:
        want, camera = perspective_projection(points, rec.R, rec.t, seq.intrinsics()), \
            "the perspective images of points with (R, t) and K"
    else:
        want, camera = affine_images(points, images), "an affine image of points"
    off = pixel_rms(images, want)
    if not off < FIT_TOL_PX:
        raise ConformanceError(f"fitted: the model images are not {camera}: off by "
                               f"{off:.2e} px RMS >= {FIT_TOL_PX:g} (fit_px and truth_px "
                               "would score another shape)")


def check_exact(method: Method, rng: np.random.Generator) -> None:
    model = method.exact_model
    seq = model_sequence(model, rng)
    m = with_params(method, getattr(method, "exact_params", {}))
    rec = _run(m, seq, f"noise-free {model} data")
    missing = int((~np.isfinite(rec.points).all(axis=1)).sum())
    if missing:
        raise ConformanceError(f"noise-free {model} data: {missing} of {seq.points} points "
                               "not reconstructed")
    err = align_rms(seq.truth.points, rec.points, mirror=model != "perspective")
    if not err < SHAPE_TOL:
        raise ConformanceError(f"noise-free {model} data: shape error {err:.2e} >= "
                               f"{SHAPE_TOL:g}" + ("" if model != "perspective" else
                                                   " (the mirror image is not accepted)"))
    fit = score(seq, rec)["fit_px"]  # the method's own model images, or its reprojection
    if not (math.isnan(fit) or fit < FIT_TOL_PX):
        raise ConformanceError(f"noise-free {model} data: fitted images off by "
                               f"{fit:.2e} px RMS >= {FIT_TOL_PX:g}")


def check_point_order(method: Method, rng: np.random.Generator) -> None:
    seq = model_sequence(method.exact_model, rng, NOISE_PX)
    perm = rng.permutation(seq.points)
    a = _run(method, seq, "original order")
    b = _run(method, seq.subset(points=perm), "permuted points")
    pa, pb = np.asarray(a.points)[perm], np.asarray(b.points)
    if not np.array_equal(np.isfinite(pa).all(axis=1), np.isfinite(pb).all(axis=1)):
        raise ConformanceError("permuted points: a different set of points is reconstructed")
    err = align_rms(pa, pb, mirror=method.exact_model != "perspective")
    if not err < SHAPE_TOL:
        raise ConformanceError(f"permuted points: the shape differs from the permuted shape "
                               f"by {err:.2e} (aligned RMS) >= {SHAPE_TOL:g}")
    if a.fitted is not None and b.fitted is not None:
        diff = pixel_rms(b.fitted, np.asarray(a.fitted)[:, perm])
        if not diff < FIT_TOL_PX:
            raise ConformanceError(f"permuted points: fitted images differ by {diff:.2e} px "
                                   f"RMS >= {FIT_TOL_PX:g}")


def check_determinism(method: Method, rng: np.random.Generator) -> None:
    seq = model_sequence(method.exact_model, rng, NOISE_PX)
    a = _run(method, seq, "first call")
    b = _run(method, seq, "second call")
    for name in ("points", "R", "t", "fitted"):
        if not _same(getattr(a, name), getattr(b, name)):
            raise ConformanceError(f"determinism: two calls on one sequence give different "
                                   f"{name}")


def check_rejects_nan(method: Method, rng: np.random.Generator) -> None:
    if method.accepts_missing:
        raise CheckSkipped("the method accepts missing entries (NaN marks an unseen point)")
    seq = model_sequence(method.exact_model, rng)
    seq.tracks[1, 2] = np.nan  # Sequence allows NaN: the runner would not pass it here
    _refused(method, seq, "tracks with a NaN entry")


def check_rejects_inf(method: Method, rng: np.random.Generator) -> None:
    seq = model_sequence(method.exact_model, rng)
    seq.tracks[1, 2, 0] = np.inf  # after validation: Sequence itself refuses inf
    _refused(method, seq, "tracks with an inf entry")


def check_too_few(method: Method, rng: np.random.Generator) -> None:
    model = method.exact_model
    errors = (InputError, DegenerateError)
    R, t, _ = Approach(frames=3).poses(3, None)
    X = rng.uniform(-0.5, 0.5, (4, 3))
    X -= X.mean(axis=0)
    still = (np.repeat(R[:1], 3, axis=0), np.repeat(t[:1], 3, axis=0))
    _refused(method, _minimal(model, X, still, "identical frames"),
             "3 identical frames of 4 points (no motion)", errors)
    Xd = X.copy()
    Xd[3] = Xd[2]
    _refused(method, _minimal(model, Xd - Xd.mean(axis=0), (R, t), "3 distinct points"),
             "3 frames of 4 points of which two coincide", errors)
    if model != "perspective":  # a calibrated perspective camera can place a plane
        Xp = X.copy()
        Xp[:, 2] = 0.0
        _refused(method, _minimal(model, Xp - Xp.mean(axis=0), (R, t), "coplanar"),
                 f"3 frames of 4 coplanar points under the {model} camera", errors)


CHECKS: tuple[Check, ...] = tuple(Check(f.__name__, f) for f in (
    check_output, check_fitted, check_exact, check_point_order, check_determinism, check_rejects_nan,
    check_rejects_inf, check_too_few))


# --------------------------------------------------------------------------- entry points
def _expected(method: Method) -> dict:
    """The method's expected_failures, refused when it names an unknown check."""
    expected = dict(getattr(method, "expected_failures", {}) or {})
    names = {c.name for c in CHECKS}
    unknown = sorted(set(expected) - names)
    if unknown:
        raise ConformanceError(f"{type(method).__name__}.expected_failures names unknown "
                               f"checks {unknown}; valid: {', '.join(sorted(names))}")
    return expected


def check_method(method: Method, seed: int = SEED) -> list[tuple[str, str, str]]:
    """Run every check on `method`: a list of (check, status, message) with status one of
    passed, failed, xfailed, xpassed, skipped. An unexpected exception is a failure."""
    expected = _expected(method)
    out = []
    for check in CHECKS:
        reason = expected.get(check.name)
        try:
            check(method, np.random.default_rng(seed))
        except CheckSkipped as exc:
            out.append((check.name, "skipped", str(exc)))
            continue
        except Exception as exc:
            msg = str(exc) if isinstance(exc, ConformanceError) else \
                f"{type(exc).__name__}: {exc}"
            out.append((check.name, "xfailed" if reason else "failed",
                        f"{msg} (expected: {reason})" if reason else msg))
            continue
        out.append((check.name, "xpassed", f"passed, but listed as expected to fail: {reason}")
                   if reason else (check.name, "passed", ""))
    return out


def parametrize_with_checks(methods: Mapping[str, Method] | Iterable[Method]):
    """A pytest.mark.parametrize over (method, check) for every method and check, with
    ids "<name>-<check>"; expected failures are marked xfail(strict=True) with their
    reason, and checks that do not apply skip. `methods`: {name: method} or a list."""
    import pytest  # only for test suites

    items = methods.items() if isinstance(methods, Mapping) else \
        ((type(m).__name__, m) for m in methods)
    params = []
    for name, method in items:
        expected = _expected(method)
        for check in CHECKS:
            marks = [pytest.mark.xfail(reason=expected[check.name], strict=True,
                                       raises=ConformanceError)] \
                if check.name in expected else []
            params.append(pytest.param(method, _skipping(check), marks=marks,
                                       id=f"{name}-{check.name}"))
    return pytest.mark.parametrize("method, check", params)


def _skipping(check: Check) -> Check:
    """The check with CheckSkipped turned into pytest.skip."""
    import pytest

    def run(method: Method, rng: np.random.Generator) -> None:
        try:
            check.run(method, rng)
        except CheckSkipped as exc:
            pytest.skip(str(exc))

    return Check(check.name, run)


def from_overrides(overrides: list[str]) -> Method:
    """The method that `python -m bench OVERRIDES` runs, e.g. method=command
    'method.command="./prog {input} {output}"' method.exact_model=orthographic."""
    from hydra import compose, initialize_config_module

    with initialize_config_module("bench.conf", version_base="1.3"):
        return build_method(compose("config", overrides=overrides).method)


def build_method(config):
    """The method a config with `_target_` describes; ConfigError in one line when its
    module cannot be imported (naming where Python looked) or its constructor refuses."""
    from hydra.errors import InstantiationException
    from hydra.utils import instantiate

    from bench.checks import import_target
    from bench.records import one_line
    from bench.types import ConfigError

    import_target(config.get("_target_"))
    try:
        return instantiate(config, _convert_="all")
    except InstantiationException as exc:
        raise ConfigError(one_line(exc.__cause__ or exc)) from None


def main(argv: list[str] | None = None) -> int:
    """python -m bench.conformance CONFIG.yaml|package.module.Class|OVERRIDE ...: run the
    kit on each method (a method YAML with `_target_`, or a class built with its defaults;
    the arguments holding `=` are together one method, as `python -m bench` composes it)
    and print one line per check. Exit 0 when nothing failed, 1 when a check failed, 2 on
    bad arguments."""
    import argparse
    import sys
    from pathlib import Path

    from omegaconf import OmegaConf

    from bench.checks import import_target
    from bench.types import HarnessError

    parser = argparse.ArgumentParser(
        prog="python -m bench.conformance",
        description="Run the conformance kit on methods and print one line per check "
                    f"({', '.join(c.name for c in CHECKS)}): passed, failed, skipped, xfailed "
                    "(listed in the class's expected_failures) or xpassed (listed, but it "
                    "passed). Exit status 0 when nothing failed or xpassed, 1 otherwise, 2 on "
                    "a bad argument.",
        epilog="The method's module must be importable: run from its folder with PYTHONPATH=. "
               "(see docs/comparing.md).")
    parser.add_argument("methods", nargs="+", metavar="CONFIG.yaml|package.module.Class|OVERRIDE",
                        help="a method YAML whose _target_ names the class (its keys are the "
                             "constructor's parameters), a class, built with its defaults, or "
                             "overrides as for python -m bench (method=command "
                             "method.command=...): the arguments holding '=' are one method")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv).methods
    overrides = [a for a in args if "=" in a]
    args = [a for a in args if "=" not in a] + ([" ".join(overrides)] if overrides else [])
    failed = False
    for arg in args:
        try:
            if "=" in arg:
                method = from_overrides(overrides)
            elif arg.endswith((".yaml", ".yml")):
                method = build_method(OmegaConf.load(Path(arg)))
            else:
                method = import_target(arg)()
        except Exception as exc:  # noqa: BLE001 - reported as a bad argument
            text = " ".join(str(exc).split())
            print(f"error: {arg}: " + (text if isinstance(exc, HarnessError) else
                                      f"{type(exc).__name__}: {text}"), file=sys.stderr)
            return 2
        for check, status, message in check_method(method):
            failed |= status in ("failed", "xpassed")
            print(f"{arg} {check}: {status}" + (f" ({message})" if message else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
