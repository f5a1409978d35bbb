"""Synthetic results tables with the exact results.csv columns, for tests and examples."""
from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from bench.types import RESULT_COLUMNS, SCHEMA_VERSION

#: The columns the runner writes: the shared ones, then the extras (DESIGN.md "Results").
COLUMNS = RESULT_COLUMNS + ("method_params", "dataset_params", "points_total", "ml_ratio",
                            "version", "commit", "schema", "ref_seconds")


@dataclass
class Cell:
    """One (method, dataset) cell of a synthetic table.

    Errors are error * exp(spread * z), z standard normal; the first `failed` trials
    fail and the next `skipped` are skipped; truth=False leaves the 3-D scores empty.
    """

    method: str
    dataset: str
    error: float = 0.05
    spread: float = 0.3
    failed: int = 0
    skipped: int = 0
    seconds: float = 0.002
    truth: bool = True
    method_params: dict = field(default_factory=dict)
    dataset_params: dict = field(default_factory=dict)


def record(**values) -> dict:
    """One row with every column, empty (NaN) where not given."""
    row = {c: np.nan for c in COLUMNS}
    row.update(values)
    return row


def synthetic_results(cells: list[Cell], trials: int, rng: np.random.Generator,
                      ref_seconds: float = 0.01) -> pd.DataFrame:
    """A results table (len(cells) * trials rows); trial t has seed 100 + t in every cell."""
    rows = []
    for cell in cells:
        for t in range(trials):
            common = dict(method=cell.method, dataset=cell.dataset, trial=t, seed=100 + t,
                          frames=10, points=50, points_total=50, ml_ratio=0.0,
                          method_params=json.dumps(cell.method_params),
                          dataset_params=json.dumps(cell.dataset_params),
                          version="0.1.0", commit="0123abc", schema=SCHEMA_VERSION,
                          ref_seconds=ref_seconds)
            e = cell.error * float(np.exp(cell.spread * rng.standard_normal()))
            seconds = cell.seconds * float(np.exp(0.1 * rng.standard_normal()))
            if t < cell.failed:
                rows.append(record(**common, status="failed", error="DegenerateError: rank < 3",
                                   seconds=seconds))
            elif t < cell.failed + cell.skipped:
                rows.append(record(**common, status="skipped",
                                   error="needs camera intrinsics K; the sequence has none"))
            else:
                shape = dict(shape_rms=e, shape_rms_mirror=e, mirror_ok=True,
                             rot_err_deg=20 * e) if cell.truth else {}
                rows.append(record(**common, status="ok", error="", fit_px=30 * e,
                                   iterations=5, converged=True, seconds=seconds, **shape))
    return pd.DataFrame(rows, columns=list(COLUMNS))
