"""Uncalibrated factorization with the variable symmetric affine camera (Kanatani, Sugaya
and Ackermann 2007, IEICE E90-D(5), Sects. 4-5).

Camera (Eq. 35): Pi_k Pi_k^T = (1/zeta_k^2) I + beta_k^2 t~_k t~_k^T (Eq. 40), with zeta_k and
beta_k free per frame; orthographic, weak and paraperspective images are special cases
(Eqs. 37-39), so all three are reconstructed exactly. Only the principal point is needed:
the focal length is absorbed by zeta and beta (self-calibration). In the basis of the
shared core, B_k = [(1, 1, 0), (t~x^2, t~y^2, t~x t~y)], h_k = 0, c_k = (1/zeta^2, beta^2);
eliminating c_k leaves one constraint per frame, Eq. (41), which the core normalizes to
unit length per frame (the paper's unweighted Eq. 41 weights frame k by t~x^4 + t~y^4,
about |t~_k|^4, which lets the frames far from the principal point decide T alone).

Units: pixels relative to the principal point divided by one scale, the RMS distance of
all tracked points from the principal point (recorded in info["scale"]). It only
conditions the numbers: every step is invariant to it (Eq. 41's row depends only on the
centroid's direction, beta zeta t~ is unit-free), so results agree to rounding for any scale.

Where the metric constraint is weak (the rule, and why). Eq. (41) for frame k says only
that g_k = (u1.T u1, u2.T u2, u1.T u2) has no component along n(theta_k), theta_k the
direction of the centroid t~_k from the principal point: one constraint instead of the two
of weak perspective, because beta_k^2 is free. Its information vanishes with |t~_k| (the
beta column of B_k goes to 0 and theta_k becomes noise) and is thin when theta_k stays
fixed over the sequence (only the orthogonality of the rows rotated by theta is then
constrained). But near the axis the beta term beta_k^2 t~ t~^T is also small: on the axis
the camera *is* weak perspective and Eq. (40) still gives the two weak constraints. So
per frame the question is whether the data can see the beta term, decided by a test:

1. pilot: T from Eq. (41) in every frame (the paper's recipe, on the core);
2. noise: sigma from the residual singular values of W (2F x N, centred):
   sigma^2 = sum_{i>3} s_i^2 / ((2F - 3)(N - 4)) (methods.lowrank.residual_energy);
   first-order covariance of the rows m_k = A^T u_k,
   cov = sigma^2 A^T diag(1/s_1^2, 1/s_2^2, 1/s_3^2) A, hence of g_k;
3. per frame, generalized least squares of Eq. (40) on the pilot's g_k gives beta_k^2 and
   its standard error; the beta term is kept only where beta_k^2 is positive by more than
   Z_BETA = 3 standard errors. Elsewhere its column is switched off (zeroed), so that frame
   contributes the two weak-perspective constraints: the data cannot tell its beta term
   from zero, and beta^2 < 0 is not a camera (this also enforces beta^2 >= 0 where the
   unconstrained estimate violates it, the active constraint of the least squares);
4. final factorization on the core with that per-frame model (the switched frames have
   beta = 0 in info["beta"]; info["beta_frames"] lists the frames that kept the term).

On noise-free images sigma is at rounding level: every frame with beta^2 > 0 keeps
Eq. (41), so the result is the paper's exactly (frames with beta = 0, e.g. weak images, may
go either way; both are exact). With 1 px of noise the test keeps beta in the frames well
off the axis and drops it near it; measured over seeded trials it brings `lateral` from
1.8x to 1.25x the error of para at the true f, `approach` from 1.24x to 1.07x the best
para, and the on-axis `axial` from 1.26x to 1.01x weak, against Eq. (41) in every frame.

"Truly cannot determine": the pilot's constraint matrix (rows P_k G_k) has T as its least
singular vector; if the second-least singular value is within COND_MIN = 5 times the least
(the second-best T fits the constraints less than 25 times worse in squared residual, so
the data's noise cannot tell them apart), Eq. (41) does not determine T, and
DegenerateError is raised instead of testing beta against a meaningless pilot (e.g. all
centroids on one image line through the principal point and rotation only about the
perpendicular image axis: a stretch along the line is absorbed by beta, for any data, weak
ones included). The core raises as well when the null space is exactly larger than one. The
generated `orbit` sequence (the centroid fixed off the axis, rotation about one axis) is
such a case at 1 px of noise: there Eq. (41) alone gives shapes several times worse than
weak perspective, so the method refuses it. t_z is NaN (Sect. 5, indeterminacy 4).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from bench.types import DegenerateError, Sequence
from methods import core, lowrank
from methods.core import AffineMethod

log = logging.getLogger(__name__)

Z_BETA = 3.0  # standard errors by which beta^2 must exceed 0 to keep a frame's beta term
COND_MIN = 5.0  # least ratio of the two smallest singular values of the pilot's constraints


class SymmetricModel:
    """Pi Pi^T = c1 I + c2 t~ t~^T (Eq. 40), the c2 column zeroed where `beta_on` (F,) is
    False. Records the frames whose least-squares c2 is negative (info["negative_beta2"])."""

    def __init__(self, beta_on: np.ndarray):
        self.beta_on = beta_on
        self.info: dict = {}

    def constraints(self, centroid):
        tx, ty, on = centroid[:, 0], centroid[:, 1], self.beta_on
        B = np.zeros((len(centroid), 3, 2))
        B[:, 0, 0] = B[:, 1, 0] = 1.0
        B[:, 0, 1], B[:, 1, 1], B[:, 2, 1] = tx * tx * on, ty * ty * on, tx * ty * on
        return B, np.zeros((len(centroid), 3))

    def zeta_beta(self, c, centroid):
        self.info["negative_beta2"] = np.flatnonzero(c[:, 1] < 0).tolist()
        with np.errstate(invalid="ignore", divide="ignore"):
            return 1.0 / np.sqrt(c[:, 0]), np.sqrt(np.maximum(c[:, 1], 0.0))


def noise_level(W: np.ndarray, s: np.ndarray) -> float:
    """sigma per coordinate from the centred W (2F, N) and its singular values s (of
    core.subspace): the residual of the rank-3 fit has (2F - 3)(N - 4) degrees of freedom;
    0 when it has none."""
    dof = (W.shape[0] - 3) * (W.shape[1] - 4)
    return float(np.sqrt(lowrank.residual_energy(W, s) / dof)) if dof > 0 else 0.0


# C = a11 K11 + a22 K22 + a12 K12, the covariance of (2 m1.dm1, 2 m2.dm2, m1.dm2 + m2.dm1)
_COV = np.array([[4, 0, 0, 0, 0, 0, 0, 0, 1],
                 [0, 0, 0, 0, 4, 0, 0, 0, 1],
                 [0, 0, 2, 0, 0, 2, 2, 2, 0]], dtype=float)


def beta_scores(U: np.ndarray, s: np.ndarray, T: np.ndarray, B: np.ndarray,
                sigma: float) -> np.ndarray:
    """z (F,): beta_k^2 / its standard error, by generalized least squares of Eq. (40) on the
    metric values of M = U A (T = A A^T), with their first-order covariance for noise sigma.

    U (2F, 3), s: singular values of W, B (F, 3, 2): the constraints of SymmetricModel with
    beta in every frame. NaN where the beta column is 0."""
    A, _ = core.rectifier(T)
    M = (U @ A).reshape(-1, 2, 3)  # rows m1, m2 per frame
    Mt = M.transpose(0, 2, 1)
    # Row k of U moves by sigma e V diag(1/s): cov of m = A^T u is sigma^2 A^T diag(1/s^2) A,
    # so a = (m_i^T cov m_j) / sigma^2 and C = cov of g = (m1.m1, m2.m2, m1.m2) / sigma^2.
    a = (M @ ((A.T / s[:3] ** 2) @ A) @ Mt).reshape(-1, 4)[:, [0, 3, 1]]  # a11, a22, a12
    C = (a @ _COV).reshape(-1, 3, 3)
    gram = (M @ Mt).reshape(-1, 4)[:, [0, 3, 1]]  # g
    Bg = np.concatenate([B, gram[..., None]], axis=2)
    try:
        CiBg = np.linalg.solve(C, Bg)
    except np.linalg.LinAlgError:  # a singular covariance (T clipped to rank 2)
        CiBg = np.linalg.pinv(C) @ Bg
    N = B.transpose(0, 2, 1) @ CiBg  # (F, 2, 3): the normal equations [B^T C^-1 B | B^T C^-1 g]
    det = N[:, 0, 0] * N[:, 1, 1] - N[:, 0, 1] * N[:, 1, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        c2 = (N[:, 0, 0] * N[:, 1, 2] - N[:, 1, 0] * N[:, 0, 2]) / det  # Cramer's rule
        return c2 / (sigma * np.sqrt(N[:, 0, 0] / det))  # var(c2) = (N^-1)_11 sigma^2


def beta_model(W: np.ndarray, centroid: np.ndarray, scale: float,
               basis: tuple[np.ndarray, np.ndarray]) -> SymmetricModel:
    """The per-frame model of the module docstring (pilot, noise, beta test) for the centred
    measurements W (2F, N) with basis = core.subspace(W) and centroids (F, 2) in model units
    (`scale` px each)."""
    U, s = basis
    F = len(centroid)
    pilot = SymmetricModel(np.ones(F, bool))
    B, h = pilot.constraints(centroid)
    try:
        T, sv = core.metric_solution(*core.metric_system(U, B, h))
        with np.errstate(divide="ignore", invalid="ignore"):
            cond = float(sv[-2] / sv[-1])
    except DegenerateError:  # the constraints' null space is larger than one
        cond = 1.0
    if not cond >= COND_MIN:
        raise DegenerateError(f"symmetric: Eq. (41) does not determine the metric matrix "
                              f"(second-best solution within {cond:.2g}x of the best, need "
                              f">= {COND_MIN:g}x): the centroids' directions and the rotation "
                              "leave T ambiguous")
    sigma = noise_level(W, s)
    z = beta_scores(U, s, T, B, sigma)
    # A column the core would drop as rounding (centroid on the axis) is off as well.
    seen = (centroid * centroid).sum(axis=1) > core.RANK_TOL * np.sqrt(2.0)
    final = SymmetricModel((z > Z_BETA) & seen)
    final.info = dict(scale=scale, sigma_px=sigma * scale, beta_z=z.tolist(),
                      conditioning=cond, beta_frames=np.flatnonzero(final.beta_on).tolist())
    log.debug("symmetric: beta kept in %d of %d frames", final.beta_on.sum(), F)
    return final


@dataclass
class Symmetric(AffineMethod):
    """Kanatani et al.'s symmetric affine camera: needs only the principal point."""

    camera = "principal_point"
    exact_model = "para"  # and weak and orthographic (special cases)

    def units(self, sequence: Sequence, centroid):
        c = sequence.principal_points()
        x = sequence.tracks
        # RMS distance from the principal point, from sum |x|^2 (vdot: a third of a pass;
        # einsum takes 3x as long) and the centroids; no (F, N, 2) temporary.
        N = x.shape[1]
        sq = np.vdot(x, x) - N * np.einsum("fk,fk->", c, 2 * centroid - c)
        r = float(np.sqrt(max(sq, 0.0) / (x.shape[0] * N)))
        return c, np.full((sequence.frames, 2), r if r > 0 else 1.0)

    def model(self, sequence: Sequence, W, centroid, basis, scale) -> SymmetricModel:
        return beta_model(W, centroid, float(scale[0, 0]), basis)
