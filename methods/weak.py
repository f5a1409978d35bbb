"""Weak perspective factorization: Kanatani et al. (2007) Eq. (38), zeta = t_z / f,
beta = 0, so Pi Pi^T = (1/zeta^2) I with one unknown scale per frame (Eq. 4)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bench.types import Sequence
from methods.core import AffineMethod, Factorization


class WeakModel:
    """Pi Pi^T = a_k I: basis (1, 1, 0), a_k = 1/zeta_k^2."""

    def constraints(self, centroid):
        F = len(centroid)
        return np.tile([1.0, 1.0, 0.0], (F, 1))[:, :, None], np.zeros((F, 3))

    def zeta_beta(self, c, centroid):
        with np.errstate(invalid="ignore", divide="ignore"):
            return 1.0 / np.sqrt(c[:, 0]), np.zeros(len(c))


@dataclass
class Weak(AffineMethod):
    """Weak perspective: needs the principal point; with K it also gives t_z (= f zeta)."""

    camera = "principal_point"
    exact_model = "weak"

    def model(self, sequence: Sequence, W, centroid, basis, scale) -> WeakModel:
        return WeakModel()

    def units(self, sequence: Sequence, centroid):
        K = sequence.intrinsics()
        scale = np.ones((sequence.frames, 2)) if K is None else K[:, [0, 1], [0, 1]]
        return sequence.principal_points(), scale

    def depth(self, fac: Factorization, sequence: Sequence) -> np.ndarray:
        # In normalized coordinates (K known) the focal length is 1, so t_z = zeta (Eq. 38).
        return fac.zeta if sequence.K is not None else np.full(len(fac.zeta), math.nan)
