"""Affine iterations (Christy and Horaud 1996): perspective shape and motion by repeating a
weak or paraperspective factorization on perspective-corrected image points.

Notation of Christy-Horaud Sects. 2-3, in normalized camera coordinates x = K^-1 u (focal
length 1). The object frame's origin P_0 is the 3-D centroid of the points, so that
sum_i P_i = 0. With eps_ij = k_j . P_i / t_zj (Eq. 20), perspective is exactly

    weak (13, 14):  x_ij (1 + eps_ij) - x_0j = I_j . P_i,
    para (15, 16):  (x_ij - x_0j)(1 + eps_ij) = I_pj . P_i,

where x_0j = t_j,xy / t_zj is the image of the centroid. The reference x_0j: summing
either equation over i, sum_i P_i = 0 gives sum_i x_ij (1 + eps_ij) = x_0j sum_i (1 + eps_ij),
so x_0j = sum_i x_ij (1 + eps_ij) / sum_i (1 + eps_ij); this makes the corrected points s_ij
(Eqs. 18, 19) centred (their sum is 0) in both bases, as the factorization core needs. The
estimated eps of a centred shape sum to 0 (sum_i k_j . P_i = 0), so the denominator is N and
x_0j is the centroid of the weak-perspective-corrected points x_ij (1 + eps_ij); at the start
(eps = 0) it is the image centroid and the first iteration is the plain factorization.

The algorithm (Sect. 3): eps = 0; s_ij by Eq. (19) (para) or (18) (weak); factorize s with the
shared core (para: ParaModel with reference x_0j; weak: WeakModel); t_zj = zeta_j (f = 1);
new eps by Eq. (20); stop when max |delta eps| < tol or after max_iterations.

Reversal (Sect. 5): s = A S = (-A)(-S). The first factorization gives two branches, (M, S)
and (-M, -S), the rotations of each from Eq. (42) of Kanatani et al. (methods.core.motion;
for -M these are the first's followed by a half turn about (beta t_x, beta t_y, 1)).
Each branch is iterated on its own; at every iteration its factorization again offers both
signs and the branch keeps the child whose eps is closest to its previous eps. At the end the
branch with the smaller full perspective reprojection error on the observed pixels wins.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from bench.types import ConfigError, DegenerateError, Method, Reconstruction, Sequence
from methods.core import checked_tracks, factorize, motion
from methods.para import ParaModel
from methods.weak import WeakModel

log = logging.getLogger(__name__)

BASES = ("para", "weak")


@dataclass
class Branch:
    """One reversal branch: R (F, 3, 3), t (F, 3), points (N, 3), eps (F, N) (Eq. 20)."""

    R: np.ndarray
    t: np.ndarray
    points: np.ndarray
    eps: np.ndarray
    iterations: int = 1
    converged: bool = False
    failed: str = ""


def corrected(x: np.ndarray, eps: np.ndarray, base: str) -> tuple[np.ndarray, np.ndarray]:
    """Corrected points s (F, N, 2) by Eq. (19) (para) or (18) (weak), and the reference
    x_0 (F, 2) = sum_i x_i (1 + eps_i) / sum_i (1 + eps_i) that centres them (module doc).

    x: (F, N, 2) normalized image points; eps: (F, N)."""
    w = 1.0 + eps
    x0 = (x * w[..., None]).sum(axis=1) / w.sum(axis=1)[:, None]
    if base == "para":
        return (x - x0[:, None, :]) * w[..., None], x0
    return x * w[..., None] - x0[:, None, :], x0


def children(x: np.ndarray, eps: np.ndarray, base: str) -> tuple[Branch, Branch]:
    """Both reversal solutions (M, S) and (-M, -S) of one affine step from eps (F, N)."""
    s, x0 = corrected(x, eps, base)
    F = len(s)
    W = s.transpose(0, 2, 1).reshape(2 * F, -1)
    fac = factorize(W, x0, ParaModel() if base == "para" else WeakModel())
    t = np.column_stack([fac.t[:, :2], fac.zeta])  # t_z = zeta with f = 1 (Eqs. 37, 38)
    out = []
    for sign in (1.0, -1.0):
        R = fac.R if sign > 0 else motion(-fac.M, fac.zeta, fac.beta, x0)
        S = sign * fac.points
        out.append(Branch(R, t, S, (S @ R[:, 2].T).T / fac.zeta[:, None]))  # Eq. (20)
    return out[0], out[1]


def reprojection(branch: Branch, K: np.ndarray) -> np.ndarray:
    """Perspective pixels (F, N, 2) of the branch's points under K (F, 3, 3)."""
    Xc = branch.points @ branch.R.transpose(0, 2, 1)  # (F, N, 3)
    Xc += branch.t[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        xn = Xc[..., :2] / Xc[..., 2:3]
    out = xn @ K[:, :2, :2].transpose(0, 2, 1)
    out += K[:, None, :2, 2]
    return out


@dataclass
class AffineIterative(Method):
    """Iterative weak or paraperspective factorization converging to perspective.

    base: "para" (Eq. 19, default) or "weak" (Eq. 18);
    tol: stop when max |delta eps| < tol. A change d of eps moves a corrected point s_ij by
        |x_ij - x_0j| d (para; |x_ij| d for weak), so the default 1e-4 stops once an
        iteration moves the corrected points by under 0.03 px (for a point 300 px from the
        reference), far below 1 px of noise, which itself leaves eps wrong by about 5e-3
        at D = 3. The shape's noise-free error at stopping is about D times the remaining eps
        error (depth = t_z eps): 4e-6 (para) to 1e-5 (weak) at D = 20 with the default,
        ~1e-14 with tol 1e-10;
    max_iterations: the most factorizations per branch (the first counts as 1).

    `exact_params` gives the conformance kit's noise-free exactness check a tolerance at
    which the iteration reaches machine precision.
    """

    camera = "intrinsics"
    exact_model = "perspective"
    exact_params: ClassVar[dict] = {"tol": 1e-10}

    base: str = "para"
    tol: float = 1e-4
    max_iterations: int = 30

    def _validate(self) -> None:
        if self.base not in BASES:
            raise ConfigError(f"affine_iterative: `base` must be one of {', '.join(BASES)}, "
                              f"got {self.base!r}")
        if not (isinstance(self.tol, (int, float)) and self.tol > 0):
            raise ConfigError(f"affine_iterative: `tol` must be a number > 0, got {self.tol!r}")
        if isinstance(self.max_iterations, bool) or not isinstance(self.max_iterations, int) \
                or self.max_iterations < 1:
            raise ConfigError("affine_iterative: `max_iterations` must be an integer >= 1, "
                              f"got {self.max_iterations!r}")

    def _iterate(self, x: np.ndarray, branch: Branch, previous: np.ndarray) -> Branch:
        """Iterate one branch, whose eps came from `previous` (F, N), until
        max |delta eps| < tol, a failure, or max_iterations factorizations."""
        while True:
            delta = float(np.max(np.abs(branch.eps - previous)))
            if not np.isfinite(delta) or np.any(branch.eps <= -1.0):
                branch.failed = "points behind the camera (1 + eps <= 0)"
                return branch
            if delta < self.tol:
                branch.converged = True
                return branch
            if branch.iterations >= self.max_iterations:
                return branch
            try:
                kids = children(x, branch.eps, self.base)
            except DegenerateError as exc:
                branch.failed = str(exc)
                return branch
            # The child most consistent with the previous iteration (Sect. 5).
            best = min(kids, key=lambda b: float(np.sum((b.eps - branch.eps) ** 2)))
            best.iterations = branch.iterations + 1
            previous, branch = branch.eps, best

    def reconstruct(self, sequence: Sequence) -> Reconstruction:
        """Perspective shape (N, 3), R (M, 3, 3), t (M, 3) with t_z, in one scale; fitted
        (M, N, 2) is the perspective reprojection in pixels. info: iterations and converged
        of the chosen branch; branch (0: the sign the first factorization gave, 1: its
        reversal), and per branch its reprojection RMS px, iterations, converged, failure."""
        self._validate()
        u = checked_tracks(sequence, self)
        K = np.asarray(sequence.intrinsics())
        Kinv = np.linalg.inv(K)
        x = u @ Kinv[:, :2, :2].transpose(0, 2, 1)  # K^-1 (u, 1), first two rows
        x += Kinv[:, None, :2, 2]
        start = np.zeros(u.shape[:2])
        branches = [self._iterate(x, b, start) for b in children(x, start, self.base)]
        fitted = [reprojection(b, K) for b in branches]
        errors = [math.inf if b.failed else _rms(f - u) for b, f in zip(branches, fitted)]
        if not any(math.isfinite(e) for e in errors):
            raise DegenerateError(f"affine_iterative: both reversal branches failed "
                                  f"({branches[0].failed}; {branches[1].failed})")
        k = int(np.argmin(errors))
        best = branches[k]
        log.debug("branches: reprojection %s px, iterations %s, chose %d", errors,
                  [b.iterations for b in branches], k)
        info = dict(iterations=best.iterations, converged=best.converged, branch=k,
                    branch_reproj_px=errors,
                    branch_iterations=[b.iterations for b in branches],
                    branch_converged=[b.converged for b in branches],
                    branch_failed=[b.failed for b in branches],
                    t_z=best.t[:, 2].tolist(), eps=best.eps)  # eps: (F, N) array
        return Reconstruction(points=best.points, R=best.R, t=best.t, fitted=fitted[k],
                              perspective=True, info=info)


def _rms(r: np.ndarray) -> float:
    """RMS over coordinates (bench.scoring's pixel-score definition); inf when not finite."""
    v = float(np.sqrt(np.mean(r**2)))
    return v if math.isfinite(v) else math.inf
