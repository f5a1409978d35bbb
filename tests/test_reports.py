"""Reports: statistics with failures as inf, loading results, summary tables, plots, the
HTML page, combining a sweep, the command line."""
import itertools
import re

import numpy as np
import pandas as pd
import pytest
from omegaconf import OmegaConf

from bench.types import SCHEMA_VERSION, InputError
from reports import stats
from reports.__main__ import main
from reports.pages.report import build, combine
from reports.results import errors, load_results, metric_for
from reports.tables import summary_markdown, summary_table, write_summary
from reports.testing import COLUMNS, Cell, fixed_results, synthetic_results


# fixed_results(), worked out by hand. christy[D=3], para: 0.1, 0.2, 0.3, a failure (inf)
# and a skip: mean inf, median (0.2 + 0.3) / 2, p90 between 0.3 and inf (inf); mirror_ok
# 2 of 3; seconds the median of 0.001, 0.002, 0.003. affine_iterative: 0.05 ... 0.09:
# mean 0.07, p90 at position 0.9 * 4 = 3.6, 0.08 + 0.6 * 0.01 = 0.086. dino, para: fit_px
# 1.5, 2.5: mean 2, p90 1.5 + 0.9 * 1.0 = 2.4. The intervals are those of the exact
# bootstrap distribution (every resample enumerated, test_golden_intervals_are_...).
GOLDEN_SUMMARY = """\
# Summary

ok: scored trials (partial ones included); failed trials count as infinite error (inf); skipped trials are counted but not in the statistics; ci95: bootstrap 95% interval of the mean

## christy[D=3]

metric: shape_rms_mirror

| method           |   trials |   ok |   failed |   skipped |   mean |   median |   p90 |   ci95_low |   ci95_high |   mirror_ok |   iterations |   seconds |
|:-----------------|---------:|-----:|---------:|----------:|-------:|---------:|------:|-----------:|------------:|------------:|-------------:|----------:|
| para             |        5 |    3 |        1 |         1 |    inf |     0.25 |   inf |       0.15 |         inf |      0.6667 |            4 |     0.002 |
| affine_iterative |        5 |    5 |        0 |         0 |   0.07 |     0.07 | 0.086 |      0.058 |       0.082 |           1 |            7 |      0.01 |

## dino

metric: fit_px

| method   |   trials |   ok |   failed |   skipped |   mean |   median |   p90 |   ci95_low |   ci95_high |   mirror_ok |   iterations |   seconds |
|:---------|---------:|-----:|---------:|----------:|-------:|---------:|------:|-----------:|------------:|------------:|-------------:|----------:|
| para     |        2 |    2 |        0 |         0 |      2 |        2 |   2.4 |        1.5 |         2.5 |             |            1 |       0.5 |
"""


@pytest.fixture
def run_dir(tmp_path):
    """A run folder with a results.csv of synthetic cells, two of them on a noise sweep."""
    cells = [Cell("para", f"christy[noise={s}]", 0.05 * s, failed=int(s == 2),
                  dataset_params={"noise": s, "D": 3}) for s in (0.5, 1, 2)]
    cells += [Cell("affine_iterative", f"christy[noise={s}]", 0.02 * s,
                   dataset_params={"noise": s, "D": 3}) for s in (0.5, 1, 2)]
    cells += [Cell("weak", "dino", truth=False, skipped=2)]
    synthetic_results(cells, 8, np.random.default_rng(3)).to_csv(tmp_path / "results.csv",
                                                                  index=False)
    return tmp_path


# --------------------------------------------------------------------------- stats
def test_statistics_equal_numpy_on_finite_data():
    x = np.random.default_rng(0).lognormal(size=17)
    for q in (0, 0.1, 0.5, 0.9, 1):
        assert stats.quantile(x, q) == pytest.approx(np.quantile(x, q), abs=1e-12)
    assert stats.mean(x) == pytest.approx(x.mean(), abs=1e-12)


