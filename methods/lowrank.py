"""The dominant rank-k subspace of a measurement matrix W (m, n), by the cheapest exact path.

Factorization needs only U (m, k), the top-k left singular vectors of W, and the top
singular values (Kanatani et al. 2007, Sect. 5 step 1). Three paths compute them:

- "dense": numpy's thin SVD; all min(m, n) singular values. For small W.
- "gram": the eigenvectors of the small Gram matrix (W W^T if m <= n, else W^T W), cost
  min(m, n)^2 max(m, n); then a Rayleigh-Ritz step on the top l = k + OVERSAMPLE of them
  (one product with W and the SVD of an (m, l) or (l, n) matrix), which gives the singular
  values to ~1e-16 s_1 instead of the ~1e-8 s_1 of square roots of eigenvalues (so the
  rank test s_3 > 1e-10 s_1 of methods.core.factorize stays valid). For a short side.
- "randomized": randomized subspace iteration (Halko, Martinsson and Tropp 2011,
  Alg. 4.4, re-orthonormalizing every product) with l = k + OVERSAMPLE columns drawn from
  a fixed seed (the result is the same run to run) and POWER = q iterations:
  Q = orth(W V), V = orth(W^T Q), starting from V = Omega (n, l); then Rayleigh-Ritz on the
  right basis: the SVD of Y = W V (m, l). That is 2q + 1 products with W (3 for q = 1).

The non-dense paths return the top l singular values only (l = k + OVERSAMPLE, or fewer
when W is smaller); `residual_energy` gives the energy beyond the top k exactly.

Accuracy of "randomized" (the bound the tests check). Let W = U S V^T, V_1 its top-k right
singular vectors, V_2 the rest, g = s_{k+1}/s_k. Since range(V) = range((W^T W)^q Omega),
range(V) contains V_1 + E with E = V_2 S_2^{2q} (V_2^T Omega)(V_1^T Omega)^+ S_1^{-2q},
V_1^T E = 0, so tan theta(V_1, range V) <= |E| <= g^{2q} |(V_2^T Omega)(V_1^T Omega)^+|.
Wedin's sin-theta theorem for W and W P_V (whose residual W V_hat - U_hat S_hat is 0 and
whose other residual is (I - P_V) W^T U_hat) then bounds the left subspace:

    sin theta_max(U_fast, U_dense) <= s_1 |E| / (s_hat_k - 2 s_{k+1}),

and s_i / sqrt(1 + |E|^2) <= s_hat_i <= s_i for i <= k. On noise-free rank-3 data s_4 = 0,
so both agree to rounding. Noise grows like sqrt(m) + sqrt(n), the signal like sqrt(m n),
but perspective keeps g near the depth ratio: on the `approach` scene (1 px noise,
g = 0.06-0.11) q = 1 gives sin theta = 3e-5 to 5e-4 against the dense path, and s_3 to
2e-5 relative, while the dense subspace itself is off the affine one by about g.

The size rule (`choose`; measured with `python -m bench.perf`, see the README): dense SVD
while m n <= DENSE_MAX; else the Gram path while min(m, n) <= GRAM_MAX; else randomized.
Lanczos (scipy.sparse.linalg.svds) was measured slower than "randomized" at every size
(it needs tens of one-column products with W), so it is not a path.
"""
from __future__ import annotations

import numpy as np

from bench.types import ConfigError

PATHS = ("dense", "gram", "randomized")
DENSE_MAX = 5_000    # entries of W up to which the dense SVD is the fastest
GRAM_MAX = 16        # shorter side of W up to which the Gram matrix is the fastest
OVERSAMPLE = 5       # p: l = k + p columns (Halko et al. Sect. 4.2)
POWER = 1            # q: power iterations (Halko et al. Alg. 4.4)
SEED = 2011          # the sketch's fixed seed


def choose(shape: tuple[int, int]) -> str:
    """The path for a W of shape (m, n) (module docstring: the size rule)."""
    m, n = shape
    if m * n <= DENSE_MAX:
        return "dense"
    return "gram" if min(m, n) <= GRAM_MAX else "randomized"


def sketch(n: int, columns: int) -> np.ndarray:
    """The test matrix Omega (n, columns) of the randomized path, from the fixed SEED."""
    return np.random.default_rng(SEED).standard_normal((n, columns))


def _canonical(U: np.ndarray) -> np.ndarray:
    """U with each column's largest-magnitude entry positive: every path gives one sign."""
    i = np.argmax(np.abs(U), axis=0)
    return U * np.where(U[i, np.arange(U.shape[1])] < 0, -1.0, 1.0)


