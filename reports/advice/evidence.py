"""The methods against a reference, on their common points: each method's shape distance
(bench.scoring's similarity alignment, the better of the shape and its mirror, in units of
the reference's RMS radius) on the points that every method which gave a shape and the
reference have, and the verdict of each against the closest: the bootstrap 95% interval
(over the points, paired) of its distance minus the closest's against a minimum effect e:
`closest`, `equivalent` (the interval within +-e), `farther` (above +e) or `inconclusive`;
`failed` for a method that gave no shape. e is the map's (reports.map.grid: RELATIVE x the
closest's + FLOOR), or `margin` when larger: with a reference that lies r from the truth,
a shape d farther from the reference than another may still be as close to the truth when
d <= 2 r (the triangle inequality), so the advice passes twice the reference's typical
error there (the map's bound).
"""
from __future__ import annotations

import numpy as np

from bench.scoring import aligned_residuals
from reports import stats
from reports.compare import verdict
from reports.map.grid import FLOOR, RELATIVE

WORDS = {"better": "closer", "worse": "farther"}


def distances(reference: np.ndarray, shapes: dict[str, np.ndarray | None],
              margin: float = 0.0) -> dict:
    """{method: (distance, verdict, diff_low, diff_high)} of the shapes (N, 3) (None: the
    method failed) against the reference points (N, 3), on the common points, the minimum
    effect at least `margin`; with the number of common points under the key None and the
    minimum effect used under "min_effect"."""
    ran = {m: s for m, s in shapes.items() if s is not None}
    out = {m: (np.nan, "failed", np.nan, np.nan) for m, s in shapes.items() if s is None}
    common = np.isfinite(reference).all(axis=1)
    for s in ran.values():
        common &= np.isfinite(s).all(axis=1)
    out[None] = int(common.sum())
    if not ran or common.sum() < 4:
        return out | {m: (np.nan, "failed", np.nan, np.nan) for m in ran}
    squared = {}
    for m, s in ran.items():
        _, _, best = aligned_residuals(reference[common], s[common])
        squared[m] = (best * best).sum(axis=1)
    names = list(squared)
    e2 = np.stack([squared[m] for m in names])  # (methods, points)
    rms = np.sqrt(e2.mean(axis=1))
    closest = int(np.argmin(rms))
    rng = np.random.default_rng(stats.SEED)
    idx = rng.integers(0, e2.shape[1], size=(stats.RESAMPLES, e2.shape[1]))
    boot = np.sqrt(np.stack([e[idx].mean(axis=1) for e in e2]))  # (methods, resamples)
    diff = boot - boot[closest]
    e = max(RELATIVE * rms[closest] + FLOOR, margin)
    out["min_effect"] = e
    for j, m in enumerate(names):
        low, high = np.quantile(diff[j], [0.025, 0.975])
        word = "closest" if j == closest else verdict(low, high, e)
        out[m] = (float(rms[j]), WORDS.get(word, word), float(low), float(high))
    return out
