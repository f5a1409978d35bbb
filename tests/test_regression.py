"""Regression check against a baseline: unchanged runs pass, injected accuracy and speed
regressions are caught and named, new cells are reported as new."""
import numpy as np
import pandas as pd
import pytest

from bench.types import InputError
from reports.__main__ import main
from reports.regression import BASELINE_COLUMNS, check, read_baseline, write_baseline
from reports.testing import Cell, synthetic_results

CELLS = [Cell(m, d, e) for m, e in (("weak", 0.1), ("para", 0.06), ("affine_iterative", 0.02))
         for d in ("approach", "christy[D=3]")]


def run(seed: int, cells=CELLS, ref_seconds: float = 0.01) -> pd.DataFrame:
    """A nightly-like run: 30 trials per cell, fresh noise for each seed."""
    return synthetic_results(cells, 30, np.random.default_rng(seed), ref_seconds)


@pytest.fixture
def baseline(tmp_path):
    return read_baseline(write_baseline(run(0), tmp_path / "baseline.csv"))


def test_baseline_round_trip(tmp_path):
    current = run(0, CELLS + [Cell("colmap", "approach", failed=2)])
    base = read_baseline(write_baseline(current, tmp_path / "b.csv"))
    assert list(base.columns) == list(BASELINE_COLUMNS)
    assert base.loc[base["method"] == "colmap", "mean"].item() == np.inf  # survives the CSV
    assert base["time_ratio"].to_numpy() == pytest.approx(0.2, rel=0.15)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_unchanged_runs_are_not_flagged(baseline, seed):
    verdict = check(run(seed), baseline)
    assert not verdict.regressed, verdict.markdown()
    assert set(verdict.accuracy["status"]) <= {"ok"}
    assert "Regression check: passed" in verdict.markdown()


def test_worse_method_is_flagged_by_name(baseline):
    current = run(1)
    worse = (current["method"] == "para") & (current["dataset"] == "christy[D=3]")
    current.loc[worse, "shape_rms_mirror"] += 0.03  # a deliberately worsened variant
    verdict = check(current, baseline)
    assert verdict.regressed
    [line] = verdict.regressions
    assert line.startswith("accuracy: para on christy[D=3] (shape_rms_mirror mean 0.08")
    assert "REGRESSED" in verdict.markdown() and "para on christy[D=3]" in verdict.markdown()


def test_new_failures_are_a_regression(baseline):
    current = run(1)
    first = current.index[(current["method"] == "weak") & (current["dataset"] == "approach")][0]
    current.loc[first, ["status", "shape_rms_mirror"]] = ["failed", np.nan]
    verdict = check(current, baseline)
    assert [r.split(" (")[0] for r in verdict.regressions] == ["accuracy: weak on approach"]


def test_slower_method_is_flagged_but_a_slower_machine_is_not(baseline):
    current = run(1)
    current.loc[current["method"] == "para", "seconds"] *= 3
    verdict = check(current, baseline)
    assert [r.split(" (")[0] for r in verdict.regressions] == ["speed: para"]
    machine = run(1, ref_seconds=0.03)
    machine["seconds"] *= 3  # everything 3x slower, the reference too
    assert not check(machine, baseline).regressed


def test_new_and_missing_cells_are_reported_not_regressions(baseline):
    current = run(1, CELLS[1:] + [Cell("colmap", "approach", 0.5)])
    verdict = check(current, baseline)
    assert not verdict.regressed
    status = dict(zip(zip(verdict.accuracy["method"], verdict.accuracy["dataset"]),
                      verdict.accuracy["status"]))
    assert status[("colmap", "approach")] == "new"
    assert status[("weak", "approach")] == "missing"
    assert "colmap on approach: new, not judged" in verdict.markdown()


def test_baseline_with_other_columns_is_refused(tmp_path, baseline):
    baseline.drop(columns=["time_ratio"]).assign(median=1).to_csv(tmp_path / "b.csv", index=False)
    with pytest.raises(InputError, match="missing columns time_ratio, unknown columns median"):
        read_baseline(tmp_path / "b.csv")
    with pytest.raises(InputError, match="missing columns trials"):
        check(run(1), baseline.drop(columns=["trials"]))


def test_command_line(tmp_path, capsys):
    run(0).to_csv(tmp_path / "results.csv", index=False)
    base = tmp_path / "baseline.csv"
    assert main(["check", str(tmp_path), "--baseline", str(base), "--write-baseline"]) == 0
    assert main(["check", str(tmp_path), "--baseline", str(base)]) == 0
    worse = run(0)
    worse.loc[worse["method"] == "weak", "shape_rms_mirror"] *= 2
    worse.to_csv(tmp_path / "results.csv", index=False)
    capsys.readouterr()
    assert main(["check", str(tmp_path), "--baseline", str(base)]) == 1
    assert "accuracy: weak on approach" in capsys.readouterr().out
    assert main(["check", str(tmp_path), "--baseline", str(tmp_path / "none.csv")]) == 2
