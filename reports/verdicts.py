"""The verdict helpers shared by the regression check, the comparison, the history and the
report: pairing trials, "equal to rounding", and whether a verdict table failed."""
from __future__ import annotations

import numpy as np
import pandas as pd

#: Values equal to this relative precision are the same number (the baseline keeps 10
#: significant digits).
ROUNDING = 1e-9
#: A trial of one run is the same trial of another run when these match.
TRIAL_KEY = ("trial", "seed")
#: Verdict words, worst first. `missing`: a baseline cell that did not run; `not comparable`:
#: nothing to pair (its metric, trials or seeds changed); both fail the check, as a
#: regression does. `left out`: absent on purpose (suite.recorded=false, suite.allow_missing).
VERDICTS = ("regressed", "missing", "not comparable", "improved", "changed", "new",
            "not judged", "left out", "unchanged")
FAILING = ("regressed", "missing", "not comparable")


def pair_trials(a: pd.DataFrame, b: pd.DataFrame, on=TRIAL_KEY,
                suffixes: tuple[str, str] = ("_a", "_b")) -> pd.DataFrame:
    """The trials present in both tables (matched by `on`), columns suffixed per side."""
    return a.merge(b, on=list(on), suffixes=suffixes)


def equal_to_rounding(a, b) -> np.ndarray:
    """Elementwise: a and b are the same number to ROUNDING (relative)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return np.abs(a - b) <= ROUNDING * np.maximum(np.abs(a), np.abs(b))


def any_regressed(table: pd.DataFrame) -> bool:
    """Any row of a verdict table (regression.csv) regressed."""
    return bool((table["verdict"] == "regressed").any())


def failed(table: pd.DataFrame) -> bool:
    """The check did not pass: a row regressed, or a cell did not run or could not be
    paired (a check that could not judge has not passed)."""
    return bool(table["verdict"].isin(FAILING).any())


def notable(table: pd.DataFrame) -> pd.DataFrame:
    """The rows of a verdict table that are not `unchanged`, worst first (VERDICTS order)."""
    rows = table[table["verdict"] != "unchanged"]
    rank = rows["verdict"].map({v: i for i, v in enumerate(VERDICTS)}).fillna(len(VERDICTS))
    return rows.iloc[np.argsort(rank.to_numpy(), kind="stable")]