def test_failures_are_infinite_and_skips_are_not_trials():
    x = np.array([0.1, 0.2, 0.3, np.inf])
    assert stats.mean(x) == np.inf
    assert stats.quantile(x, 0.5) == pytest.approx(0.25)
    assert stats.quantile(x, 0.9) == np.inf
    assert stats.quantile(x, 2 / 3) == pytest.approx(0.3)  # exactly on an order statistic
    rows = fixed_results()
    para = rows[(rows["method"] == "para") & (rows["dataset"] == "christy[D=3]")]
    assert sorted(errors(para, "shape_rms_mirror")) == [0.1, 0.2, 0.3, np.inf]


def test_bootstrap_is_seeded_and_covers_the_mean():
    x = np.random.default_rng(1).normal(1.0, 0.1, size=50)
    low, high = stats.mean_ci([stats.parts(x)], seed=5)
    # the plain percentile bootstrap: 2000 resamples of the 50 drawn from default_rng(5)
    idx = np.random.default_rng(5).integers(0, 50, size=(stats.RESAMPLES, 50))
    assert (low, high) == pytest.approx(np.quantile(x[idx].mean(axis=1), [0.025, 0.975]),
                                        abs=1e-12)
    assert low < x.mean() < high
    # half-width close to 1.96 standard errors
    assert (high - low) / 2 == pytest.approx(1.96 * x.std(ddof=1) / np.sqrt(50), rel=0.2)


def exact_bootstrap_interval(x: list[float], level: float = 0.95) -> tuple[float, float]:
    """The percentile interval of the exact bootstrap distribution of the mean of x: all
    n^n equally likely resamples enumerated, a plain computation apart from reports.stats
    (a failure is inf; means with an inf in them are inf)."""
    means = sorted(sum(r) / len(r) for r in itertools.product(x, repeat=len(x)))
    alpha = (1 - level) / 2
    # the alpha-quantile: the first value whose cumulative share reaches alpha
    return (means[int(np.ceil(alpha * len(means))) - 1],
            means[int(np.ceil((1 - alpha) * len(means))) - 1])


@pytest.mark.parametrize("x, expected", [
    ([0.1, 0.2, 0.3, np.inf], (0.15, np.inf)),  # 5/256 of the means lie below 0.15
    ([0.05, 0.06, 0.07, 0.08, 0.09], (0.058, 0.082)),  # 56/3125 below 0.058, 126 to it
    ([1.5, 2.5], (1.5, 2.5)),
])
def test_golden_intervals_are_the_exact_bootstrap_quantiles(x, expected):
    assert exact_bootstrap_interval(x) == pytest.approx(expected, abs=1e-12)
    assert stats.mean_ci([stats.parts(np.array(x))]) == pytest.approx(expected, abs=1e-12)


def test_balanced_failures_cancel_in_the_limit():
    # a - b as parts: one failure on each side cancels, the finite parts remain
    c = np.array([1.0, -1.0, 0.0])
    f = np.array([-0.1, 0.2, 0.3])
    assert stats.limit(c.sum(), f.mean()) == pytest.approx(0.4 / 3)
    assert stats.limit(np.array([1.0]), np.array([5.0]))[0] == np.inf


# --------------------------------------------------------------------------- loading
def test_load_round_trip_types(run_dir):
    df = load_results(run_dir)
    assert list(df.columns) == list(COLUMNS)
    assert len(df) == 7 * 8
    assert df["shape_rms"].dtype == np.float64
    assert set(df["mirror_ok"].dropna()) == {1.0}
    assert df.loc[df["status"] == "failed", "shape_rms"].isna().all()


def test_stale_schema_is_refused(tmp_path):
    df = fixed_results().assign(schema=0)
    df.to_csv(tmp_path / "results.csv", index=False)
    with pytest.raises(InputError, match=rf"schema '0'; this version reads schema {SCHEMA_VERSION}"):
        load_results(tmp_path)
    fixed_results().drop(columns=["schema"]).to_csv(tmp_path / "results.csv", index=False)
    with pytest.raises(InputError, match="no 'schema' column"):
        load_results(tmp_path / "results.csv")


