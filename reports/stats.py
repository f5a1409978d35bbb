"""Statistics of error samples in which a failed trial counts as an infinite error.

Values are extended reals: finite errors, +inf for a failed trial and, in paired
differences, -inf for a trial that only the other side failed. To keep arithmetic
with several infinities defined, a value is read as ``c * L + f`` with L -> infinity
(c in {-1, 0, 1}: the failure count, f: the finite part): a mean or an interpolated
quantile is computed on (c, f) and then taken to the limit, so +inf - inf of two
failures of the same trial is 0, and one failure more on a side makes that side +inf.
On finite data everything equals the plain numpy statistics.
"""
from __future__ import annotations

import math

import numpy as np

#: Bootstrap resamples and seed used by the reports unless told otherwise.
RESAMPLES = 2000
SEED = 0


def parts(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split extended reals x (n,) into failure counts c (n,) and finite parts f (n,)."""
    x = np.asarray(x, dtype=np.float64)
    inf = np.isinf(x)
    return np.where(inf, np.sign(x), 0.0), np.where(inf, 0.0, x)


def limit(c: np.ndarray, f: np.ndarray) -> np.ndarray:
    """The limit of c * L + f for L -> infinity (elementwise)."""
    return np.where(c > 0, np.inf, np.where(c < 0, -np.inf, f))


def mean(x: np.ndarray) -> float:
    """Mean of extended reals x (n,); NaN for an empty sample."""
    if len(x) == 0:
        return np.nan
    c, f = parts(x)
    return float(limit(c.sum(), f.mean()))


def quantile(x: np.ndarray, q: float) -> float:
    """The q-quantile (0..1) of extended reals x (n,), linear interpolation as numpy's
    default ("linear", Hyndman-Fan type 7), taken to the limit next to an infinity."""
    return _sorted_quantile(np.sort(np.asarray(x, dtype=np.float64)), q)


def _sorted_quantile(x: np.ndarray, q: float) -> float | np.ndarray:
    """The quantile of x (n,) sorted, or of each row of x (k, n) sorted along its rows."""
    if x.shape[-1] == 0:
        return np.nan
    pos = q * (x.shape[-1] - 1)
    lo = int(np.floor(pos))
    hi = min(lo + 1, x.shape[-1] - 1)
    w = pos - lo
    c, f = parts(x[..., [lo, hi]])
    out = limit((1 - w) * c[..., 0] + w * c[..., 1], (1 - w) * f[..., 0] + w * f[..., 1])
    return float(out) if out.ndim == 0 else out


def bootstrap_mean(groups: list[tuple[np.ndarray, np.ndarray]],
                   resamples: int = RESAMPLES, seed: int = SEED) -> np.ndarray:
    """Bootstrap distribution (resamples,) of the mean of extended values.

    groups: list of samples as (c, f) parts (see `parts`), each (n_g,); each group is
    resampled within itself (a stratified bootstrap, so that the share of each group
    stays fixed) and the mean is taken over all of them, in the limit L -> infinity.
    The generator is seeded with `seed`. Parts (k, n_g) are k samples drawn alike (the
    same resampled positions in each row): the distributions (k, resamples).
    """
    rng = np.random.default_rng(seed)
    n = sum(np.shape(c)[-1] for c, _ in groups)
    c_sum = np.zeros(resamples)
    f_sum = np.zeros(resamples)
    for c, f in groups:
        idx = rng.integers(0, np.shape(c)[-1], size=(resamples, np.shape(c)[-1]))
        c_sum = c_sum + _resampled_sums(c, idx)
        f_sum = f_sum + _resampled_sums(f, idx)
    return limit(c_sum, f_sum / n)


def _resampled_sums(x: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """x[..., idx] (..., resamples, n) summed over its last axis, a row of zeros as 0. The
    sum is numpy's over the last axis of a 2-D array, pairwise in each row, which a sum
    over the last of three axes is not: it would round differently from one sample."""
    rows = np.reshape(x, (-1, np.shape(x)[-1]))
    out = np.zeros((len(rows), len(idx)))
    live = rows.any(axis=1)
    taken = np.take(rows[live], idx, axis=-1)
    out[live] = taken.reshape(-1, idx.shape[1]).sum(axis=1).reshape(taken.shape[:-1])
    return out.reshape(np.shape(x)[:-1] + (len(idx),))


def mean_ci(groups: list[tuple[np.ndarray, np.ndarray]], level: float = 0.95,
            resamples: int = RESAMPLES, seed: int = SEED) -> tuple:
    """Percentile bootstrap interval (low, high) of the mean of the pooled groups
    ((c, f) parts as for bootstrap_mean; with parts (k, n_g), arrays (k,) of the k
    samples' intervals, each equal to that of the sample alone).

    NaN, NaN for no data; a single value gives a zero-width interval.
    """
    groups = [(np.asarray(c, np.float64), np.asarray(f, np.float64))
              for c, f in groups if np.shape(c)[-1]]
    if not groups:
        return np.nan, np.nan
    means = np.sort(bootstrap_mean(groups, resamples, seed), axis=-1)
    alpha = (1 - level) / 2
    return _sorted_quantile(means, alpha), _sorted_quantile(means, 1 - alpha)


def expanded_level(level: float, n: int) -> float:
    """The level at which a percentile bootstrap interval of the mean of n values covers
    about as often as `level` says: the expanded percentile interval (Hesterberg, "What
    teachers should know about the bootstrap", The American Statistician 69, 2015), whose
    normal quantile is sqrt(n / (n - 1)) times Student's t quantile with n - 1 degrees of
    freedom. The plain percentile interval is too narrow at small n (a 98.3% interval of
    16 values covers about 96.5% of the time on normal data)."""
    if n < 2:
        return level
    from scipy.special import ndtr, stdtrit

    tail = (1 - level) / 2
    z = math.sqrt(n / (n - 1)) * float(stdtrit(n - 1, 1 - tail))
    return 1 - 2 * float(ndtr(-z))


def describe(x: np.ndarray, resamples: int = RESAMPLES, seed: int = SEED) -> dict:
    """mean, median, p90 and the bootstrap 95% interval of the mean of errors x (n,)."""
    low, high = mean_ci([parts(x)], 0.95, resamples, seed)
    return {"mean": mean(x), "median": quantile(x, 0.5), "p90": quantile(x, 0.9),
            "ci95_low": low, "ci95_high": high}
