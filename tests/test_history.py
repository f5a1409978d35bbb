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
from reports.nightly import history
from reports.__main__ import main
from reports.nightly.regression import Baseline, baseline_table, check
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


@pytest.mark.parametrize("status, dirty", [(b"", False), (b" M bench/runner.py\n", True),
                                           (None, None)], ids=["clean", "changed", "no-git"])
def test_provenance_names_commit_versions_and_machine(monkeypatch, status, dirty):
    """dirty: what `git status --porcelain` says of the tracked files (None: git failed)."""
    asked = []
    monkeypatch.setattr(history, "git_output", lambda *args: asked.append(args) or status)
    meta = history.provenance(run("abc123"))
    assert asked == [("status", "--porcelain", "--untracked-files=no")]
    assert meta["commit"] == "abc123"
    assert meta["dirty"] is dirty
    assert '"numpy"' in meta["versions"] and '"cpus"' in meta["machine"]


def test_a_store_of_another_schema_or_no_store_is_refused(tmp_path):
    store = tmp_path / "h.sqlite"
    record(store, run("aaa"))
    with sqlite3.connect(store) as conn:
        conn.execute("UPDATE meta SET value = '99' WHERE key = 'schema'")
    with pytest.raises(InputError, match="history schema 99; this version reads schema 2"):
        history.load(store)
    (tmp_path / "junk.sqlite").write_text("not a database at all " * 100)
    with pytest.raises(InputError, match="not a history store"):
        history.load(tmp_path / "junk.sqlite")
    with pytest.raises(InputError, match="no history store there"):
        history.load(tmp_path / "none.sqlite")


def test_change_points_name_the_commit_range_between_two_runs(tmp_path):
    store = tmp_path / "h.sqlite"
    for commit, factor in (("aaa", 1.0), ("bbb", 1.05), ("ccc", 1.05), ("ddd", 1.0)):
        record(store, run(commit, factor))
    points = history.change_points(history.load(store))
    assert points[["method", "dataset", "metric", "series", "run", "previous", "since",
                   "commit"]].values.tolist() == [
        ["weak", "approach", "shape_rms_mirror", "mini", 2, 1, "aaa", "bbb"],
        ["weak", "approach", "shape_rms_mirror", "mini", 4, 3, "ccc", "ddd"]]
    df = run("aaa")
    mean = df.loc[(df["method"] == "weak") & (df["dataset"] == "approach"),
                  "shape_rms_mirror"].mean()
    assert points["difference"].tolist() == pytest.approx([0.05 * mean, -0.05 * mean])
    assert points["relative"].iloc[0] == pytest.approx(0.05)
    assert points["changed"].tolist() == [20, 20]
    assert points["culprit"].tolist() == ["", ""]


def test_a_culprit_found_by_a_bisection_is_named_with_its_change_point(tmp_path):
    store = tmp_path / "h.sqlite"
    record(store, run("aaa"))
    bad = record(store, run("ccc", 1.05))
    with sqlite3.connect(store) as conn:
        conn.execute("INSERT INTO culprits VALUES (?, 'weak', 'approach', 'shape_rms_mirror', "
                     "'bbb', 'weak: stretch depth')", (bad,))
    [point] = history.change_points(history.load(store)).itertuples()
    assert (point.since, point.commit, point.culprit) == ("aaa", "ccc",
                                                          "bbb weak: stretch depth")
    page = history.write_page(store).read_text()
    assert "aaa..ccc" in page and "bbb weak: stretch depth" in page


def test_ad_hoc_runs_and_other_machines_are_series_of_their_own(tmp_path):
    store = tmp_path / "h.sqlite"
    record(store, run("aaa"))
    history.record_run(store, run("bbb", 1.05), meta=dict(META, commit="bbb"))  # ad hoc
    history.record_run(store, run("ccc", 1.05), suite="mini",
                       meta=dict(META, commit="ccc", machine='{"node": "other"}'))
    record(store, run("ddd"))
    h = history.load(store)
    assert h.runs["series"].tolist() == ["mini", "ad hoc", "mini", "mini"]
    assert history.change_points(h).empty  # each series repeats its own numbers
    record(store, run("eee", 1.05))
    [point] = history.change_points(history.load(store)).itertuples()
    assert (point.series, point.run, point.previous, point.since) == ("mini", 5, 4, "ddd")


def slower(commit: str, factor: float) -> pd.DataFrame:
    df = run(commit)
    df.loc[df["method"] == "para", "seconds"] *= factor
    return df


