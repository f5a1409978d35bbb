"""reports/verdicts.py on hand-made tables: pairing trials, equal to rounding, what fails a
check and the order of the notable rows."""
import numpy as np
import pandas as pd
import pytest

from reports.verdicts import (ROUNDING, VERDICTS, any_regressed, equal_to_rounding, failed,
                              notable, pair_trials)


def test_trials_pair_on_trial_and_seed_only():
    a = pd.DataFrame({"trial": [0, 1, 2], "seed": [5, 6, 7], "value": [1.0, 2.0, 3.0]})
    b = pd.DataFrame({"trial": [1, 2, 3], "seed": [6, 70, 8], "value": [20.0, 30.0, 40.0]})
    p = pair_trials(a, b)  # trial 2 has another seed, trials 0 and 3 are on one side
    assert p.to_dict("list") == {"trial": [1], "seed": [6], "value_a": [2.0],
                                 "value_b": [20.0]}
    assert pair_trials(a, a, suffixes=("_x", "_y")).columns.tolist() == [
        "trial", "seed", "value_x", "value_y"]


@pytest.mark.parametrize("a, b, same", [
    (1.0, 1.0 + 0.5e-9, True),  # within 1e-9 of the larger
    (1.0, 1.0 + 2e-9, False),
    (1e6, 1e6 + 1e-4, True),  # relative: 1e-10 of 1e6
    (0.0, 0.0, True),
    (0.0, 1e-300, False),  # nothing is within a relative precision of zero but zero
    (np.inf, np.inf, False),  # inf - inf is NaN: a failure is never "the same number"
    (np.nan, np.nan, False),
    (-1.0, 1.0, False),
])
@pytest.mark.filterwarnings("ignore:invalid value encountered in subtract")
def test_equal_to_rounding_is_relative_to_the_larger(a, b, same):
    assert ROUNDING == 1e-9  # the baseline's 10 significant digits
    assert bool(equal_to_rounding(a, b)) is same
    assert bool(equal_to_rounding(b, a)) is same


def verdicts(*words):
    return pd.DataFrame({"method": [f"m{k}" for k in range(len(words))], "verdict": words})


@pytest.mark.parametrize("words, regressed, fails", [
    (("unchanged", "improved", "changed", "new", "not judged", "left out"), False, False),
    (("unchanged", "regressed"), True, True),
    (("unchanged", "missing"), False, True),  # a cell that did not run has not passed
    (("not comparable", "improved"), False, True),
    ((), False, False),
])
def test_what_fails_a_check(words, regressed, fails):
    assert any_regressed(verdicts(*words)) is regressed
    assert failed(verdicts(*words)) is fails


def test_notable_rows_are_worst_first_and_stable():
    table = verdicts("unchanged", "improved", "regressed", "new", "unchanged", "missing",
                     "regressed", "something else")
    rows = notable(table)
    assert rows["verdict"].tolist() == ["regressed", "regressed", "missing", "improved",
                                        "new", "something else"]  # unknown words last
    assert rows["method"].tolist() == ["m2", "m6", "m5", "m1", "m3", "m7"]  # ties in order
    assert VERDICTS[0] == "regressed" and VERDICTS[-1] == "unchanged"