def test_missing_columns_and_bad_values_are_refused(tmp_path):
    path = tmp_path / "results.csv"
    fixed_results().drop(columns=["seconds", "fit_px"]).to_csv(path, index=False)
    with pytest.raises(InputError, match="missing result columns fit_px, seconds"):
        load_results(path)
    fixed_results().assign(status="crashed").to_csv(path, index=False)
    with pytest.raises(InputError, match="unknown status 'crashed'; valid: ok, partial, failed"):
        load_results(path)
    fixed_results().assign(seconds="fast").to_csv(path, index=False)
    with pytest.raises(InputError, match="column seconds: 'fast' is not a number"):
        load_results(path)
    fixed_results().assign(seconds="1_000").to_csv(path, index=False)  # float() reads it
    with pytest.raises(InputError, match="column seconds: '1_000' is not a number"):
        load_results(path)
    with pytest.raises(InputError, match="no such file or folder"):
        load_results(tmp_path / "nowhere")


def test_spaces_nan_and_flags_in_any_case_are_read(tmp_path):
    path = tmp_path / "results.csv"
    table = fixed_results().assign(seconds=" 0.5 ", mirror_ok=" TRUE ")
    table.loc[1, "seconds"] = "nan"
    table.loc[2, ["seconds", "mirror_ok"]] = ["  ", "False"]
    table.to_csv(path, index=False)
    df = load_results(path)
    assert df["seconds"].iloc[0] == 0.5 and df["seconds"].iloc[1:3].isna().all()
    assert df["mirror_ok"].tolist()[:3] == [1.0, 1.0, 0.0]


def test_sweep_folder_is_combined_and_layouts_must_match(tmp_path):
    for i in (0, 1, 10):
        (tmp_path / str(i)).mkdir()
        fixed_results().assign(trial=i).to_csv(tmp_path / str(i) / "results.csv", index=False)
    df = load_results(tmp_path)
    assert len(df) == 3 * len(fixed_results())
    assert list(dict.fromkeys(df["trial"])) == [0, 1, 10]  # natural order of cells
    fixed_results().assign(extra=1).to_csv(tmp_path / "1" / "results.csv", index=False)
    with pytest.raises(InputError, match=r"only in this one: extra; only in the first: -"):
        load_results(tmp_path)


# --------------------------------------------------------------------------- summary
def test_summary_golden_markdown():
    assert summary_markdown(summary_table(fixed_results())) == GOLDEN_SUMMARY


def test_summary_counts_and_metric_choice():
    table = summary_table(fixed_results())
    para = table.iloc[0]
    assert (para["trials"], para["ok"], para["failed"], para["skipped"]) == (5, 3, 1, 1)
    assert para["mean"] == np.inf and para["median"] == pytest.approx(0.25)
    assert para["mirror_ok"] == pytest.approx(2 / 3)
    assert list(table["metric"]) == ["shape_rms_mirror", "shape_rms_mirror", "fit_px"]
    assert metric_for(fixed_results().query("dataset == 'dino'")) == "fit_px"
    partial = fixed_results()
    partial.loc[5, "status"] = "partial"  # affine_iterative trial 0: scored on fewer points
    assert summary_table(partial).equals(table)


def test_write_summary_files(tmp_path):
    paths = write_summary(fixed_results(), tmp_path)
    assert paths["md"].read_text() == GOLDEN_SUMMARY
    csv = pd.read_csv(paths["csv"])
    assert csv.loc[0, "mean"] == np.inf and csv.loc[1, "mean"] == pytest.approx(0.07)
    tex = paths["tex"].read_text()
    assert r"\begin{tabular}" in tex
    assert r"shape\_rms\_mirror" in tex and r"affine\_iterative" in tex


