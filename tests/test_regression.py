"""Paired regression check against a per-trial baseline: an unchanged run is unchanged
everywhere, a 3% change of one cell is caught and named, new failures, new and missing
cells, runs that cannot be paired, and speed changes of one method against a slower machine."""
import numpy as np
import pandas as pd
import pytest

from bench.types import InputError
from reports.__main__ import main
from reports.nightly.regression import (BASELINE_COLUMNS, VERDICT_COLUMNS, Baseline, Coverage,
                                SpeedReference, allowed_missing, baseline_table, check,
                                load_verdict, read_baseline, write_baseline)
from reports.testing import Cell, synthetic_results

CELLS = [Cell(m, d, e) for m, e in (("weak", 0.1), ("para", 0.06), ("affine_iterative", 0.02))
         for d in ("approach", "christy[D=3]")]


def run(cells=CELLS, trials: int = 30, ref_seconds: float = 0.01) -> pd.DataFrame:
    """A nightly-like run: the same seeded trials every time it is called."""
    return synthetic_results(cells, trials, np.random.default_rng(0), ref_seconds)


def baseline_of(results: pd.DataFrame) -> Baseline:
    return Baseline(baseline_table(results))


def verdicts(verdict) -> dict:
    t = verdict.table
    return dict(zip(zip(t["method"], t["dataset"], t["metric"]), t["verdict"]))


def cell(df: pd.DataFrame, method: str, dataset: str) -> pd.Series:
    return (df["method"] == method) & (df["dataset"] == dataset)


def row(verdict, method: str, dataset: str):
    t = verdict.table
    return t[(t["method"] == method) & (t["dataset"] == dataset)].iloc[0]


def test_an_unchanged_run_is_unchanged_through_the_rounded_file(tmp_path):
    path = write_baseline(run(), tmp_path / "b.csv", {"commit": "0123abc", "dirty": False})
    base = read_baseline(path)
    assert base.meta == {"commit": "0123abc", "dirty": "False"}
    assert list(base.table.columns) == list(BASELINE_COLUMNS)
    assert len(base.table) == 6 * 30 + 6  # every trial, and one time ratio per cell
    verdict = check(run(), base)
    assert set(verdict.table["verdict"]) == {"unchanged"}, verdict.markdown()
    assert not verdict.regressed
    assert list(verdict.table.columns) == list(VERDICT_COLUMNS)
    assert "Regression check: passed" in verdict.markdown()


def test_a_three_percent_change_of_one_cell_is_caught_and_named():
    base = run()
    current = run()
    worse = cell(current, "weak", "approach")
    current.loc[worse, "shape_rms_mirror"] *= 1.03
    verdict = check(current, baseline_of(base))
    got = verdicts(verdict)
    assert got.pop(("weak", "approach", "shape_rms_mirror")) == "regressed"
    assert set(got.values()) == {"unchanged"}
    r = row(verdict, "weak", "approach")
    expected = 0.03 * base.loc[cell(base, "weak", "approach"), "shape_rms_mirror"].mean()
    assert r["difference"] == pytest.approx(expected, rel=1e-6)
    assert r["ci_low"] <= r["difference"] <= r["ci_high"]
    assert r["threshold"] == pytest.approx(0.01 * expected / 0.03 + 1e-4, rel=1e-6)
    assert r["pairs"] == 30
    # an unchanged cell detects changes from its threshold on: 1% of its mean + 0.0001
    para = row(verdict, "para", "approach")
    mean = base.loc[cell(base, "para", "approach"), "shape_rms_mirror"].mean()
    assert para["mde"] == pytest.approx(0.01 * mean + 1e-4, rel=1e-6)
    [line] = verdict.regressions
    assert line.startswith("accuracy: weak on approach (shape_rms_mirror +")


@pytest.mark.parametrize("factor, expected", [(1.005, "changed"), (0.97, "improved"),
                                              (1 + 1e-12, "unchanged")])
def test_small_changes_and_improvements(factor, expected):
    current = run()
    current.loc[cell(current, "para", "christy[D=3]"), "shape_rms_mirror"] *= factor
    verdict = check(current, baseline_of(run()))
    assert verdicts(verdict)[("para", "christy[D=3]", "shape_rms_mirror")] == expected
    assert not verdict.regressed


