"""Orthographic factorization (Tomasi and Kanade 1992): Kanatani et al. (2007) Eq. (39),
zeta = 1, beta = 0, so Pi Pi^T = I exactly and the world unit is the pixel."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bench.types import Sequence
from methods.core import AffineMethod


class OrthographicModel:
    """Pi Pi^T = I: no unknowns per frame (h = (1, 1, 0), no basis)."""

    def constraints(self, centroid):
        F = len(centroid)
        return np.zeros((F, 3, 0)), np.tile([1.0, 1.0, 0.0], (F, 1))

    def zeta_beta(self, c, centroid):
        F = len(centroid)
        return np.ones(F), np.zeros(F)


@dataclass
class Orthographic(AffineMethod):
    """Tomasi-Kanade: needs nothing of the camera; works in pixels."""

    camera = "none"
    exact_model = "orthographic"

    def model(self, sequence: Sequence, W, centroid, basis, scale) -> OrthographicModel:
        return OrthographicModel()

    def units(self, sequence: Sequence, centroid):
        c = sequence.principal_points()
        F = sequence.frames
        return (np.zeros((F, 2)) if c is None else c), np.ones((F, 2))