# --------------------------------------------------------------------------- report
def test_build_writes_a_self_contained_page(run_dir):
    paths = build(run_dir)
    html = paths["html"].read_text()
    assert re.search(r"\b(src|href)=\"(?!data:)", html) is None, "external reference"
    assert "<link" not in html and "<script" not in html
    images = re.findall(r'<img alt="[^"]*" src="data:image/png;base64,([A-Za-z0-9+/=]+)"', html)
    # distribution per dataset (3 christy noise levels + dino) and the noise sweep
    assert len(images) == 5
    assert "<table" in html and "affine_iterative" in html and "christy[noise=2]" in html
    assert "DegenerateError" in html  # the failures table
    assert (run_dir / "plots" / "sweep-dataset.noise.png").stat().st_size > 1000
    for key in ("md", "csv", "tex"):
        assert paths[key].exists()


def test_combine_a_sweep_and_the_callback(tmp_path):
    from bench.callbacks import CombineReport

    tables = []
    for i, noise in enumerate((0.5, 1.0)):
        cell = tmp_path / str(i)
        cell.mkdir()
        t = synthetic_results([Cell("para", f"approach[noise={noise}]", dataset_params={
            "noise": noise})], 4, np.random.default_rng(i))
        t.to_csv(cell / "results.csv", index=False)
        tables.append((cell / "results.csv").read_text().splitlines())
    report = combine(tmp_path)
    assert report == tmp_path / "report.html" and report.exists()
    combined = (tmp_path / "results.csv").read_text().splitlines()
    assert combined == tables[0] + tables[1][1:]  # rows copied unchanged
    (tmp_path / "report.html").unlink()
    CombineReport().on_multirun_end(OmegaConf.create({"hydra": {"sweep": {"dir": str(tmp_path)}}}))
    assert (tmp_path / "report.html").exists()
    assert len(load_results(tmp_path)) == 8  # the combined table, not cells + combined


def test_command_line(run_dir, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["build", str(run_dir / "results.csv"), "--out", str(out)]) == 0
    assert capsys.readouterr().out.strip() == str(out / "report.html")
    assert main(["build", str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "nowhere" in err[0]


def test_the_page_escapes_text_and_keeps_html():
    from reports.pages.html import STYLE, page

    text = page(title="a<b & 'c'", about="1 trial", note="n", failures="<table>f</table>",
                sections=[{"anchor": "ds-x", "dataset": 'x"y', "metric": "fit_px",
                           "table": "<table>t</table>", "images": []}], sweeps=[],
                verdict={"title": "passed", "coverage": None, "css": "improved", "rows": [],
                         "counts": "1 unchanged rows"})
    assert text == (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>a&lt;b &amp; '
        "&#39;c&#39;</title>\n" + STYLE + "</head><body>\n<h1>a&lt;b &amp; &#39;c&#39;</h1>\n"
        '<section class="verdict" id="verdict"><h2 class="improved">Regression check: passed'
        "</h2>\n<ul><li>every cell unchanged, no method slower</li></ul>\n<p>1 unchanged rows; "
        "details in regression.md and regression.csv</p></section>\n"
        '<p class="note">1 trial</p>\n<p class="note">n</p>\n'
        '\n<h2 id="ds-x">x&#34;y</h2>\n<p>metric: fit_px (pixels)</p>\n<table>t</table>\n'
        "\n\n<h2>Failed, skipped and partial trials</h2>\n<table>f</table>\n</body></html>")


def test_the_reports_header_counts_in_the_singular_and_plural():
    from reports.pages.html import _about

    one = pd.DataFrame({"method": ["weak"], "dataset": ["approach"]})
    two = pd.DataFrame({"method": ["weak", "para"], "dataset": ["approach", "approach"]})
    assert _about(one).startswith("1 trial of 1 method on 1 dataset; version -;")
    assert _about(two).startswith("2 trials of 2 methods on 1 dataset; ")
