"""Synthetic results tables with the exact results.csv columns, for tests and examples."""
from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from bench.types import RESULT_COLUMNS, SCHEMA_VERSION

#: The columns the runner writes: the shared ones, then the extras (docs/results.md).
COLUMNS = RESULT_COLUMNS + ("method_params", "dataset_params", "points_total", "ml_ratio",
                            "version", "commit", "schema", "ref_seconds",
                            "completion_seconds", "prepare_seconds")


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


def fixed_results() -> pd.DataFrame:
    """A small hand-made table (for golden texts): on christy[D=3] para has errors
    0.1, 0.2, 0.3, fails trial 3 and is skipped in trial 4, affine_iterative has
    0.05 ... 0.09; dino has no 3-D truth (para: fit_px 1.5, 2.5)."""
    rows = []
    for t, e in enumerate([0.1, 0.2, 0.3, None, None]):
        status = "ok" if e is not None else ("failed" if t == 3 else "skipped")
        rows.append(record(method="para", dataset="christy[D=3]", trial=t, seed=t, status=status,
                           error="" if e is not None else "boom", shape_rms=e, shape_rms_mirror=e,
                           mirror_ok=(t != 1) if e is not None else np.nan,
                           iterations=4 if e is not None else np.nan,
                           seconds=0.001 * (t + 1) if e is not None else np.nan,
                           schema=SCHEMA_VERSION))
    for t, e in enumerate([0.05, 0.06, 0.07, 0.08, 0.09]):
        rows.append(record(method="affine_iterative", dataset="christy[D=3]", trial=t, seed=t,
                           status="ok", error="", shape_rms=e, shape_rms_mirror=e,
                           mirror_ok=True, iterations=7, seconds=0.01, schema=SCHEMA_VERSION))
    for t, e in enumerate([1.5, 2.5]):
        rows.append(record(method="para", dataset="dino", trial=t, seed=t, status="ok", error="",
                           fit_px=e, iterations=1, seconds=0.5, schema=SCHEMA_VERSION))
    return pd.DataFrame(rows, columns=list(COLUMNS))