def test_a_noisy_but_real_change_is_regressed():
    """Paired mean +4% of the baseline mean, per-trial spread 12% of it over 40 trials:
    the two-sided 95% interval reaches down to about +0.3%, below the 1% threshold, but
    the one-sided 95% lower bound, about 4% - 1.645 x 12% / sqrt(40) = +0.9%, is above 0."""
    base = run(CELLS[:1], trials=40)
    current = base.copy()
    z = np.random.default_rng(1).standard_normal(40)
    z = (z - z.mean()) / z.std()  # exactly mean 0, standard deviation 1
    mean = base["shape_rms_mirror"].mean()
    current["shape_rms_mirror"] += mean * (0.04 + 0.12 * z)
    verdict = check(current, baseline_of(base))
    r = row(verdict, "weak", "approach")
    assert r["verdict"] == "regressed"
    assert r["difference"] == pytest.approx(0.04 * mean, rel=1e-6)
    se = 0.12 * mean / np.sqrt(40)
    assert r["ci_low"] == pytest.approx(0.04 * mean - 1.645 * se, abs=0.25 * se)
    assert r["ci_high"] == pytest.approx(0.04 * mean + 1.645 * se, abs=0.25 * se)
    assert r["mde"] == pytest.approx(1.645 * se, abs=0.25 * se)
    assert 0.04 * mean - 1.96 * se < r["threshold"]  # the interval rule would not call it


@pytest.mark.parametrize("noise", [1e-12, 1e-3])
def test_harmless_noise_never_regresses(noise):
    """Zero-mean noise in one method's errors: 1e-12 (numerical, unchanged to rounding) and
    1e-3 of the value (changed): no cell regressed or improved."""
    current = run()
    para = current["method"] == "para"
    rng = np.random.default_rng(2)
    current.loc[para, "shape_rms_mirror"] *= 1 + noise * rng.standard_normal(int(para.sum()))
    verdict = check(current, baseline_of(run()))
    acc = verdict.table[verdict.table["metric"] != "time_ratio"]
    expected = "unchanged" if noise < 1e-9 else "changed"
    assert set(acc.loc[acc["method"] == "para", "verdict"]) == {expected}
    assert set(acc.loc[acc["method"] != "para", "verdict"]) == {"unchanged"}
    assert not verdict.failed


def test_a_new_failure_regresses_and_a_fixed_one_improves():
    base = run([Cell("weak", "approach", 0.1), Cell("para", "approach", 0.06, failed=1)])
    current = run([Cell("weak", "approach", 0.1, failed=1), Cell("para", "approach", 0.06)])
    verdict = check(current, baseline_of(base))
    weak, para = row(verdict, "weak", "approach"), row(verdict, "para", "approach")
    assert (weak["verdict"], weak["new_failures"], weak["pairs"]) == ("regressed", 1, 29)
    assert (para["verdict"], para["fixed_failures"]) == ("improved", 1)
    assert verdict.regressions[0] == "accuracy: weak on approach (shape_rms_mirror 1 new failures)"


def test_missing_and_unpaired_cells_fail_the_check_and_new_ones_are_named():
    current = run(CELLS[1:] + [Cell("colmap", "approach", 0.5)])
    current.loc[current["method"] == "para", "seed"] += 1  # another seed: nothing pairs
    verdict = check(current, baseline_of(run()), coverage=Coverage(
        not_run={("weak", "approach"): "dataset approach: not found"}))
    got = verdicts(verdict)
    assert got[("colmap", "approach", "shape_rms_mirror")] == "new"
    assert got[("weak", "approach", "shape_rms_mirror")] == "missing"
    assert got[("para", "approach", "shape_rms_mirror")] == "not comparable"
    assert got[("colmap", "*", "time_ratio")] == "new"
    assert not verdict.regressed and verdict.failed
    text = verdict.markdown()
    # 6 baseline cells, the new colmap cell is not one of them
    assert text.splitlines()[0] == "# 1 of 6 cells did not run: dataset approach: not found"
    assert "Regression check: FAILED; of the 6 cells that ran: no regression." in text
    assert ("- not comparable: para on approach (no trial shares (trial, seed) with the "
            "baseline's)") in text


