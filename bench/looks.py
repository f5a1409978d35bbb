"""A map's trials in looks: more trials only where a verdict is still open.

A map suite with `looks: [16, 32, 64]` runs the cells of each grid point (a data group,
bench.shards.data_groups: every method and the bound, on the same seeded trials) with the
first look's number of trials. Where a method is still `inconclusive` against the best
and its interval, narrowed as the last look's number of trials would narrow it, could be
settled (reports.map.grid.open_verdicts, could_settle), every cell of that point runs on
to the next look's number, and so on up to the last look; an open verdict that even the
last look could not settle stops the point where it is (a futility stop: it runs fewer
trials, so it cannot add to the wrong verdicts). reports.map judges every look with intervals at LEVEL =
1 - ALPHA / LOOKS, so the chance that a verdict is wrong (worse or equivalent where it is
not) stays at most ALPHA whichever look a point stops at (docs/map.md). A look adds
trials to those run before (trial k's draws depend only on the seed and k); a resumed
run judges the rows it finds stored as if it had just made them.
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from bench.types import ConfigError

METRIC = "shape_rms_mirror"


def looks_of(suite) -> list[int] | None:
    """The suite's looks (increasing numbers of trials), None when it has none; ConfigError
    when they are not up to reports.map.LOOKS increasing integers of at least 2."""
    looks = suite.get("looks")
    if looks is None:
        return None
    from reports.map.grid import LOOKS  # only for a map: it imports matplotlib

    looks = list(looks)
    if (not looks or len(looks) > LOOKS or sorted(set(looks)) != looks
            or not all(isinstance(n, int) and not isinstance(n, bool) and n >= 2
                       for n in looks)):
        raise ConfigError(f"suite.looks={looks!r}; give 1 to {LOOKS} increasing numbers of "
                          "trials of at least 2, e.g. [16, 32, 64]")
    return looks


def trial_value(status: str, value) -> float:
    """A trial's error for a verdict: inf when it failed, NaN when skipped or unscored."""
    if status == "failed":
        return math.inf
    if status in ("ok", "partial") and value not in (None, ""):
        return float(value)
    return math.nan


class Looks:
    """Runs a map's groups of cells look by look (run_groups)."""

    def __init__(self, looks: list[int], stored: Path | None = None):
        self.looks = looks
        # (method label, dataset label) -> {trial: value}; None for the bound's cells
        self.values: dict[tuple[str, str], dict | None] = {}
        if stored is not None and stored.is_file():
            with open(stored, newline="") as fh:
                for row in csv.DictReader(fh):
                    self._add(row["method"], row["dataset"], json.loads(row["method_params"]),
                              int(row["trial"]), trial_value(row["status"], row[METRIC]))

    def _add(self, method: str, dataset: str, params: dict, trial: int, value: float):
        from reports.map.grid import is_bound

        key = (method, dataset)
        if key not in self.values:
            self.values[key] = None if is_bound(method, params) else {}
        if self.values[key] is not None:
            self.values[key][trial] = value

    def open(self, keys: list[tuple[str, str]], trials: int) -> int:
        """How many of the methods of cells `keys` (one grid point) are inconclusive on
        their first `trials` trials and could be settled by the last look."""
        from reports.map.grid import open_verdicts

        columns = [self.values[k] for k in keys if self.values.get(k) is not None]
        if not columns:
            return 0
        values = np.array([[c.get(k, np.nan) for c in columns] for k in range(trials)])
        return open_verdicts(values, self.looks[-1])

    def run_groups(self, groups: list[list], run, cell_keys) -> None:
        """Every group of cells, look by look: run(number, cell, trials, resume) runs a
        cell (number: its place in the suite) to `trials` trials and returns its new
        records; cell_keys(cell) gives its (method, dataset) labels."""
        number = 0
        for group in groups:
            first = number
            for k, trials in enumerate(self.looks):
                for i, cell in enumerate(group, first + 1):
                    for r in run(i, cell, trials, k > 0):
                        self._add(r.method, r.dataset, r.method_params, r.trial,
                                  trial_value(r.status, getattr(r, METRIC)))
                if k + 1 == len(self.looks) or not self.open(
                        [cell_keys(c) for c in group], trials):
                    break
            number = first + len(group)
