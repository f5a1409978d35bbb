"""Filling missing track entries with a low-rank (affine) fit to the observed entries.

The measurement matrix W (2M, N) stacks the tracks (M, N, 2) as rows 2m = x, 2m+1 = y of
frame m. Under an affine camera every trajectory lies in a 3-D affine space, W = U V^T +
m0 1^T with U (2M, 3), V (N, 3) and a per-row translation m0 (2M,) (the affine space
constraint, Kanatani, Sugaya and Ackermann 2007, Eq. (10)); the general mode fits W = U V^T
of rank r, r = 4 being the relaxation used in the matrix-factorization literature
(Buchanan-Fitzgibbon 2005).

Algorithm: damped Wiberg, i.e. Levenberg-Marquardt on the variable-projection cost
(Okatani-Deguchi 2007; Okatani, Yoshida and Deguchi 2011; Hong and Fitzgibbon 2015,
"RW2" / Kaufman approximation). V is eliminated in closed form, v_j = argmin over v of
||w_j - m0 - U v|| on the observed rows of point j, so only U (and m0) are iterated:

    f(U, m0) = sum_j ||P_j (w_j - m0)||^2,   P_j = I_j - U_j (U_j^T U_j)^-1 U_j^T,

with U_j the observed rows of U. The Gauss-Newton matrix is
J^T J = sum_j P_j (x) [v_j; 1][v_j; 1]^T and the gradient J^T r = -sum_j r_j [v_j; 1]^T.
Why this algorithm: alternating least squares (the same two sub-problems in turn) crawls
along the flat valleys of this cost and can stop far from the optimum on the dinosaur
matrix (Buchanan-Fitzgibbon 2005), whereas damped Wiberg reaches the best known optimum
from most starts (Okatani et al. 2011; Hong-Fitzgibbon 2015); here the SVD start reaches
1.08467 px (rank 4) on the dinosaur in 65 iterations, as do random starts. After
each accepted step U is re-orthonormalized and m0 made orthogonal to U; the cost is
invariant under both (the gauge U -> U G, m0 -> m0 + U c), so this only keeps the
problem well conditioned.

Starts: the first from the SVD of the matrix with missing entries filled by row means
(row means as m0 in the affine mode), further ones random orthonormal U drawn from the
given generator; the lowest cost wins, so a fixed seed gives a fixed answer.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from functools import partial

import numpy as np
from scipy.sparse.csgraph import connected_components

from bench.types import ConfigError, DegenerateError, check_array

log = logging.getLogger(__name__)

#: Upper bound on the number of floats of the per-point projector blocks held at once.
_CHUNK_FLOATS = 4_000_000


@dataclass
class Completion:
    """The result of `complete`.

    tracks: (M, N, 2) observed entries unchanged, missing ones filled by the fit;
    rms_observed: sqrt(sum of squared residuals / number of observed x and y entries), px;
    iterations: damped-Wiberg iterations of the winning start; converged: whether it met tol;
    starts: number of starts tried; rms_starts: (starts,) the RMS each start reached.
    """

    tracks: np.ndarray
    rms_observed: float
    iterations: int
    converged: bool
    starts: int
    rms_starts: np.ndarray


def complete(tracks: np.ndarray, rank: int = 3, affine: bool = True, *,
             max_iterations: int = 500, tol: float = 1e-10, starts: int = 1,
             rng: np.random.Generator | None = None) -> Completion:
    """Fit W ~ U V^T (+ m0 1^T when `affine`) to the observed entries of tracks (M, N, 2).

    rank: r, the columns of U; affine: add the per-row translation m0 (rank 3 + centroid
    is the affine camera). starts: 1 = the SVD start only; more add random starts drawn
    from `rng` (required then). Raises DegenerateError when the observed entries cannot
    determine the subspace (see `check_overlap`).
    """
    tracks = check_array("tracks", tracks, (None, None, 2), allow_nan=True)
    M, N, _ = tracks.shape
    if not _is_int(rank) or not 1 <= rank < min(2 * M, N):
        raise ConfigError(f"completion rank: expected an integer in 1..{min(2 * M, N) - 1} "
                          f"for {M} frames x {N} points, found {rank!r}")
    if not _is_int(starts) or starts < 1:
        raise ConfigError(f"completion starts: expected an integer >= 1, found {starts!r}")
    if starts > 1 and rng is None:
        raise ConfigError("completion: random starts (starts > 1) need a numpy Generator rng")
    seen = ~np.isnan(tracks[..., 0])  # (M, N)
    check_overlap(seen, rank, affine)
    W = np.nan_to_num(tracks).transpose(0, 2, 1).reshape(2 * M, N)
    mask = np.repeat(seen, 2, axis=0).astype(np.float64)  # (2M, N)

    fits = []
    for s in range(starts):
        start = _svd_start if s == 0 else partial(_random_start, rng=rng)
        U0, m0 = start(W, mask, rank, affine)
        fits.append(_damped_wiberg(W, mask, U0, m0, affine, max_iterations, tol))
    costs = np.array([f[2] for f in fits])
    U, m, cost, iterations, converged = fits[int(np.argmin(costs))]
    n_obs = mask.sum()
    V = _solve_points(W, mask, U, m)[0]
    filled = np.where(mask > 0, W, U @ V.T + m[:, None])
    out = filled.reshape(M, 2, N).transpose(0, 2, 1).copy()
    rms = math.sqrt(cost / n_obs)
    log.debug("completion rank %d%s: rms %.6g px on %d observed coordinates, %d iterations, "
             "converged %s", rank, " + centroid" if affine else "", rms, int(n_obs), iterations,
             converged)
    return Completion(out, rms, iterations, converged, starts, np.sqrt(costs / n_obs))


def check_overlap(seen: np.ndarray, rank: int, affine: bool) -> None:
    """Raise DegenerateError unless the observed mask seen (M, N) can fix the subspace.

    Necessary counts, with q = rank + 1 in the affine mode and q = rank otherwise (the
    unknowns of one row of [U m0]): every frame sees >= q points; every point is seen in
    >= ceil(rank / 2) frames (its rank coordinates need as many rows); and the frames are
    tied together: groups of frames that share >= q points are merged (q shared points
    fix the relative gauge, rank * q unknowns, rank equations per point) until one group
    remains.
    """
    q = rank + int(affine)
    per_frame = seen.sum(axis=1)
    if per_frame.min() < q:
        m = int(np.argmin(per_frame))
        raise DegenerateError(f"completion: frame {m} sees {int(per_frame[m])} points; a rank-"
                              f"{rank}{' + centroid' if affine else ''} fit needs >= {q} per frame")
    need = math.ceil(rank / 2)
    per_point = seen.sum(axis=0)
    if per_point.min() < need:
        n = int(np.argmin(per_point))
        raise DegenerateError(f"completion: point {n} is seen in {int(per_point[n])} frames; a "
                              f"rank-{rank} fit needs >= {need} per point")
    groups = seen.astype(np.int64)  # (G, N): which points each group of frames sees
    while len(groups) > 1:
        shared = groups @ groups.T
        k, label = connected_components(shared >= q, directed=False)
        if k == len(groups):
            raise DegenerateError(f"completion: the frames fall into {k} groups that share "
                                  f"fewer than {q} points with each other; too little overlap "
                                  "to determine the subspace")
        groups = np.stack([groups[label == g].max(axis=0) for g in range(k)])


# --------------------------------------------------------------------------- internals
def _is_int(x) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, bool)


def _row_means(W, mask):
    return (W * mask).sum(axis=1) / mask.sum(axis=1)


def _svd_start(W, mask, rank, affine):
    """U from the SVD of W with missing entries set to their row mean (m0 = row means)."""
    mean = _row_means(W, mask)
    m = mean if affine else np.zeros(len(W))
    filled = np.where(mask > 0, W, mean[:, None])
    return np.linalg.svd(filled - m[:, None], full_matrices=False)[0][:, :rank], m


def _random_start(W, mask, rank, affine, rng):
    """A random orthonormal U drawn from rng; m0 = row means (affine) or 0."""
    m = _row_means(W, mask) if affine else np.zeros(len(W))
    return np.linalg.qr(rng.standard_normal((len(W), rank)))[0], m


def _solve_points(W, mask, U, m):
    """V (N, r): per point the least-squares coordinates on its observed rows, and the
    inverse Cholesky factors Ci (N, r, r) of the points' U_j^T U_j = (Ci^T Ci)^-1."""
    rows, r = U.shape
    G = (mask.T @ (U[:, :, None] * U[:, None, :]).reshape(rows, r * r)).reshape(-1, r, r)
    Ci = np.linalg.inv(np.linalg.cholesky(G))
    b = ((W - m[:, None]) * mask).T @ U  # (N, r): U_j^T (w_j - m0) on the observed rows
    return np.einsum("jdc,jde,je->jc", Ci, Ci, b), Ci


