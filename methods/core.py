"""The factorization core shared by every affine method.

Notation after Kanatani, Sugaya and Ackermann (2007), "Uncalibrated factorization using a
variable symmetric affine camera" (IEICE E90-D(5)): frame k has image coordinates x_kn
(relative to the principal point, in the units the model works in), centroid t~_k
(Eq. 12), and the symmetric affine camera (Eq. 36)

    Pi_k = (1/zeta_k) [I_2 | -beta_k t_k,xy],   so   Pi_k Pi_k^T = (1/zeta_k^2) I + beta_k^2 t~ t~^T

(Eq. 40). Orthographic, weak and paraperspective projection are the special cases of
Eqs. (37)-(39). A model says, per frame, which matrices Pi Pi^T it admits: a known part h_k
plus the span of basis vectors B_k (in the coordinates (g11, g22, g12) of a symmetric 2x2
matrix) with unknown coefficients c_k. The core then runs the recipe of Sect. 5:

1. centroid and the rank-3 subspace U of the centred measurement matrix W (Eqs. 12-17);
2. the metric matrix T from the metric constraint U_k^T T U_k = Pi_k Pi_k^T (Eq. 23) by
   linear least squares, with the unknown c_k eliminated by projecting each frame's
   constraint onto the orthogonal complement of span(B_k) (for the symmetric camera this is
   Eq. (41), normalized to unit length per frame), then c_k by least squares (Eq. 40);
3. T = A A^T with negative eigenvalues clipped to zero (Sect. 6), M = U A (Eq. 17);
4. rotations from Eq. (42), made orthogonal by SVD;
5. M recomputed from the rotations (Eqs. 11, 36); 6. shape S = M^+ W (Eq. 13).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from bench.types import DegenerateError, InputError, Method, Reconstruction, Sequence
from methods import lowrank

# Index pairs of the 6 unique entries of a symmetric 3x3 T, and (g11, g22, g12) of Pi Pi^T.
_TRI = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
RANK_TOL = 1e-9


class Model(Protocol):
    """What an affine camera model states: its metric constraints and its zeta, beta."""

    def constraints(self, centroid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(B (F, 3, k), h (F, 3)): admissible Pi Pi^T = h + B c per frame.

        Zero columns of B are ignored (a model may switch a term off per frame)."""

    def zeta_beta(self, c: np.ndarray, centroid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """zeta (F,), beta (F,) of Eq. (36) from the coefficients c (F, k)."""


@dataclass
class Factorization:
    """Result of `factorize` for F frames and N points (model units).

    R: (F, 3, 3); t: (F, 3) with t_z NaN (the core cannot know it); points: (N, 3);
    zeta, beta: (F,); M: (2F, 3) motion (rows Pi_k R_k); T: (3, 3) metric matrix as solved;
    clipped: number of negative eigenvalues of T set to zero. The model's images are
    `images(M, points, centroid)`.
    """

    R: np.ndarray
    t: np.ndarray
    points: np.ndarray
    zeta: np.ndarray
    beta: np.ndarray
    M: np.ndarray
    T: np.ndarray
    clipped: int
    singular_values: np.ndarray = field(repr=False)


def centroids(x: np.ndarray) -> np.ndarray:
    """Image centroids (F, 2) of points x (F, N, 2) (Eq. 12): a BLAS product, ~10x faster
    than x.mean(axis=1). Non-finite exactly where a frame has a NaN or inf entry (pixel
    values cannot overflow the sum), so it doubles as the completeness check."""
    return (np.ones((1, x.shape[1])) @ x)[:, 0] / x.shape[1]


def measurement_matrix(x: np.ndarray, origin: np.ndarray | None = None,
                       scale: np.ndarray | None = None, centroid: np.ndarray | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Centred measurement matrix W (2F, N) (rows x_1, y_1, x_2, ...) and centroid (F, 2)
    of image points x (F, N, 2) (Eqs. 9, 12, 13), optionally of (x - origin) / scale
    (origin, scale: (F, 2)) without forming that (F, N, 2) array; centroid: centroids(x)
    when the caller has it already.

    W is the only array of its size made, by one centring transposed copy and one in-place
    scaling."""
    F, N, _ = x.shape
    centroid = centroids(x) if centroid is None else centroid
    W = np.empty((F, 2, N))
    np.subtract(x.transpose(0, 2, 1), centroid[:, :, None], out=W)
    if origin is not None:
        centroid = centroid - origin
    if scale is not None:
        W /= scale[:, :, None]
        centroid = centroid / scale
    return W.reshape(2 * F, N), centroid


def subspace(W: np.ndarray, rank: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal basis U (2F, rank) of the dominant column space of W and the singular
    values, descending (Sect. 5 step 1: the eigenvectors of C = W W^T, Eq. 14).

    By the cheapest path for W's size (methods.lowrank: dense SVD, Gram matrix or
    randomized subspace iteration); s holds all values on the dense path and at least the
    top rank + 1 otherwise; methods.lowrank.residual_energy gives the energy beyond rank."""
    return lowrank.subspace(W, rank)


_I, _J = (np.array(v) for v in zip(*_TRI))
_TWICE_OFF = np.where(_I == _J, 1.0, 2.0)  # T's off-diagonal entries appear twice


def _metric_rows(U: np.ndarray) -> np.ndarray:
    """G (F, 3, 6): (u1.T u1, u2.T u2, u1.T u2) as linear maps of T's 6 unique entries."""
    u1, u2 = U[0::2], U[1::2]
    o12 = u1[:, :, None] * u2[:, None, :]
    return np.stack([(u1[:, :, None] * u1[:, None, :])[:, _I, _J] * _TWICE_OFF,
                     (u2[:, :, None] * u2[:, None, :])[:, _I, _J] * _TWICE_OFF,
                     (o12 + o12.transpose(0, 2, 1))[:, _I, _J] * (_TWICE_OFF / 2)], axis=1)


def _complement(B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """P (F, 3, 3): orthogonal projectors onto the complement of span(B_k) per frame, and
    the pseudo-inverses B_k^+ (F, k, 3) (singular values above RANK_TOL times the largest),
    from one batched SVD."""
    F, _, k = B.shape
    if k == 0:
        return np.broadcast_to(np.eye(3), (F, 3, 3)), np.zeros((F, 0, 3))
    u, s, vt = np.linalg.svd(B, full_matrices=True)  # u (F, 3, 3), s (F, k)
    keep = s > RANK_TOL * np.maximum(s[:, :1], 1e-300)
    uc = u * (np.arange(3)[None, :] >= keep.sum(axis=1)[:, None])[:, None, :]
    inv = np.divide(1.0, s, out=np.zeros_like(s), where=keep)
    return uc @ uc.transpose(0, 2, 1), (vt.transpose(0, 2, 1) * inv[:, None, :]) @ \
        u[:, :, :k].transpose(0, 2, 1)


def _system(U: np.ndarray, P: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """metric_system from the projectors P of _complement."""
    return (P @ _metric_rows(U)).reshape(-1, 6), (P @ h[..., None]).reshape(-1)


def metric_system(U: np.ndarray, B: np.ndarray, h: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The stacked metric constraints A (3F, 6), b (3F,) on T's 6 unique entries tau:
    A tau = b is P_k G_k tau = P_k h_k for every frame (Eq. 23 with c_k eliminated)."""
    return _system(U, _complement(B)[0], h)


def metric_matrix(U: np.ndarray, B: np.ndarray, h: np.ndarray) -> np.ndarray:
    """T (3, 3) minimizing sum_k |P_k (G_k tau - h_k)|^2 (Eq. 23 with c_k eliminated)."""
    return metric_solution(*metric_system(U, B, h))[0]


def metric_solution(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """T (3, 3) minimizing |A tau - b| over T's unique entries tau (metric_system), and the
    singular values of A (descending).

    When b is 0 the constraint is homogeneous and T is the unit-norm minimizer (its scale
    is the free scale of the reconstruction), signed to have positive trace."""
    if np.abs(b).max(initial=0.0) == 0.0:
        _, s, vt = np.linalg.svd(A, full_matrices=False)
        if len(s) < 6 or s[-2] <= 1e-10 * s[0]:
            raise DegenerateError("metric constraints: the data do not determine the metric "
                                  "matrix T (its null space has dimension > 1)")
        tau = vt[-1]
    else:
        tau, _, rank, s = np.linalg.lstsq(A, b, rcond=None)
        if rank < 6:
            raise DegenerateError(f"metric constraints: rank {rank} < 6; the data do not "
                                  "determine the metric matrix T")
    T = np.zeros((3, 3))
    for v, (i, j) in zip(tau, _TRI):
        T[i, j] = T[j, i] = v
    return (T if np.trace(T) >= 0 else -T), s


def rectifier(T: np.ndarray) -> tuple[np.ndarray, int]:
    """A with T ~ A A^T (Eq. 24), negative eigenvalues clipped to 0 (Sect. 6); and how many
    were clipped. Raise DegenerateError when fewer than 2 positive eigenvalues remain."""
    w, Q = np.linalg.eigh(T)
    clipped = int((w < 0).sum())
    w = np.clip(w, 0.0, None)
    if (w > 1e-12 * max(w.max(), 1e-300)).sum() < 2:
        raise DegenerateError("metric matrix T has fewer than two positive eigenvalues: "
                              "the shape is degenerate (collinear)")
    return Q * np.sqrt(w), clipped


def motion(M: np.ndarray, zeta: np.ndarray, beta: np.ndarray,
           centroid: np.ndarray) -> np.ndarray:
    """Rotations R (F, 3, 3) from the motion matrix M (2F, 3) by Eq. (42), each made
    orthogonal (and proper) by SVD. t_x = zeta t~_x, t_y = zeta t~_y (Sect. 5 step 4)."""
    m1, m2 = M[0::2], M[1::2]
    p, q = beta * zeta * centroid[:, 0], beta * zeta * centroid[:, 1]
    # Eq. (42), L (r1, r2, r3) = (a, b, c) with L = [[1, 0, -p], [0, 1, -q], [p, q, 1]],
    # solved by substitution: r1 = a + p r3, r2 = b + q r3, r3 = (c - p a - q b) / (1 + p^2 + q^2).
    F = len(M) // 2
    Rraw = np.empty((F, 3, 3))
    a, b = zeta[:, None] * m1, zeta[:, None] * m2
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):  # c = zeta^2 m1 x m2 (np.cross: 5x slower)
        Rraw[:, 2, i] = zeta**2 * (m1[:, j] * m2[:, k] - m1[:, k] * m2[:, j])
    Rraw[:, 2] -= p[:, None] * a + q[:, None] * b
    Rraw[:, 2] /= (1.0 + p * p + q * q)[:, None]
    Rraw[:, 0] = a + p[:, None] * Rraw[:, 2]
    Rraw[:, 1] = b + q[:, None] * Rraw[:, 2]
    u, _, vt = np.linalg.svd(Rraw)
    d = np.sign(np.linalg.det(u @ vt))
    u[:, :, 2] *= d[:, None]
    return u @ vt


def model_motion(R: np.ndarray, zeta: np.ndarray, beta: np.ndarray,
                 centroid: np.ndarray) -> np.ndarray:
    """Motion matrix M (2F, 3) with rows Pi_k R_k of Eq. (36) (Sect. 5 step 5)."""
    p, q = beta * zeta * centroid[:, 0], beta * zeta * centroid[:, 1]
    m1 = (R[:, 0] - p[:, None] * R[:, 2]) / zeta[:, None]
    m2 = (R[:, 1] - q[:, None] * R[:, 2]) / zeta[:, None]
    return np.stack([m1, m2], axis=1).reshape(-1, 3)


def shape(M: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Least-squares shape S^T (N, 3) with W ~ M S (Sect. 5 step 6: S = M^+ W).

    M^+ is 3 x 2F, so this is one pass over W and no copy of it."""
    return (np.linalg.pinv(M) @ W).T


def images(M: np.ndarray, points: np.ndarray, centroid: np.ndarray) -> np.ndarray:
    """Model images (F, N, 2): centroid + M S, as one product (F, 8) @ (8, 2N) whose
    output is the (F, N, 2) array itself (F small products of (N, 3) by (3, 2) take 3x
    as long): row k holds (M_k, t~_k) by coordinate, the right factor S^T and ones
    interleaved by coordinate, zero where the coordinates differ."""
    F, N = len(centroid), len(points)
    left = np.empty((F, 4, 2))
    left[:, :3] = M.reshape(F, 2, 3).transpose(0, 2, 1)
    left[:, 3] = centroid
    right = np.zeros((4, 2, N, 2))
    right[:3, 0, :, 0] = right[:3, 1, :, 1] = points.T
    right[3, 0, :, 0] = right[3, 1, :, 1] = 1.0
    return (left.reshape(F, 8) @ right.reshape(8, 2 * N)).reshape(F, N, 2)


def factorize(W: np.ndarray, centroid: np.ndarray, model: Model,
              basis: tuple[np.ndarray, np.ndarray] | None = None) -> Factorization:
    """Euclidean factorization of the centred measurements W (2F, N) under `model`.

    centroid (F, 2) is the reference image point t~ of every frame (the image centroid for
    the plain methods; the corrected reference x_0j for the affine iterations); basis:
    subspace(W) when the caller has it already."""
    U, s = subspace(W) if basis is None else basis
    if len(s) < 3 or s[2] <= 1e-10 * s[0]:
        raise DegenerateError("the centred measurements have rank < 3: the points are "
                              "coplanar or the motion is degenerate; shape is not determined")
    B, h = model.constraints(centroid)
    P, B_plus = _complement(B)
    T, _ = metric_solution(*_system(U, P, h))
    A, clipped = rectifier(T)
    M = U @ A
    # Eq. (40) by least squares: Pi Pi^T = h + B c, with g = (u1.Tu1, u2.Tu2, u1.Tu2).
    g = np.stack([(M[0::2] ** 2).sum(1), (M[1::2] ** 2).sum(1),
                  (M[0::2] * M[1::2]).sum(1)], axis=1)
    c = (B_plus @ (g - h)[..., None])[..., 0]
    zeta, beta = model.zeta_beta(c, centroid)
    bad = ~(np.isfinite(zeta) & (zeta > 0))
    if bad.any():
        raise DegenerateError(f"frame {int(np.argmax(bad))}: the metric constraints give no "
                              "positive scale 1/zeta^2; the configuration is degenerate")
    # A is known up to sign: -A gives the mirror solution (Sect. 5, indeterminacy 3), whose
    # Eq. (42) rotations are these followed by a half turn about (beta t_x, beta t_y, 1).
    R = motion(M, zeta, beta, centroid)
    M = model_motion(R, zeta, beta, centroid)
    points = shape(M, W)
    t = np.column_stack([zeta * centroid[:, 0], zeta * centroid[:, 1],
                         np.full(len(zeta), math.nan)])
    return Factorization(R, t, points, zeta, beta, M, T, clipped, s)


def check_complete(values: np.ndarray, method: Method) -> None:
    """InputError unless `values` (the tracks, or a sum of them) are all finite."""
    if not np.isfinite(values).all():
        raise InputError(f"{type(method).__name__}: tracks have missing or non-finite "
                         "entries; this method needs complete tracks (use missing=block or "
                         "missing=complete)")


def checked_tracks(sequence: Sequence, method: Method) -> np.ndarray:
    """The sequence's tracks (M, N, 2), refused with InputError unless complete and finite."""
    x = sequence.tracks
    check_complete(centroids(x), method)  # one pass and no (M, N, 2) temporary
    return x


class AffineMethod(Method):
    """An affine factorization method: its model, and how pixels map to model units.

    Subclasses implement `units(sequence, centroid)`, given the image centroids (F, 2) in
    pixels: the per-frame origin c (F, 2) and scales (F, 2) with x_model = (u - c) / scale
    (e.g. the principal point and the focal lengths, for normalized camera coordinates), and `model(sequence, W, centroid, basis, scale)`, the
    camera model; it may depend on the data (the symmetric camera decides per frame from W,
    its subspace basis = (U, s) and the units' scale). Diagnostics in the model's `info`
    dict join the result's info."""

    def model(self, sequence: Sequence, W: np.ndarray, centroid: np.ndarray,
              basis: tuple[np.ndarray, np.ndarray],
              scale: np.ndarray) -> Model:  # pragma: no cover
        raise NotImplementedError

    def units(self, sequence: Sequence,
              centroid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
        raise NotImplementedError

    def depth(self, fac: Factorization, sequence: Sequence) -> np.ndarray:
        """t_z (F,) in model units, NaN when the model cannot know it."""
        return np.full(len(fac.zeta), math.nan)

    def reconstruct(self, sequence: Sequence) -> Reconstruction:
        x = sequence.tracks
        raw = centroids(x)
        check_complete(raw, self)
        c, scale = self.units(sequence, raw)
        W, centroid = measurement_matrix(x, c, scale, raw)  # of x_model = (x - c) / scale
        basis = subspace(W)
        model = self.model(sequence, W, centroid, basis, scale)
        fac = factorize(W, centroid, model, basis)
        del W  # (2F, N): only the (F, N, 2) fitted images outlive this call
        t = fac.t.copy()
        t[:, 2] = self.depth(fac, sequence)
        # The model's images straight in pixels: u = c + scale * (t~ + M S), in one array.
        fitted = images(fac.M * scale.reshape(-1, 1), fac.points, c + scale * centroid)
        info = dict(zeta=fac.zeta.tolist(), beta=fac.beta.tolist(), clipped=fac.clipped,
                    degenerate=fac.clipped > 0, **getattr(model, "info", {}))
        return Reconstruction(points=fac.points, R=fac.R, t=t, fitted=fitted, info=info)
