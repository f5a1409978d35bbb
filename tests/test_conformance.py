"""The conformance kit over every method config, and the kit's own ability to fail."""
from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import hydra
import numpy as np
import pytest
from omegaconf import OmegaConf

import bench
from bench.conformance import (CHECKS, ConformanceError, affine_images, check_method,
                               model_sequence, parametrize_with_checks)
from bench.types import Sequence
from methods.affine_iterative import AffineIterative
from methods.weak import Weak

METHOD_DIR = Path(bench.__file__).parent / "conf" / "method"


def configured_methods() -> dict:
    """{config name: method instance} for every YAML in bench/conf/method/ that runs as it
    is (command.yaml needs a program: tests/test_command_method.py checks it with one)."""
    configs = {p.stem: OmegaConf.load(p) for p in sorted(METHOD_DIR.glob("*.yaml"))}
    return {name: hydra.utils.instantiate(cfg) for name, cfg in configs.items()
            if not OmegaConf.missing_keys(cfg)}


def test_every_method_config_is_found():
    names = set(configured_methods())
    assert {"orthographic", "weak", "para", "affine_iterative"} <= names


@parametrize_with_checks(configured_methods())
def test_method_conforms(method, check):
    check(method)


# --------------------------------------------------------------------------- broken methods
@dataclass
class Jittery(Weak):
    """Gives a different answer on every call."""

    calls: list = field(default_factory=list)

    def reconstruct(self, sequence):
        rec = super().reconstruct(sequence)
        self.calls.append(None)
        rec.points = rec.points + 1e-9 * len(self.calls)
        return rec


class OrderDependent(Weak):
    """Treats the first point specially."""

    def reconstruct(self, sequence):
        rec = super().reconstruct(sequence)
        rec.points[0] += 0.1
        return rec


class IgnoresBadValues(Weak):
    """Replaces NaN and inf instead of refusing them."""

    def reconstruct(self, sequence):
        tracks = np.nan_to_num(sequence.tracks, posinf=0.0, neginf=0.0)
        return super().reconstruct(Sequence(sequence.name, tracks, sequence.K))


class ImproperRotations(Weak):
    def reconstruct(self, sequence):
        rec = super().reconstruct(sequence)
        rec.R = rec.R * np.array([1.0, 1.0, -1.0])[:, None]
        return rec


class Mirrored(AffineIterative):
    """Returns the reversed shape of a perspective method."""

    def reconstruct(self, sequence):
        rec = super().reconstruct(sequence)
        rec.points = -rec.points
        return rec


class LooseTolerance(AffineIterative):
    """The iterative method without its exactness parameters (default tol = 1e-4)."""

    exact_params: ClassVar[dict] = {}


class AnswersAnything(Weak):
    """Returns a made-up shape when the data determine none."""

    def reconstruct(self, sequence):
        try:
            return super().reconstruct(sequence)
        except Exception:
            rec = super().reconstruct(model_sequence("weak", np.random.default_rng(0)))
            rec.points = rec.points[:sequence.points]
            return rec


class Bent(Weak):
    """Bends Weak's shape and keeps Weak's fitted images: they no longer image its points."""

    def reconstruct(self, sequence):
        rec = super().reconstruct(sequence)
        x = rec.points[:, 0]
        rec.points[:, 2] += 0.2 * x * x / np.abs(x).max()
        return rec


class FittedTracks(AffineIterative):
    """A perspective method that hands back the tracks as its model images."""

    def reconstruct(self, sequence):
        rec = super().reconstruct(sequence)
        rec.fitted = sequence.tracks.copy()
        return rec


def statuses(method) -> dict:
    return {name: (status, msg) for name, status, msg in check_method(method)}


