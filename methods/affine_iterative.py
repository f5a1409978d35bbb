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
from methods import lowrank
from methods.core import checked_tracks, factorize, motion
from methods.para import ParaModel
from methods.weak import WeakModel

log = logging.getLogger(__name__)

BASES = ("para", "weak")
BLOCK = 1 << 18  # entries of a block (2 MiB): in cache, yet several frames per BLAS call
BEHIND = "points behind the camera (1 + eps <= 0)"


@dataclass
class Eps:
    """eps (F, N) = D S^T (Eq. 20: eps_ij = (k_j / t_zj) . P_i) kept as its factors D (F, 3)
    and S (N, 3): every use needs only a block of frames (`eps[b]`, made in cache) or
    products with it, so the iterations never write or read an (F, N) array."""

    D: np.ndarray
    S: np.ndarray

    @classmethod
    def zero(cls, frames: int, points: int) -> "Eps":
        return cls(np.zeros((frames, 3)), np.zeros((points, 3)))

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.D), len(self.S)

    def __getitem__(self, b: slice) -> np.ndarray:
        return self.D[b] @ self.S.T

    def __matmul__(self, other: np.ndarray) -> np.ndarray:
        return self.D @ (self.S.T @ other)

    def __array__(self, dtype=None, copy=None) -> np.ndarray:
        return self.D @ self.S.T


@dataclass
class Branch:
    """One reversal branch: R (F, 3, 3), t (F, 3), points (N, 3), eps (Eq. 20);
    delta: max |eps - the eps of the step that gave it|; right: the right basis of its
    factorization's subspace, the start of the next (methods.lowrank.tracked)."""

    R: np.ndarray
    t: np.ndarray
    points: np.ndarray
    eps: Eps
    delta: float
    right: np.ndarray | None = None
    iterations: int = 1
    converged: bool = False
    failed: str = ""

    def behind(self) -> bool:
        """Whether some point is behind a camera: 1 + eps <= 0 (the next step's `corrected`
        checks its eps as it goes; this is for a branch that stops)."""
        return any((self.eps[b] <= -1.0).any() for b in blocks(*self.eps.shape))