def _cost(W, mask, U, m):
    try:
        V, Ci = _solve_points(W, mask, U, m)
    except np.linalg.LinAlgError:
        return math.inf, None
    R = mask * (W - m[:, None] - U @ V.T)
    return float((R * R).sum()), (V, R, Ci)


def _normal_equations(mask, U, V, R, Ci, affine):
    """Gauss-Newton matrix H and gradient g over the rows of [U m0] (row-major).

    P_j = D_j - L_j L_j^T with D_j the diagonal mask of point j and L_j = U_j Ci_j^T, so
    H = sum_j D_j (x) v_j v_j^T, block-diagonal over the rows, minus K K^T, the columns of
    K being L_j[:, c] (x) v_j: one matrix product rather than a 2M x 2M projector a point.
    """
    rows, r = U.shape
    Ve = np.hstack([V, np.ones((len(V), 1))]) if affine else V  # (N, q)
    q = Ve.shape[1]
    H = np.zeros((rows, q, rows, q))
    vv = (Ve[:, :, None] * Ve[:, None, :]).reshape(len(Ve), q * q)
    H[np.arange(rows), :, np.arange(rows), :] = (mask @ vv).reshape(rows, q, q)
    H = H.reshape(rows * q, rows * q)
    L = (U @ Ci.transpose(0, 2, 1)).transpose(1, 2, 0) * mask[:, None, :]  # (2M, r, N)
    VeT = Ve.T
    step = max(1, _CHUNK_FLOATS // (rows * q * r))
    for s in range(0, len(V), step):
        K = (L[:, None, :, s:s + step] * VeT[None, :, None, s:s + step]).reshape(rows * q, -1)
        H -= K @ K.T
    g = -(R @ Ve)  # (2M, q)
    return H, g.reshape(-1)


def _damped_wiberg(W, mask, U, m, affine, max_iterations, tol):
    """Levenberg-Marquardt on f(U, m0); returns (U, m0, cost, iterations, converged)."""
    rows, r = U.shape
    cost, parts = _cost(W, mask, U, m)
    if parts is None:
        raise DegenerateError("completion: the observed entries of some point do not determine "
                              "its coordinates in the starting subspace (rank-deficient data)")
    V, R, Ci = parts
    lam, it = 1e-3, 0
    floor = 1e-24 * max(1.0, float((W * W * mask).sum()))
    converged = cost <= floor
    while it < max_iterations and not converged:
        it += 1
        H, g = _normal_equations(mask, U, V, R, Ci, affine)
        scale = np.trace(H) / len(H) or 1.0  # damping relative to the curvature
        while True:
            step = np.linalg.solve(H + lam * scale * np.eye(len(H)), -g).reshape(rows, -1)
            Un, mn = _retract(U + step[:, :r], m + step[:, r] if affine else m)
            new, parts = _cost(W, mask, Un, mn)
            if new < cost:
                converged = cost - new <= tol * cost or new <= floor
                U, m, cost, (V, R, Ci) = Un, mn, new, parts
                lam = max(lam / 10, 1e-12)
                break
            lam *= 10
            if lam > 1e12:  # no descent direction left: a minimum to machine precision
                converged = True
                break
    return U, m, cost, it, converged


def _retract(U, m):
    """Orthonormal U and m0 orthogonal to it (same cost: the gauge of U V^T + m0)."""
    Q = np.linalg.qr(U)[0]
    return Q, m - Q @ (Q.T @ m)
