"""The recommended camera model, from two kinds of evidence (docs/advice.md):

1. measured on the sequence: each method's shape distance to COLMAP's reconstruction on
   the common points and its verdict against the closest (reports.advice.evidence); only
   the closest and the methods `equivalent` to it stay in (`inconclusive`, `farther` and
   `failed` are out: the data do not show them as close);
2. the map at the nearest grid point (reports.advice.position): its verdict for each
   method (best, equivalent, inconclusive, unrecovered, worse, failed), from the trials of
   the map run with their truth.

Of the methods still in, the one with the best map verdict there wins, ties by the
measured distance; when the sequence lies outside the grid the map does not speak for it,
and the measured closest wins. So the map decides among the methods that the measurement
finds equivalent (where the map's many paired trials with their truth can tell them
apart); a method the map prefers but the data do not show close is not recommended.
"""
from __future__ import annotations

import math

#: The map's verdicts, best first.
MAP_ORDER = ("best", "equivalent", "inconclusive", "unrecovered", "worse", "failed")
#: Measured verdicts that keep a method in.
KEPT = ("closest", "equivalent")


def recommend(measured: dict, distance: dict, map_verdicts: dict | None
              ) -> tuple[str | None, list[str]]:
    """(the recommended method or None, the reasons as sentences). measured / distance:
    {method: measured verdict / distance to COLMAP}; map_verdicts: {method: the map's
    verdict at the nearest grid point}, None outside the grid."""
    kept = [m for m in measured if measured[m] in KEPT]
    out = [m for m in measured if m not in kept]
    if not kept:
        return None, ["no method gave a shape close enough to COLMAP's to be judged"]
    reasons = []
    if out:
        reasons.append(f"measured against COLMAP's reconstruction, {_list(out)} "
                       f"{'is' if len(out) == 1 else 'are'} out: "
                       + "; ".join(f"{m} {measured[m]}" for m in out))
    if map_verdicts is None:
        won = min(kept, key=lambda m: distance[m])
        reasons.append(f"the sequence lies outside the map's grid, so the map does not "
                       f"decide: {won} is the closest to COLMAP ({distance[won]:.4g})")
        return won, reasons

    def rank(m: str) -> tuple:
        v = map_verdicts.get(m, "failed")
        return MAP_ORDER.index(v) if v in MAP_ORDER else len(MAP_ORDER), distance[m]

    won = min(kept, key=rank)
    reasons.append(f"of {_list(kept)}, {'the closest' if len(kept) == 1 else 'equivalent'} "
                   f"by the measurement, the map says "
                   f"{map_verdicts.get(won, 'nothing')} for {won} at the nearest grid point"
                   + ("" if len(kept) == 1 else
                      "; " + ", ".join(f"{m}: {map_verdicts.get(m, 'not on the map')}"
                                       for m in kept if m != won)))
    if math.isfinite(distance[won]):
        reasons.append(f"{won}'s shape lies {distance[won]:.4g} (RMS radii) from COLMAP's")
    return won, reasons


def _list(items: list[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]