def test_a_speed_step_against_the_previous_runs_is_a_change_point(tmp_path):
    """Ratios 0.2 (0.002 s over 0.01 s) for three runs, then para 1.6x slower for three
    (a step at run 4: x1.6 over the median of runs 1-3; runs 5 and 6 are judged against
    the runs since that step, the same), then fast again (a step down at run 7)."""
    store = tmp_path / "h.sqlite"
    for commit, factor in (("a", 1), ("b", 1), ("c", 1), ("d", 1.6), ("e", 1.6), ("f", 1.6),
                           ("g", 1)):
        record(store, slower(commit, factor))
    points = history.change_points(history.load(store))
    speed = points[points["metric"] == "time_ratio"]
    assert speed[["method", "dataset", "run", "previous", "since", "commit"]].values.tolist() \
        == [["para", "*", 4, 3, "c", "d"], ["para", "*", 7, 6, "f", "g"]]
    assert speed["difference"].tolist() == pytest.approx([0.6, 1 / 1.6 - 1], abs=0.05)
    assert (points["metric"] != "time_ratio").sum() == 0


def test_speed_reference_is_the_median_of_the_last_runs_on_this_machine(tmp_path):
    store = tmp_path / "h.sqlite"
    here = '{"node": "here"}'
    ref = history.speed_reference(store, "mini", here)
    assert ref.ratios is None and "holds no run of mini on this one yet" in ref.about
    for i, factor in enumerate((1.0, 1.0, 2.0, 2.0, 2.0, 2.0, 3.0), 1):
        history.record_run(store, slower(f"c{i}", factor), suite="mini",
                           meta=dict(META, commit=f"c{i}", machine=here), when=f"2026-12-0{i}")
    history.record_run(store, slower("x", 9.0), suite="mini",
                       meta=dict(META, commit="x", machine='{"node": "elsewhere"}'))
    ref = history.speed_reference(store, "mini", here, k=5)
    para = ref.ratios[ref.ratios["method"] == "para"]["value"]
    # the last five runs here have para 2, 2, 2, 2, 3 times 0.002 s over 0.01 s: median 0.4
    assert para.tolist() == pytest.approx([0.4, 0.4], rel=0.1)
    assert ref.about.startswith("the median of the last 5 runs of mini on this machine in "
                                "the history store (runs 3-7, 2026-12-03 to 2026-12-07)")


def test_a_store_of_schema_1_is_upgraded_in_place(tmp_path):
    store = tmp_path / "h.sqlite"
    with sqlite3.connect(store) as conn:
        conn.executescript(SCHEMA_1)
        conn.execute("INSERT INTO runs (time, suite) VALUES ('2026-12-01', 'nightly')")
        conn.execute("INSERT INTO cells (run, method, dataset, ok, time_ratio) VALUES "
                     "(1, 'weak', 'approach', 20, 0.2)")
    record(store, run("bbb"))
    h = history.load(store)
    assert h.runs["suite"].tolist() == ["nightly", "mini"] and len(h.culprits) == 0
    assert h.cells["timed"].tolist()[0] == 20  # before the upgrade: its ok trials


SCHEMA_1 = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
INSERT INTO meta VALUES ('schema', '1');
CREATE TABLE runs (id INTEGER PRIMARY KEY AUTOINCREMENT, time TEXT NOT NULL,
    commit_id TEXT, dirty INTEGER, versions TEXT, machine TEXT, suite TEXT, folder TEXT,
    verdict TEXT);
CREATE TABLE cells (run INTEGER NOT NULL REFERENCES runs(id), method TEXT, dataset TEXT,
    metric TEXT, trials INTEGER, ok INTEGER, failed INTEGER, skipped INTEGER, mean REAL,
    ci_low REAL, ci_high REAL, time_ratio REAL, PRIMARY KEY (run, method, dataset));
CREATE TABLE trials (run INTEGER NOT NULL REFERENCES runs(id), method TEXT, dataset TEXT,
    trial INTEGER, seed INTEGER, status TEXT, value REAL, seconds REAL, ref_seconds REAL);
CREATE TABLE verdicts (run INTEGER NOT NULL REFERENCES runs(id), method TEXT,
    dataset TEXT, metric TEXT, verdict TEXT, baseline REAL, current REAL, difference REAL,
    ci_low REAL, ci_high REAL, threshold REAL, pairs INTEGER, new_failures INTEGER,
    fixed_failures INTEGER);