def test_a_changed_metric_is_not_comparable_and_fails():
    current = run(CELLS[:1])
    current["shape_rms_mirror"] = np.nan  # a loader that lost the 3-D truth: fit_px only
    verdict = check(current, baseline_of(run(CELLS[:1])))
    r = row(verdict, "weak", "approach")
    assert (r["verdict"], r["metric"]) == ("not comparable", "fit_px")
    assert r["note"] == "its metric was shape_rms_mirror in the baseline and is fit_px now"
    assert verdict.failed and not verdict.regressed


def test_fewer_trials_are_judged_on_the_trials_that_ran():
    current = run()
    fewer = check(current[current["trial"] < 20], baseline_of(run()))
    acc = fewer.table[fewer.table["metric"] != "time_ratio"]
    assert set(acc["verdict"]) == {"unchanged"} and set(acc["pairs"]) == {20}
    assert set(acc["note"]) == {"judged on the 20 of 30 baseline trials that ran"}
    assert not fewer.failed


def test_cells_left_out_on_purpose_are_said_and_do_not_fail():
    cells = [("weak", "approach"), ("weak", "christy[D=3]")]
    allowed = allowed_missing(["weak on christy*"], cells, "suite.allow_missing")
    assert allowed == {("weak", "christy[D=3]"): "suite.allow_missing: weak on christy*"}
    assert set(allowed_missing(["weak"], cells, "x")) == set(cells)
    with pytest.raises(InputError, match="'colmap' names no cell of the suite"):
        allowed_missing(["colmap"], cells, "suite.allow_missing")
    current = run()
    verdict = check(current[current["method"] != "weak"], baseline_of(run()),
                    coverage=Coverage(left_out=dict.fromkeys(cells, "suite.recorded=false")))
    assert not verdict.failed
    text = verdict.markdown()
    assert text.startswith("# Regression check: passed")
    assert ("Left out on purpose, not judged: 2 baseline cells.\n- suite.recorded=false: "
            "weak on approach, weak on christy[D=3]\n") in text


def test_a_slower_method_is_caught_and_a_slower_machine_is_not():
    current = run()
    current.loc[current["method"] == "para", "seconds"] *= 1.6
    verdict = check(current, baseline_of(run()))
    got = {k[0]: v for k, v in verdicts(verdict).items() if k[2] == "time_ratio"}
    assert got == {"weak": "unchanged", "para": "regressed", "affine_iterative": "unchanged"}
    assert row(verdict, "para", "*")["difference"] == pytest.approx(0.6)
    assert verdict.regressions == ["speed: para (time ratio x1.6 over its reference, 2 cells)"]
    machine = run(ref_seconds=0.03)
    machine["seconds"] *= 3  # everything 3x slower, the reference too
    assert not check(machine, baseline_of(run())).regressed
    quick = run()
    quick.loc[quick["method"] == "weak", "seconds"] /= 1.6
    assert verdicts(check(quick, baseline_of(run())))[("weak", "*", "time_ratio")] == "improved"


def test_speed_is_judged_against_the_reference_given_or_not_at_all():
    """The baseline's ratios are 0.2 (0.002 s over 0.01 s); a local reference of 0.3 for
    para's cells makes para's 0.2 an improvement (x0.67) and leaves weak to the baseline's
    absence: not judged. Without a reference nothing is judged, and the check passes."""
    local = SpeedReference(pd.DataFrame({"method": "para", "dataset": ["approach",
                                         "christy[D=3]"], "value": 0.3}), "two earlier runs")
    verdict = check(run(), baseline_of(run()), speed_reference=local)
    para, weak = row(verdict, "para", "*"), row(verdict, "weak", "*")
    assert para["verdict"] == "improved"
    assert para["difference"] + 1 == pytest.approx(0.2 / 0.3, rel=0.1)
    assert para["note"] == "reference: two earlier runs"
    assert weak["verdict"] == "new"  # no reference ratio for its cells
    assert "Speed, against two earlier runs:" in verdict.markdown()
    blind = check(run(), baseline_of(run()), speed_reference=SpeedReference(
        None, "nothing: no earlier run here"))
    speed = blind.table[blind.table["metric"] == "time_ratio"]
    assert set(speed["verdict"]) == {"not judged"} and not blind.failed
    assert "Speed, against nothing: no earlier run here:" in blind.markdown()


