"""The map's stopping rule (bench.looks): more trials only where a verdict is open, and
a wrong verdict at most as often as reports.map.ALPHA, on seeded cases whose answer is known."""
import csv

import numpy as np
import pytest

from bench.looks import Looks, looks_of
from bench.records import Record, ResultsFile
from bench.types import ConfigError
from reports.map.grid import ALPHA, could_settle, decide, point_verdicts

LOOKS = [16, 32, 64]
BEST = 0.1  # the best's mean error: a recovered shape (under reports.map.UNRECOVERED)
NOISE = 0.08 * BEST  # of a trial's paired difference
EFFECT = 0.05 * BEST + 0.0002  # the minimum effect against the best (reports.map)
REPEATS = 300


def draws(diff: float, rng: np.random.Generator, scale: float = 1.0,
          noise: float = NOISE) -> dict:
    """64 trials of the best `a` (mean BEST) and of `b`, b - a = diff + noise per trial;
    `scale` multiplies all of it."""
    a = BEST * (1.0 + 0.1 * rng.standard_normal(64))
    return {"a": scale * a, "b": scale * (a + diff + noise * rng.standard_normal(64))}


def run_point(values: dict) -> tuple[list[str], int]:
    """The verdicts of one grid point run by Looks, and the trials it stopped at."""
    made = {m: 0 for m in values}

    def run(i, cell, trials, more):
        m = cell[0][0].split("=")[1]
        new = [Record(method=m, dataset="g", trial=k, seed=0, shape_rms_mirror=values[m][k])
               for k in range(made[m], trials)]
        made[m] = max(made[m], trials)
        return new

    cells = [([f"method={m}", "dataset=g"], LOOKS[0], False) for m in values]
    Looks(LOOKS).run_groups([cells], run, lambda c: (c[0][0].split("=")[1], "g"))
    n = made["a"]
    return point_verdicts(np.column_stack([values[m][:n] for m in values])), n


# wrong: `worse` where b is no worse than a, `equivalent` where b is worse by more than
# the minimum effect
@pytest.mark.parametrize("diff, wrong", [(0.0, "worse"), (1.2 * EFFECT, "equivalent"),
                                         (2 * EFFECT, "equivalent")])
def test_a_wrong_verdict_is_at_most_as_frequent_as_the_stated_error_rate(diff, wrong):
    rng = np.random.default_rng(7)
    # the verdict of the method that is not `best` (b, but for a few draws of small diff)
    verdicts = [next(v for v in run_point(draws(diff, rng))[0] if v != "best")
                for _ in range(REPEATS)]
    rate = verdicts.count(wrong) / REPEATS
    # ALPHA plus two binomial standard errors of a 300-draw estimate
    assert rate <= ALPHA + 2 * np.sqrt(ALPHA * (1 - ALPHA) / REPEATS), rate


@pytest.mark.parametrize("diff", [0.0, 0.5 * EFFECT, EFFECT, 2 * EFFECT])
def test_every_difference_is_settled_by_the_last_look(diff):
    # 64 trials: the paired differences' standard error is NOISE / 8 = 0.001, so the 98.3%
    # interval's half-width is about 2.5 x 0.001 = 0.0025, under EFFECT / 2 = 0.0026, the
    # width at which decide settles every difference (within +-EFFECT, or above 0)
    rng = np.random.default_rng(5)
    verdicts = [next(v for v in run_point(draws(diff, rng))[0] if v != "best")
                for _ in range(100)]
    assert verdicts.count("inconclusive") <= 25, verdicts.count("inconclusive")


def test_decide_settles_an_interval_narrower_than_the_minimum_effect():
    e = 1.0
    assert decide(-0.9, 0.9, e) == "equivalent" and decide(0.1, 1.0, e) == "equivalent"
    assert decide(0.1, 1.05, e) == "worse" and decide(-1.05, -0.1, e) == "better"
    assert decide(-0.1, 1.2, e) == "inconclusive" and decide(-1.1, 0.5, e) == "inconclusive"
    assert decide(0.2, np.inf, e) == "worse" and decide(-0.2, np.inf, e) == "inconclusive"
    for centre in np.linspace(-3, 3, 61):  # half-width under e / 2: never inconclusive
        assert decide(centre - 0.49, centre + 0.49, e) != "inconclusive", centre