"""


def test_a_changed_status_is_a_change_point(tmp_path):
    store = tmp_path / "h.sqlite"
    record(store, run("aaa"))
    failed = run("bbb")
    failed.loc[failed.index[0], ["status", "shape_rms_mirror"]] = ["failed", np.nan]
    record(store, failed)
    [point] = history.change_points(history.load(store)).itertuples()
    assert (point.method, point.commit, point.changed, point.note) == (
        "weak", "bbb", 1, "1 trials changed status")


@pytest.mark.parametrize("change", ["fewer trials", "other seeds"])
def test_trials_that_differ_are_a_change_point_without_a_difference(tmp_path, change):
    """Runs whose trials of a cell cannot be paired (fewer trials, other seeds) are not
    compared value by value: the change point says so, with no difference."""
    store = tmp_path / "h.sqlite"
    record(store, run("aaa"))
    other = run("bbb")
    if change == "fewer trials":
        other = other[other["trial"] < 10]
    else:
        other["seed"] = other["seed"] + 1000
    record(store, other)
    points = history.change_points(history.load(store))
    assert len(points) == 4  # every cell: none of them can be paired
    assert set(points["note"]) == {"trials or seeds differ"}
    assert set(points["changed"]) == {20}  # the larger of the two runs' trial counts
    assert points["difference"].isna().all() and points["relative"].isna().all()


def test_speed_spread_counts_the_growths_and_regressions_of_the_checked_runs(tmp_path):
    """Two checked runs whose verdicts are set by hand: weak's speed grew x1.1 then x0.8,
    para's x1.5 (regressed) then x1.05; weak on lateral regressed in the second run."""
    store = tmp_path / "h.sqlite"
    growths = {"weak": (0.1, -0.2), "para": (0.5, 0.05)}
    for k, commit in enumerate(("aaa", "bbb")):
        df = run(commit)
        verdict = check(df, Baseline(baseline_table(df))).table
        for method, (first, second) in growths.items():
            row = (verdict["metric"] == "time_ratio") & (verdict["method"] == method)
            growth = (first, second)[k]
            verdict.loc[row, ["difference", "verdict"]] = [
                growth, "regressed" if growth > 0.3 else "unchanged"]
        if k == 1:
            row = (verdict["metric"] != "time_ratio") & (verdict["method"] == "weak") & (
                verdict["dataset"] == "lateral")
            verdict.loc[row, "verdict"] = "regressed"
        record(store, df, verdict)
    record(store, run("ccc"))  # not checked: not counted
    spread = history.speed_spread(history.load(store)).set_index("method")
    assert spread.index.tolist() == ["weak", "para", "accuracy (any cell)"]
    assert spread["runs"].tolist() == [2, 2, 2]
    assert spread.loc[["weak", "para"], "min_growth"].tolist() == pytest.approx([0.8, 1.05])
    assert spread.loc[["weak", "para"], "max_growth"].tolist() == pytest.approx([1.1, 1.5])
    assert spread["regressed"].tolist() == [0, 1, 1]
    assert spread.loc["accuracy (any cell)", ["min_growth", "max_growth"]].isna().all()


def test_concurrent_writers_each_record_whole_runs(tmp_path):
    store = tmp_path / "h.sqlite"
    run("aaa").to_csv(tmp_path / "results.csv", index=False)
    code = textwrap.dedent(f"""
        import sys
        from reports.nightly.history import record_run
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
    assert 'id="cell-mini-weak-approach"' in text and ">baseline</text>" in text
    changes = text.split('id="change-points"')[1].split('id="speed"')[0]
    assert '<a href="#cell-mini-weak-approach">weak on approach</a>' in changes
    assert "<td>aaa..bbb</td>" in changes and "ccc" not in changes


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
    # --out is a folder, as for every command that writes files
    assert main(args + ["--out", str(tmp_path / "hist")]) == 0
    assert (tmp_path / "hist" / "history.html").is_file()
    assert str(tmp_path / "hist" / "history.html") in capsys.readouterr().out


def test_command_line_after_an_ad_hoc_run_says_what_the_store_holds(tmp_path, capsys):
    store = tmp_path / "h.sqlite"
    history.record_run(store, run("aaa"), meta=META, when="2026-12-01")
    assert main(["history", "--history", str(store), "--baseline",
                 str(tmp_path / "none.csv")]) == 0
    out = capsys.readouterr().out
    assert ("The store holds 1 run (1 of ad hoc; 0 checked against a baseline), 4 cell "
            "results and 80 trials, from 2026-12-01 to 2026-12-01.") in out
    assert "No run checked against a baseline yet" in out
    assert "No checked runs in the store." not in out


def test_runs_with_the_same_trials_are_compared_as_arrays_as_the_pairing_would():
    # one cell over five runs: unchanged, a moved value and a changed status, then fewer
    # trials (paired by the table), then the same trials in another order
    base = pd.DataFrame({"trial": range(4), "seed": range(10, 14), "status": ["ok"] * 4,
                         "value": [0.1, 0.2, 0.3, 0.4]})
    moved = base.assign(value=[0.1, 0.25, 0.3, 0.4], status=["ok", "ok", "ok", "failed"])
    runs = [base, base, moved, moved.iloc[:3], moved.iloc[[2, 0, 1]]]
    cell = pd.concat([r.assign(run=k + 1) for k, r in enumerate(runs)], ignore_index=True)
    found = history._cell_changes(cell)
    pairwise = [(k + 1, k, history._change(runs[k - 1], runs[k]))
                for k in range(1, len(runs))]
    assert found == [(r, p, c) for r, p, c in pairwise if c]
    assert [r for r, _, _ in found] == [3, 4]  # run 5 is run 4's trials reordered
    assert found[0][2]["changed"] == 2 and found[0][2]["note"] == "1 trials changed status"
