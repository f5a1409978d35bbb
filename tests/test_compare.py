"""Paired comparison of methods: pairing, failures as inf, verdicts, the Markdown table."""
import numpy as np
import pandas as pd
import pytest

from bench.types import InputError
from reports.__main__ import main
from reports.compare import compare, comparison_markdown, pairs, verdict
from reports.testing import Cell, fixed_results, synthetic_results
from test_reports import exact_bootstrap_interval

# fixed_results() on christy[D=3], worked out by hand: trial 4 is skipped by para, so 4
# pairs; affine_iterative 0.05 ... 0.08 (mean 0.065) against para 0.1, 0.2, 0.3 and a
# failure (mean inf); a - b = -0.05, -0.14, -0.23, -inf: diff -inf. The interval is that
# of the exact bootstrap (test_the_golden_interval_...): low -inf (a resample with the
# failure), high -0.095, the mean of (-0.05, -0.05, -0.05, -0.23) and of (-0.05, -0.05,
# -0.14, -0.14): 5/256 of the means lie above it, 15/256 at or above.
GOLDEN = """\
**affine_iterative** vs **para**: shape_rms_mirror, lower is better; diff = mean of (a - b) over paired trials, failures count as inf; 95% bootstrap interval; minimum effect 0.01

| dataset      |   pairs |   failed_a |   failed_b |   mean_a |   mean_b |   diff |   ci95_low |   ci95_high | verdict   |
|:-------------|--------:|-----------:|-----------:|---------:|---------:|-------:|-----------:|------------:|:----------|
| christy[D=3] |       4 |          0 |          1 |    0.065 |      inf |   -inf |       -inf |      -0.095 | better    |
"""


def two_methods(shift: float, spread: float = 0.2, trials: int = 30, seed: int = 0,
                b: dict | None = None) -> pd.DataFrame:
    """Method a = b shifted by `shift` in mean error, on two datasets; `b`: more Cell
    fields of method b (failed, skipped)."""
    cells = [Cell("b", d, 0.05, spread, **(b or {})) for d in ("approach", "christy[D=3]")]
    cells += [Cell("a", d, 0.05 + shift, spread) for d in ("approach", "christy[D=3]")]
    return synthetic_results(cells, trials, np.random.default_rng(seed))


def test_golden_markdown():
    result = compare(fixed_results(), "affine_iterative", "para", min_effect=0.01)
    text = comparison_markdown(result, "affine_iterative", "para", "shape_rms_mirror", 0.01)
    assert text == GOLDEN


def test_the_golden_interval_is_the_exact_bootstrap_quantile():
    expected = (-np.inf, -0.095)
    assert exact_bootstrap_interval([-0.05, -0.14, -0.23, -np.inf]) == pytest.approx(expected)
    row = compare(fixed_results(), "affine_iterative", "para", min_effect=0.01).iloc[0]
    assert (row["ci95_low"], row["ci95_high"]) == pytest.approx(expected, abs=1e-12)
    assert row["mean_a"] == pytest.approx((0.05 + 0.06 + 0.07 + 0.08) / 4)


def test_verdict_rule():
    assert verdict(-0.3, -0.02, 0.01) == "better"
    assert verdict(0.02, 0.3, 0.01) == "worse"
    assert verdict(-0.005, 0.008, 0.01) == "equivalent"
    assert verdict(-0.02, 0.008, 0.01) == "inconclusive"
    assert verdict(0.0, 0.0, 0.0) == "equivalent"
    assert verdict(-np.inf, -0.5, 0.01) == "better"
    assert verdict(0.5, np.inf, 0.01) == "worse"


def test_method_against_itself_is_equivalent_even_with_failures():
    df = two_methods(0.0, b={"failed": 3})
    result = compare(df, "b", "b", min_effect=0.0)
    assert list(result["verdict"]) == ["equivalent"] * 3
    assert (result["diff"] == 0).all() and list(result["failed_a"]) == [3, 3, 6]
    assert list(result["dataset"]) == ["approach", "christy[D=3]", "overall"]


@pytest.mark.parametrize("shift, expected", [(-0.03, "better"), (0.03, "worse"),
                                             (0.0, "inconclusive")])
def test_shifted_method(shift, expected):
    # noise-free-ish cells are distinct draws, so 0 shift is inconclusive at 0.001 effect
    result = compare(two_methods(shift), "a", "b", min_effect=0.001)
    assert set(result["verdict"]) == {expected}
    assert result["diff"].iloc[-1] == pytest.approx(shift, abs=0.012)
    assert (result["ci95_low"] < result["diff"]).all()
    assert (result["diff"] < result["ci95_high"]).all()