@pytest.mark.parametrize("method, check, words", [
    (Jittery(), "check_determinism", "different points"),
    (OrderDependent(), "check_point_order", "permuted shape"),
    (IgnoresBadValues(), "check_rejects_nan", "returned a result"),
    (IgnoresBadValues(), "check_rejects_inf", "returned a result"),
    (ImproperRotations(), "check_output", "proper rotation"),
    (Mirrored(), "check_exact", "mirror image is not accepted"),
    (LooseTolerance(), "check_exact", "shape error"),
    (AnswersAnything(), "check_too_few", "identical frames"),
    (Bent(), "check_fitted", "the model images are not an affine image of points"),
    (FittedTracks(), "check_fitted", "not the perspective images of points with (R, t) and K"),
])
def test_kit_catches_broken_methods(method, check, words):
    status, msg = statuses(method)[check]
    assert status == "failed" and words in msg, msg


def test_kit_passes_a_good_method_and_reports_every_check():
    out = check_method(Weak())
    assert [c for c, _, _ in out] == [c.name for c in CHECKS]
    assert all(s == "passed" for _, s, _ in out), out


def test_expected_failures_are_xfailed_or_xpassed():
    class Known(Jittery):
        expected_failures: ClassVar[dict] = {"check_determinism": "draws noise",
                                             "check_output": "listed in error"}

    st = statuses(Known())
    assert st["check_determinism"][0] == "xfailed" and "draws noise" in st["check_determinism"][1]
    assert st["check_output"][0] == "xpassed"


def test_unknown_expected_failure_is_refused():
    class Typo(Weak):
        expected_failures: ClassVar[dict] = {"check_exactness": "typo"}

    with pytest.raises(ConformanceError, match="unknown checks"):
        check_method(Typo())


def test_nan_check_skips_for_methods_accepting_missing_entries():
    class Missing(Weak):
        accepts_missing: ClassVar[bool] = True

    assert statuses(Missing())["check_rejects_nan"][0] == "skipped"


def test_parametrize_ids_name_method_and_check():
    mark = parametrize_with_checks({"w": Weak()})
    ids = [p.id for p in mark.args[1]]
    assert ids == [f"w-{c.name}" for c in CHECKS]


def test_the_command_line_helps_and_names_every_check(capsys):
    from bench.conformance import main

    with pytest.raises(SystemExit) as exit_:
        main(["--help"])
    assert exit_.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "CONFIG.yaml|package.module.Class" in text and "expected_failures" in text
    assert all(c.name in text for c in CHECKS)
    assert main(["methods.weak.Nothing"]) == 2
    assert capsys.readouterr().err.startswith(
        "error: methods.weak.Nothing: module 'methods.weak' (")


def test_the_fitted_check_is_exact_for_affine_images():
    """affine_images recovers images made by known affine maps (to rounding), and leaves the
    residual of images that are not affine."""
    rng = np.random.default_rng(3)
    X = rng.standard_normal((12, 3))
    A, b = rng.standard_normal((4, 2, 3)), rng.standard_normal((4, 2))
    images = X @ A.transpose(0, 2, 1) + b[:, None, :]
    np.testing.assert_allclose(affine_images(X, images), images, atol=1e-12)
    bent = images + 0.01 * (X[:, :1] ** 2)[None]
    assert np.abs(affine_images(X, bent) - bent).max() > 1e-4


def test_a_module_that_cannot_be_imported_is_named_with_where_python_looked(tmp_path):
    """Run from the wrong folder, the kit names the module and the folders it looked in."""
    (tmp_path / "mine.py").write_text("from methods.weak import Weak as Mine\n")
    (tmp_path / "mine.yaml").write_text("_target_: mine.Mine\n")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([sys.executable, "-m", "bench.conformance", "../mine.yaml"],
                       cwd=elsewhere, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip() == (
        f"error: ../mine.yaml: cannot import module 'mine' (_target_ mine.Mine): Python "
        f"looked in {elsewhere}, the installed packages; run from the folder that holds "
        "mine.py (or its package), or add that folder to PYTHONPATH")
    r = subprocess.run([sys.executable, "-m", "bench.conformance", "mine.yaml"],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "mine.yaml check_fitted: passed" in r.stdout, r.stderr