def blocks(frames: int, points: int) -> list[slice]:
    """Slices of frames holding about BLOCK entries of (F, 2, N) each: the per-frame work
    on a block stays in cache, so each W-sized array is read or written once."""
    step = max(1, BLOCK // (2 * points))
    return [slice(i, i + step) for i in range(0, frames, step)]


def corrected(x: np.ndarray, eps: np.ndarray | Eps, base: str, out: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
    """Corrected points s (F, N, 2) by Eq. (19) (para) or (18) (weak), and the reference
    x_0 (F, 2) = sum_i x_i (1 + eps_i) / sum_i (1 + eps_i) that centres them (module doc).

    x: (F, N, 2) normalized image points, fastest as the transpose of an (F, 2, N) array;
    eps: (F, N) array or Eps. s is the transpose of the (F, 2, N) array `out` (new when
    None), i.e. the measurement matrix (2F, N) as `s.transpose(0, 2, 1).reshape(2 * F, N)`
    without a copy; it is made block by block, the only array of its size (a reused `out`
    saves the page faults of a new one, as costly as a pass over it). DegenerateError
    where 1 + eps <= 0 (a point behind a camera)."""
    F, N, _ = x.shape
    x0 = np.empty((F, 2))
    s = np.empty((F, 2, N)) if out is None else out
    for b in blocks(F, N):
        xb, wb, sb = x[b].transpose(0, 2, 1), 1.0 + eps[b], s[b]
        if wb.min() <= 0.0:
            raise DegenerateError(BEHIND)
        x0[b] = (xb @ wb[:, :, None])[:, :, 0] / wb.sum(axis=1)[:, None]
        if base == "para":
            np.subtract(xb, x0[b, :, None], out=sb)
            sb *= wb[:, None, :]
        else:
            np.multiply(xb, wb[:, None, :], out=sb)
            sb -= x0[b, :, None]
    return s.transpose(0, 2, 1), x0


@dataclass
class Solutions:
    """The two reversal solutions (M, S) and (-M, -S) of one affine step: t (F, 3), zeta
    (F,), points S (N, 3) of the first (the second's are -S), rotations R (F, 3, 3) each;
    right: the subspace's right basis (methods.lowrank.tracked)."""

    t: np.ndarray
    zeta: np.ndarray
    points: np.ndarray
    R: tuple[np.ndarray, np.ndarray]
    right: np.ndarray | None

    def branch(self, k: int, previous: np.ndarray | Eps) -> Branch:
        """Solution k (0 or 1) as a Branch, its eps = D_k S_k^T (Eq. 20), with its change
        from `previous` ((F, N) array or Eps) found block by block."""
        S = self.points if k == 0 else -self.points
        eps = Eps(self.depths(k), S)
        # eps - previous as one product with the stacked factors when previous is an Eps
        change = Eps(np.hstack([eps.D, -previous.D]), np.hstack([S, previous.S])) \
            if isinstance(previous, Eps) else None
        top = []
        for b in blocks(*eps.shape):
            d = change[b] if change is not None else eps[b] - previous[b]
            top.append(np.abs(d, out=d).max())
        return Branch(self.R[k], self.t, S, eps, float(np.max(top)), self.right)

    def depths(self, k: int) -> np.ndarray:
        """(F, 3): rows k_j / t_zj of solution k, so that its eps = depths @ S^T (Eq. 20)."""
        return self.R[k][:, 2] / self.zeta[:, None]


def solutions(x: np.ndarray, eps: np.ndarray | Eps, base: str, work: np.ndarray | None = None,
              start: np.ndarray | None = None) -> Solutions:
    """Factorize the corrected points of one affine step from eps (F, N); x: (F, N, 2);
    work: (F, 2, N) buffer for them (corrected); start: the right basis of the previous
    step's subspace (methods.lowrank.tracked)."""
    s, x0 = corrected(x, eps, base, work)
    F = len(s)
    W = s.transpose(0, 2, 1).reshape(2 * F, -1)  # a view (corrected)
    U, sv, right = lowrank.tracked(W, 3, start)
    fac = factorize(W, x0, ParaModel() if base == "para" else WeakModel(), (U, sv))
    t = np.column_stack([fac.t[:, :2], fac.zeta])  # t_z = zeta with f = 1 (Eqs. 37, 38)
    mirror = motion(-fac.M, fac.zeta, fac.beta, x0)
    return Solutions(t, fac.zeta, fac.points, (fac.R, mirror), right)


def children(x: np.ndarray, eps: np.ndarray | Eps, base: str,
             work: np.ndarray | None = None) -> tuple[Branch, Branch]:
    """Both reversal solutions (M, S) and (-M, -S) of one affine step from eps (F, N)."""
    sol = solutions(x, eps, base, work)
    return sol.branch(0, eps), sol.branch(1, eps)


def closest_child(x: np.ndarray, eps: np.ndarray | Eps, base: str,
                  work: np.ndarray | None = None, start: np.ndarray | None = None) -> Branch:
    """The reversal solution of one affine step from eps whose eps is closest to eps
    (Sect. 5), the minimizer of |e_k - eps|^2 = |e_k|^2 - 2 <e_k, eps> + |eps|^2.
    With e_k = D_k S_k^T (D_k = `depths`, S_1 = -S_0): |e_k|^2 = sum D_k (S^T S) * D_k
    and <e_k, eps> = +-sum D_k * (eps S), small products when eps is an Eps.
    work, start: as for `solutions`."""
    sol = solutions(x, eps, base, work, start)
    S = sol.points
    gram, cross = S.T @ S, eps @ S  # (3, 3), (F, 3)
    cost = []
    for k, sign in ((0, 1.0), (1, -1.0)):
        D = sol.depths(k)
        cost.append(np.sum((D @ gram) * D) - 2.0 * sign * np.sum(D * cross))
    return sol.branch(0 if cost[0] <= cost[1] else 1, eps)


def reprojection_rms(branch: Branch, K: np.ndarray, xt: np.ndarray) -> float:
    """RMS over pixel coordinates of the branch's perspective reprojection error
    (bench.scoring's pixel score), block by block; inf when not finite.

    xt: (F, 2, N) observed points in normalized coordinates, x = K^-1 u (the layout of the
    iterations). A pixel residual is K_xy applied to the normalized one, so per frame
    sum_n |K_xy r_n|^2 = tr(K_xy^T K_xy sum_n r_n r_n^T): the tracks themselves, in their
    (F, N, 2) layout, are never read (that costs a strided pass per sweep)."""
    F, N = branch.eps.shape
    P = np.concatenate([branch.R, branch.t[:, :, None]], axis=2)  # (F, 3, 4): [R | t]
    X = np.vstack([branch.points.T, np.ones(N)])
    A = K[:, :2, :2]
    metric = A.transpose(0, 2, 1) @ A  # (F, 2, 2)
    total = 0.0
    for b in blocks(F, N):
        h = (P[b].reshape(-1, 4) @ X).reshape(-1, 3, N)
        with np.errstate(divide="ignore", invalid="ignore"):
            r = h[:, :2] / h[:, 2:]
        r -= xt[b]
        total += float(np.sum(metric[b] * (r @ r.transpose(0, 2, 1))))
    v = math.sqrt(total / (2 * F * N)) if total >= 0 else math.nan
    return v if math.isfinite(v) else math.inf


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

    def _iterate(self, x: np.ndarray, branch: Branch, work: np.ndarray) -> Branch:
        """Iterate one branch of the first factorization (from eps = 0) until
        max |delta eps| < tol, a failure, or max_iterations factorizations.
        work: the (F, 2, N) buffer of the corrected points (corrected)."""
        while True:
            stop = branch.delta < self.tol or branch.iterations >= self.max_iterations
            if not np.isfinite(branch.delta) or (stop and branch.behind()):
                branch.failed = BEHIND
                return branch
            if stop:
                branch.converged = branch.delta < self.tol
                return branch
            try:
                best = closest_child(x, branch.eps, self.base, work, branch.right)
            except DegenerateError as exc:
                branch.failed = str(exc)
                return branch
            best.iterations = branch.iterations + 1
            branch = best

    def reconstruct(self, sequence: Sequence) -> Reconstruction:
        """Perspective shape (N, 3), R (M, 3, 3), t (M, 3) with t_z, in one scale (its fit
        is the perspective reprojection, so `fitted` is None). info: iterations and converged
        of the chosen branch; branch (0: the sign the first factorization gave, 1: its
        reversal), and per branch its reprojection RMS px, iterations, converged, failure;
        eps: the chosen branch's Eps (Eq. 20; np.asarray makes the (F, N) array)."""
        self._validate()
        u = checked_tracks(sequence, self)
        K = np.asarray(sequence.intrinsics())
        Kinv = np.linalg.inv(K)
        # x = K^-1 (u, 1), first two rows, as the transpose of an (F, 2, N) array (corrected).
        xt = Kinv[:, :2, :2] @ u.transpose(0, 2, 1)
        xt += Kinv[:, :2, 2, None]
        x = xt.transpose(0, 2, 1)
        work = np.empty_like(xt)
        first = children(x, Eps.zero(*u.shape[:2]), self.base, work)
        branches = [self._iterate(x, b, work) for b in first]
        del x, work, first
        errors = [math.inf if b.failed else reprojection_rms(b, K, xt) for b in branches]
        del xt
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
                    t_z=best.t[:, 2].tolist(), eps=best.eps)  # np.asarray: (F, N)
        # No `fitted`: the model's own images are the perspective ones the scoring makes.
        return Reconstruction(points=best.points, R=best.R, t=best.t, perspective=True,
                              info=info)