@pytest.mark.parametrize("factor, expected", [(1.7, "unchanged"), (1.9, "regressed")])
def test_methods_with_long_trials_get_the_wider_speed_threshold(factor, expected):
    slow = [Cell("colmap", d, 0.01, seconds=0.3) for d in ("approach", "christy")]
    current = run(slow)
    current["seconds"] *= factor
    verdict = check(current, baseline_of(run(slow)))
    assert verdicts(verdict)[("colmap", "*", "time_ratio")] == expected
    assert row(verdict, "colmap", "*")["threshold"] == 0.8


def test_cells_with_few_timed_trials_do_not_count_for_speed():
    current = run(trials=5)
    current["seconds"] *= 2
    verdict = check(current, baseline_of(run(trials=5)))
    speed = verdict.table[verdict.table["metric"] == "time_ratio"]
    assert set(speed["verdict"]) == {"not judged"} and not verdict.failed


def test_bad_baselines_and_thresholds_are_refused(tmp_path):
    table = baseline_table(run())
    table.drop(columns=["seed"]).assign(median=1).to_csv(tmp_path / "b.csv", index=False)
    with pytest.raises(InputError, match="missing columns seed, unknown columns median"):
        read_baseline(tmp_path / "b.csv")
    table.assign(value="x").to_csv(tmp_path / "c.csv", index=False)
    with pytest.raises(InputError, match="column value holds text"):
        read_baseline(tmp_path / "c.csv")
    with pytest.raises(InputError, match="cannot read a baseline"):
        read_baseline(tmp_path / "none.csv")
    with pytest.raises(InputError, match="speed=-1"):
        check(run(), Baseline(table), speed=-1)
    with pytest.raises(InputError, match="rel='abc'; give a number >= 0"):
        check(run(), Baseline(table), rel="abc")


def test_verdict_files_round_trip(tmp_path):
    current = run()
    current.loc[cell(current, "weak", "approach"), "shape_rms_mirror"] *= 1.1
    verdict = check(current, baseline_of(run()))
    paths = verdict.write(tmp_path)
    assert paths["md"].read_text().startswith("# Regression check: REGRESSED")
    back = load_verdict(tmp_path)
    pd.testing.assert_frame_equal(back, verdict.table, check_dtype=False)
    assert load_verdict(tmp_path / "elsewhere") is None


def test_command_line(tmp_path, capsys):
    run().to_csv(tmp_path / "results.csv", index=False)
    base = tmp_path / "baseline.csv"
    assert main(["check", str(tmp_path), "--baseline", str(base), "--write-baseline"]) == 0
    assert read_baseline(base).meta["commit"] == "0123abc"
    assert main(["check", str(tmp_path), "--baseline", str(base)]) == 0
    worse = run()
    worse.loc[worse["method"] == "weak", "shape_rms_mirror"] *= 1.02
    worse.to_csv(tmp_path / "results.csv", index=False)
    capsys.readouterr()
    out = tmp_path / "check"
    assert main(["check", str(tmp_path), "--baseline", str(base), "--out", str(out)]) == 1
    assert "accuracy: weak on approach" in capsys.readouterr().out
    table = pd.read_csv(out / "regression.csv")
    assert set(table.loc[table["method"] == "weak", "verdict"]) == {"regressed", "unchanged"}
    assert main(["check", str(tmp_path), "--baseline", str(tmp_path / "none.csv")]) == 2


def test_the_report_opens_with_the_verdict(tmp_path):
    from reports.pages.report import build

    current = run()
    current.loc[cell(current, "weak", "approach"), "shape_rms_mirror"] *= 1.1
    current.loc[current["method"] == "para", "seconds"] *= 2
    current.to_csv(tmp_path / "results.csv", index=False)
    check(current, baseline_of(run())).write(tmp_path)
    text = build(tmp_path, history="../history.html")["html"].read_text()
    head, sections = text.split("</section>", 1)
    assert "Regression check: REGRESSED" in head
    assert ('<li class="regressed"><a href="#ds-approach">regressed: weak on approach '
            '(shape_rms_mirror: +') in head
    assert '<li class="regressed"><a href="#verdict">regressed: para speed (time_ratio: x2)' in head
    assert '<a href="../history.html">history of the runs</a>' in head
    assert '<h2 id="ds-approach">approach</h2>' in sections
    assert "unchanged" not in head.split("<ul>")[1].split("</ul>")[0]