def test_more_trials_run_only_where_a_verdict_is_open_and_settle_most_of_them():
    rng = np.random.default_rng(11)
    points = [draws(0.5 * EFFECT, rng) for _ in range(100)]  # the slowest to settle
    runs = [run_point(d) for d in points]
    stops = [n for _, n in runs]
    assert set(stops) <= set(LOOKS) and stops.count(16) > 0 and max(stops) > 16
    # a point stops early only when nothing is open there (at this noise the last look
    # could settle every open verdict: see the next test)
    assert all(v[1] != "inconclusive" for v, n in runs if n < LOOKS[-1])
    first = [point_verdicts(np.column_stack([d["a"][:16], d["b"][:16]]))[1] for d in points]
    assert sum(v[1] == "inconclusive" for v, _ in runs) < first.count("inconclusive")


def test_a_point_that_the_last_look_could_not_settle_stops_early():
    # four times the noise: at 64 trials the interval's half-width is about 4 x 0.0025 =
    # 0.01, twice EFFECT, so not equivalent whatever its centre, and at 0.5 EFFECT its
    # centre is not a half-width above 0: more trials would leave it open
    rng = np.random.default_rng(17)
    points = [draws(0.5 * EFFECT, rng, noise=4 * NOISE) for _ in range(100)]
    runs = [run_point(d) for d in points]
    stopped = [d for d, (v, n) in zip(points, runs) if n < LOOKS[-1] and other(v) ==
               "inconclusive"]  # stopped with a verdict open
    assert len(stopped) >= 75, len(stopped)
    # what the stop costs: the points it stopped that 64 trials would have settled
    settled = [other(point_verdicts(np.column_stack([d["a"], d["b"]]))) != "inconclusive"
               for d in stopped]
    assert sum(settled) <= 0.1 * len(stopped), sum(settled)


def test_could_settle_asks_whether_the_narrowed_interval_could_be_decided():
    e = 0.01  # 16 trials narrowed to 64: the half-width halves
    assert could_settle(-0.01, 0.03, e, 16, 64)  # half-width 0.01: equivalence within reach
    assert not could_settle(-0.03, 0.05, e, 16, 64)  # half 0.02 > e, centre - half < 0
    assert could_settle(-0.01, 0.09, e, 16, 64)  # half 0.025, centre 0.04: above 0
    assert could_settle(-0.2, np.inf, e, 16, 64)  # failures on one side: may yet be worse


def other(verdicts: list[str]) -> str:
    """The verdict of the method that is not `best` of a two-method point."""
    return next(v for v in verdicts if v != "best")


def test_a_point_where_no_method_recovers_the_shape_gets_no_more_trials():
    # errors of 0.8 RMS radii, differences that stay open at 16 trials at any scale
    verdicts, stopped = run_point(draws(0.5 * EFFECT, np.random.default_rng(13), scale=8))
    assert stopped == LOOKS[0] and verdicts == ["best", "unrecovered"], (verdicts, stopped)
    # the same differences at a recovered shape (a scale of 1) are open after the first look
    first = draws(0.5 * EFFECT, np.random.default_rng(13))
    assert point_verdicts(np.column_stack([v[:LOOKS[0]] for v in first.values()])) == [
        "best", "inconclusive"]


def test_looks_must_be_up_to_three_increasing_trial_counts():
    assert looks_of({"looks": [16, 32, 64]}) == [16, 32, 64] and looks_of({}) is None
    for bad in ([32, 16], [1, 8], [8, 16, 32, 64], [], [8, 8]):
        with pytest.raises(ConfigError, match="suite.looks="):
            looks_of({"looks": bad})


def test_a_resumed_map_judges_its_stored_rows_as_the_run_that_made_them(tmp_path):
    values = draws(1.5 * EFFECT, np.random.default_rng(3))
    results = ResultsFile(tmp_path / "results.csv")
    asked = []

    def run(i, cell, trials, more, stored=()):
        """run_cell's resume: only the trials not in results.csv yet are made."""
        m = cell[0][0].split("=")[1]
        asked.append((m, trials))
        new = [Record(method=m, dataset="g", trial=k, seed=0,
                      shape_rms_mirror=float(values[m][k]))
               for k in range(trials) if (m, k) not in stored]
        for r in new:
            results.append(r)
        return new

    cells = [([f"method={m}", "dataset=g"], LOOKS[0], False) for m in values]
    keys = lambda c: (c[0][0].split("=")[1], "g")  # noqa: E731
    Looks(LOOKS).run_groups([cells], run, keys)
    with open(results.path, newline="") as fh:
        made = {(r["method"], int(r["trial"])) for r in csv.DictReader(fh)}
    first = list(asked)
    assert first[-1][1] > LOOKS[0]  # this point needed more than one look
    asked.clear()
    Looks(LOOKS, results.path).run_groups(
        [cells], lambda i, c, t, more: run(i, c, t, more, made), keys)
    assert asked == first  # the same looks, decided from the stored rows