def test_equivalent_within_the_minimum_effect():
    result = compare(two_methods(0.0, spread=0.05, trials=40), "a", "b", min_effect=0.02)
    assert set(result["verdict"]) == {"equivalent"}


def test_one_sided_failure_is_a_loss_never_dropped():
    df = two_methods(-0.03, b={"failed": 1})  # b fails trial 0 on each dataset
    result = compare(df, "a", "b", min_effect=0.001)
    assert (result["failed_b"] == [1, 1, 2]).all() and (result["pairs"] == [30, 30, 60]).all()
    assert (result["diff"] == -np.inf).all() and set(result["verdict"]) == {"better"}
    # the other way round it is a's loss, whatever its finite errors
    result = compare(two_methods(-0.03, trials=5, b={"failed": 1}), "b", "a", min_effect=0.001)
    assert result["diff"].iloc[-1] == np.inf and result["ci95_high"].iloc[-1] == np.inf


def test_skipped_trials_are_not_paired():
    df = two_methods(0.0, b={"skipped": 4})
    joined = pairs(df, df, "a", "b", "shape_rms_mirror")
    assert len(joined) == 2 * 26
    assert joined["trial"].min() == 4


def test_two_tables():
    base = two_methods(0.0, seed=1)
    worse = base.assign(shape_rms_mirror=base["shape_rms_mirror"] + 0.02)
    result = compare(worse, "a", "a", results_b=base, min_effect=0.005)
    assert set(result["verdict"]) == {"worse"}
    assert result["diff"].to_numpy() == pytest.approx(0.02)


def test_bad_requests_name_the_choices():
    df = two_methods(0.0)
    with pytest.raises(InputError, match="no method 'c'; the table has: b, a"):
        compare(df, "c", "b")
    with pytest.raises(InputError, match="valid: shape_rms, shape_rms_mirror"):
        compare(df, "a", "b", metric="mirror_ok")
    with pytest.raises(InputError, match="dataset dino: no shared trials.*approach"):
        compare(df, "a", "b", datasets=["dino"])
    with pytest.raises(InputError, match="rows sharing"):
        compare(pd.concat([df, df]), "a", "b")
    with pytest.raises(InputError, match="share no scored trials"):
        compare(df.assign(seed=df["seed"] + (df["method"] == "a") * 1000), "a", "b")


def test_command_line(tmp_path, capsys):
    two_methods(-0.03).to_csv(tmp_path / "results.csv", index=False)
    assert main(["compare", str(tmp_path), "--a", "a", "--b", "b",
                 "--dataset", "approach"]) == 0
    out = capsys.readouterr().out
    assert "| approach  |" in out and "better" in out and "overall" not in out
    assert main(["compare", str(tmp_path), "--a", "a", "--b", "zz"]) == 2
    assert "no method 'zz'" in capsys.readouterr().err


def test_a_two_method_report_shows_the_paired_verdict_of_the_command_line(tmp_path, capsys):
    # a's typical error is b's + 0.05, ten times the minimum effect; b comes first in the table,
    # so the page compares b with a: better on each dataset
    two_methods(0.05).to_csv(tmp_path / "results.csv", index=False)
    assert main(["build", str(tmp_path)]) == 0
    page = (tmp_path / "report.html").read_text()
    section = page.split('<section id="comparison">')[1].split("</section>")[0]
    assert "Paired comparison: b vs a" in section and "the object&#39;s RMS radii" in section
    assert main(["compare", str(tmp_path), "--a", "b", "--b", "a"]) == 0
    shown = capsys.readouterr().out
    rows = [line.split("|")[1:-1] for line in shown.splitlines() if line.startswith("| ")][1:]
    assert [(r[0].strip(), r[-1].strip()) for r in rows] == [
        ("approach", "better"), ("christy[D=3]", "better"), ("overall", "better")]
    for dataset, word in ((r[0].strip(), r[-1].strip()) for r in rows):
        assert f"<td>{dataset}</td>" in section and f"<td>{word}</td>" in section
    # a third method: no comparison (which pair would it be?)
    third = synthetic_results([Cell("c", "approach")], 30, np.random.default_rng(1))
    pd.concat([two_methods(0.05), third]).to_csv(tmp_path / "results.csv", index=False)
    assert main(["build", str(tmp_path)]) == 0
    assert 'id="comparison"' not in (tmp_path / "report.html").read_text()
