"""The history store: runs recorded whole, safely from concurrent writers, a store of
another schema refused; change points name the run (and commit) where a cell's trials
moved; the page and `python -m reports history`."""
import sqlite3
import subprocess
import sys
import textwrap

import numpy as np
import pandas as pd
import pytest

from bench.types import InputError
from reports import history
from reports.__main__ import main
from reports.regression import Baseline, baseline_table, check
from reports.testing import Cell, synthetic_results

CELLS = [Cell(m, d, e) for m, e in (("weak", 0.1), ("para", 0.06)) for d in ("approach", "lateral")]
META = {"commit": "aaa", "dirty": False, "versions": "{}", "machine": "{}"}


def run(commit: str, factor: float = 1.0) -> pd.DataFrame:
    """The same seeded trials each time; weak on approach's errors times `factor`."""
    df = synthetic_results(CELLS, 20, np.random.default_rng(0)).assign(commit=commit)
    weak = (df["method"] == "weak") & (df["dataset"] == "approach")
    df.loc[weak, "shape_rms_mirror"] *= factor
    return df


def record(store, df, verdict=None, when="2026-12-0%d"):
    n = len(history.load(store).runs) + 1 if store.exists() else 1
    return history.record_run(store, df, verdict, suite="mini", meta=dict(META, commit=df[
        "commit"].iloc[0]), when=when % n)


def test_a_run_is_recorded_whole(tmp_path):
    store = tmp_path / "h.sqlite"
    df = run("aaa")
    verdict = check(df, Baseline(baseline_table(df))).table
    assert record(store, df, verdict) == 1
    h = history.load(store)
    assert h.runs[["commit_id", "suite", "verdict"]].values.tolist() == [["aaa", "mini", "passed"]]
    assert len(h.cells) == 4 and len(h.trials) == 80 and len(h.verdicts) == len(verdict)
    weak = h.trials[(h.trials["method"] == "weak") & (h.trials["dataset"] == "approach")]
    expected = df.loc[(df["method"] == "weak") & (df["dataset"] == "approach"), "shape_rms_mirror"]
    np.testing.assert_array_equal(weak["value"].to_numpy(), expected.to_numpy())
    assert h.cells["time_ratio"].to_numpy() == pytest.approx(0.2, rel=0.2)


def test_provenance_names_commit_versions_and_machine():
    meta = history.provenance(run("abc123"))
    assert meta["commit"] == "abc123"
    assert meta["dirty"] in (True, False, None)
    assert '"numpy"' in meta["versions"] and '"cpus"' in meta["machine"]


def test_a_store_of_another_schema_or_no_store_is_refused(tmp_path):
    store = tmp_path / "h.sqlite"
    record(store, run("aaa"))
    with sqlite3.connect(store) as conn:
        conn.execute("UPDATE meta SET value = '99' WHERE key = 'schema'")
    with pytest.raises(InputError, match="history schema 99; this version reads schema 1"):
        history.load(store)
    (tmp_path / "junk.sqlite").write_text("not a database at all " * 100)
    with pytest.raises(InputError, match="not a history store"):
        history.load(tmp_path / "junk.sqlite")
    with pytest.raises(InputError, match="no history store there"):
        history.load(tmp_path / "none.sqlite")


def test_change_points_name_the_run_and_commit_that_moved_a_cell(tmp_path):
    store = tmp_path / "h.sqlite"
    for commit, factor in (("aaa", 1.0), ("bbb", 1.05), ("ccc", 1.05), ("ddd", 1.0)):
        record(store, run(commit, factor))
    points = history.change_points(history.load(store))
    assert points[["method", "dataset", "run", "commit", "previous"]].values.tolist() == [
        ["weak", "approach", 2, "bbb", 1], ["weak", "approach", 4, "ddd", 3]]
    df = run("aaa")
    mean = df.loc[(df["method"] == "weak") & (df["dataset"] == "approach"),
                  "shape_rms_mirror"].mean()
    assert points["difference"].tolist() == pytest.approx([0.05 * mean, -0.05 * mean])
    assert points["relative"].iloc[0] == pytest.approx(0.05)
    assert points["changed"].tolist() == [20, 20]


def test_a_changed_status_is_a_change_point(tmp_path):
    store = tmp_path / "h.sqlite"
    record(store, run("aaa"))
    failed = run("bbb")
    failed.loc[failed.index[0], ["status", "shape_rms_mirror"]] = ["failed", np.nan]
    record(store, failed)
    [point] = history.change_points(history.load(store)).itertuples()
    assert (point.method, point.commit, point.changed, point.note) == (
        "weak", "bbb", 1, "1 trials changed status")


def test_concurrent_writers_each_record_whole_runs(tmp_path):
    store = tmp_path / "h.sqlite"
    run("aaa").to_csv(tmp_path / "results.csv", index=False)
    code = textwrap.dedent(f"""
        import sys
        from reports.history import record_run
        from reports.results import load_results
        df = load_results({str(tmp_path / 'results.csv')!r})
        for _ in range(3):
            record_run({str(store)!r}, df, suite=sys.argv[1])
    """)
    writers = [subprocess.Popen([sys.executable, "-c", code, name]) for name in "ab"]
    assert [w.wait(timeout=120) for w in writers] == [0, 0]
    h = history.load(store)
    assert sorted(h.runs["suite"]) == ["a"] * 3 + ["b"] * 3
    assert h.trials.groupby("run").size().tolist() == [80] * 6


def test_the_page_shows_cells_baseline_and_change_points(tmp_path):
    store = tmp_path / "h.sqlite"
    base = run("aaa")
    for commit, factor in (("aaa", 1.0), ("bbb", 1.05), ("ccc", 1.05)):
        df = run(commit, factor)
        record(store, df, check(df, Baseline(baseline_table(base))).table)
    page = history.write_page(store, baseline=Baseline(baseline_table(base)))
    assert page == tmp_path / "history.html"
    text = page.read_text()
    assert text.count("<svg") == 8  # mean error and time ratio of each of the 4 cells
    assert 'id="cell-weak-approach"' in text and ">baseline</text>" in text
    changes = text.split('id="change-points"')[1].split('id="speed"')[0]
    assert '<a href="#cell-weak-approach">weak on approach</a>' in changes
    assert "<td>bbb</td>" in changes and "ccc" not in changes


def test_command_line_records_a_folder_and_writes_the_page(tmp_path, capsys):
    folder = tmp_path / "run"
    folder.mkdir()
    df = run("aaa")
    df.to_csv(folder / "results.csv", index=False)
    check(df, Baseline(baseline_table(df))).write(folder)
    store = tmp_path / "h.sqlite"
    args = ["history", "--history", str(store), "--baseline", str(tmp_path / "none.csv")]
    assert main(args + ["--add", str(folder)]) == 0
    out = capsys.readouterr().out
    assert "recorded run 1" in out and str(tmp_path / "history.html") in out
    assert history.load(store).verdicts["verdict"].eq("unchanged").all()
    assert main(["history", "--history", str(tmp_path / "none.sqlite")]) == 2