def _orth(Y: np.ndarray) -> np.ndarray:
    return np.linalg.qr(Y)[0]


def _ritz_left(W: np.ndarray, Q: np.ndarray, rank: int) -> tuple[np.ndarray, np.ndarray]:
    """Rayleigh-Ritz on an orthonormal left basis Q (m, l): the SVD of Q^T W (l, n)."""
    Ub, s, _ = np.linalg.svd(Q.T @ W, full_matrices=False)
    return Q @ Ub[:, :rank], s


def _ritz_right(W: np.ndarray, V: np.ndarray, rank: int) -> tuple[np.ndarray, np.ndarray]:
    """Rayleigh-Ritz on an orthonormal right basis V (n, l): the SVD of W V (m, l)."""
    U, s, _ = np.linalg.svd(W @ V, full_matrices=False)
    return U[:, :rank], s


def dense(W: np.ndarray, rank: int) -> tuple[np.ndarray, np.ndarray]:
    """U (m, rank) and all singular values by numpy's thin SVD."""
    U, s, _ = np.linalg.svd(W, full_matrices=False)
    return U[:, :rank], s


def gram(W: np.ndarray, rank: int) -> tuple[np.ndarray, np.ndarray]:
    """U (m, rank) and the top l singular values from the smaller Gram matrix."""
    m, n = W.shape
    columns = min(rank + OVERSAMPLE, m, n)
    if m <= n:
        E = np.linalg.eigh(W @ W.T)[1][:, ::-1][:, :columns]
        return _ritz_left(W, E, rank)
    E = np.linalg.eigh(W.T @ W)[1][:, ::-1][:, :columns]
    return _ritz_right(W, E, rank)


def randomized(W: np.ndarray, rank: int, power: int = POWER
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """U (m, rank), the top l singular values by randomized subspace iteration (module
    docstring; power >= 1) and the right basis V (n, l) of the last Rayleigh-Ritz step."""
    m, n = W.shape
    V = sketch(n, min(rank + OVERSAMPLE, m, n))
    for _ in range(power):
        Q = _orth(W @ V)
        V = _orth((Q.T @ W).T)  # Q^T W is faster than W^T Q for a C-ordered W
    return (*_ritz_right(W, V, rank), V)


def tracked(W: np.ndarray, rank: int = 3, start: np.ndarray | None = None
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """`subspace` for a sequence of nearby matrices (the affine iterations): U, s and a right
    basis V (n, l) to pass as `start` for the next matrix (None off the randomized path).

    With a start: one step of subspace iteration from it, Q = orth(W V), then Rayleigh-Ritz
    on Q, the SVD of Q^T W = U_b s V_b^T: U = Q U_b, next V = V_b^T. Two products with W
    instead of three; over the iterations this continues the power iteration while W
    converges (and is exact on rank-3 W, like every path)."""
    if choose(W.shape) != "randomized":
        return (*subspace(W, rank), None)
    if start is None:
        U, s, V = randomized(W, rank)
        return _canonical(U), s, V
    Q = _orth(W @ start)
    V, s, Ubt = np.linalg.svd((Q.T @ W).T, full_matrices=False)  # tall: 2x faster than wide
    return _canonical(Q @ Ubt.T[:, :rank]), s, V


def subspace(W: np.ndarray, rank: int = 3, path: str | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal U (m, rank) spanning the dominant column space of W (m, n), each column
    signed canonically, and the singular values s (descending; all of them on the dense
    path, the top rank + OVERSAMPLE otherwise). path: one of PATHS, None: `choose`."""
    path = choose(W.shape) if path is None else path
    if path == "dense":
        U, s = dense(W, rank)
    elif path == "gram":
        U, s = gram(W, rank)
    elif path == "randomized":
        U, s, _ = randomized(W, rank)
    else:
        raise ConfigError(f"subspace path {path!r}; valid: {', '.join(PATHS)}")
    return _canonical(U), s


def residual_energy(W: np.ndarray, s: np.ndarray, rank: int = 3) -> float:
    """|W - W_rank|_F^2, the squared singular values beyond the top `rank`: summed directly
    when s holds them all (the dense path: no cancellation on noise-free data), else
    |W|_F^2 - sum_{i<rank} s_i^2 in one pass over W."""
    if len(s) == min(W.shape):
        return float(np.sum(s[rank:] ** 2))
    total = float(np.vdot(W, W))  # 3x faster than einsum on a contiguous W
    return max(total - float(np.sum(s[:rank] ** 2)), 0.0)
