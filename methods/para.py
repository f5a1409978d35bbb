"""Paraperspective factorization (Poelman and Kanade 1997): Kanatani et al. (2007)
Eq. (37), zeta = t_z / f, beta = 1 / t_z, so that in coordinates normalized by f,
Pi Pi^T = a_k (I + t~ t~^T) with one unknown a_k = 1/t_z^2 per frame (Eq. 5)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bench.types import Sequence
from methods.core import AffineMethod, Factorization


class ParaModel:
    """Pi Pi^T = a_k (I + t~ t~^T) with t~ in focal-length units."""

    def constraints(self, centroid):
        tx, ty = centroid[:, 0], centroid[:, 1]
        B = np.stack([1 + tx**2, 1 + ty**2, tx * ty], axis=1)[:, :, None]
        return B, np.zeros((len(centroid), 3))

    def zeta_beta(self, c, centroid):
        a = c[:, 0]
        with np.errstate(invalid="ignore", divide="ignore"):
            return 1.0 / np.sqrt(a), np.sqrt(a)


@dataclass
class Para(AffineMethod):
    """Paraperspective with an assumed focal length `f` (px; None: the camera's own).

    Kanatani et al. (2007, Fig. 5) vary f to show that the best value is not always the
    true one; with f given only the principal point is needed."""

    exact_model = "para"
    f: float | None = None

    @property
    def camera(self):
        return "intrinsics" if self.f is None else "principal_point"

    def model(self, sequence: Sequence, W, centroid, basis, scale) -> ParaModel:
        return ParaModel()

    def units(self, sequence: Sequence, centroid):
        if self.f is not None:
            return sequence.principal_points(), np.full((sequence.frames, 2), float(self.f))
        K = sequence.intrinsics()
        return K[:, :2, 2], K[:, [0, 1], [0, 1]]

    def depth(self, fac: Factorization, sequence: Sequence) -> np.ndarray:
        return fac.zeta  # zeta = t_z / f with f = 1 in these units
