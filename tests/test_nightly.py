"""End to end through `python -m bench suite=...` on a copy of the project in its own git
repository: the unchanged copy passes its own baseline with every accuracy row unchanged;
a commit whose `weak` stretches depth by 3% and whose `para` is 5x slower (on a clock that
moves only when bench reads it: the machine's load cannot decide) exits 1 with exactly
those regressions in regression.csv and in the report's verdict; the history names that commit (and the one before it) as the change
point of weak's cells. A tiny suite with a recorded cell: an empty data root fails the
check naming the cell, suite.recorded=false and suite.allow_missing leave it out on
purpose; on a machine other than the baseline's, speed is judged against the history."""
import html
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from helpers import fake_clock
from reports.nightly import history

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("bench", "methods", "datasets", "reports")
DATASETS = ("approach", "lateral", "orbit", "axial", "christy")

SUITE = """
name: {name}
trials: {trials}
baseline: {baseline}
update_baseline: false
history: ${{history}}
blocks:
  - methods: [{methods}]
    datasets: [{datasets}]
"""

# Appended to the copy's methods: the changes a careless commit might make.
STRETCH = """

_reconstruct = Weak.reconstruct


def _stretched(self, sequence):
    rec = _reconstruct(self, sequence)
    rec.points = rec.points * np.array([1.0, 1.0, 1.03])
    return rec


Weak.reconstruct = _stretched
"""
# On the tests' clock (helpers.FAKE_CLOCK: a trial lasts one tick) para's trials last five:
# a slowdown of 5x against the threshold of 1.3x, whatever the machine's load.
SLOW = """

import bench.guard as _guard

_reconstruct = Para.reconstruct


def _slower(self, sequence):
    rec = _reconstruct(self, sequence)
    _guard.time.spend(4)
    return rec


Para.reconstruct = _slower
"""


def git(repo: Path, *args: str) -> str:
    return subprocess.run(["git", "-c", "user.name=test", "-c", "user.email=test@example.org",
                           *args], cwd=repo, check=True, capture_output=True,
                          text=True).stdout.strip()


def copy_project(dest: Path) -> None:
    """The project's packages as they are in this checkout, committed in a new repository."""
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", *PACKAGES],
                           cwd=ROOT, check=True, capture_output=True, text=True).stdout.split()
    for name in files:
        if (ROOT / name).is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, dest / name)
    git(dest, "init", "-q")
    git(dest, "add", "-A")
    git(dest, "commit", "-q", "-m", "unchanged")


def mini_project(tmp: Path, suite: str) -> tuple[Path, dict]:
    """A copy of the project in tmp/repo with `suite` as its suite `mini`, committed, and
    the environment that runs that copy."""
    repo = tmp / "repo"
    repo.mkdir()
    copy_project(repo)
    (repo / "bench" / "conf" / "suite" / "mini.yaml").write_text(suite)
    git(repo, "add", "-A")
    git(repo, "commit", "-q", "-m", "mini suite")
    return repo, dict(os.environ, PYTHONPATH=str(repo))


def run_mini(env: dict, cwd: Path, out: Path, *extra: str):
    """`python -m bench suite=mini` of the copy that `env` runs: the finished process and
    the newest run folder under `out`."""
    r = subprocess.run([sys.executable, "-m", "bench", "suite=mini", "progress=false",
                        f"out_root={out}", *extra], cwd=cwd, env=env,
                       capture_output=True, text=True, timeout=600)
    return r, sorted((out / "runs").iterdir())[-1]


def test_nightly_catches_injected_changes_and_remembers_them(tmp_path):
    out = tmp_path / "out"
    repo, env = mini_project(tmp_path, SUITE.format(
        name="mini", trials=20, baseline=tmp_path / "baseline.csv",
        methods="orthographic, weak, para", datasets=", ".join(DATASETS)))
    env = fake_clock(tmp_path / "clock", env)  # speed decided by the rule, not the load

    def nightly(*extra):
        r, folder = run_mini(env, tmp_path, out, *extra)
        table = folder / "regression.csv"
        return r, pd.read_csv(table) if table.exists() else None, folder

    r, _, _ = nightly("suite.update_baseline=true")
    assert r.returncode == 0, r.stderr[-3000:]
    assert f"# commit: {git(repo, 'rev-parse', 'HEAD')}" in (tmp_path / "baseline.csv").read_text()

    r, table, _ = nightly()
    assert r.returncode == 0, r.stdout[-3000:]
    accuracy = table[table["metric"] != "time_ratio"]
    assert len(accuracy) == 3 * len(DATASETS) and set(accuracy["verdict"]) == {"unchanged"}
    speed = table[table["metric"] == "time_ratio"]  # one tick a trial, one a reference call
    assert set(speed["verdict"]) == {"unchanged"} and (speed["difference"] == 0).all()

    with open(repo / "methods" / "weak.py", "a") as fh:
        fh.write(STRETCH)
    with open(repo / "methods" / "para.py", "a") as fh:
        fh.write(SLOW)
    git(repo, "commit", "-q", "-am", "weak stretches depth, para is slower")
    changed = git(repo, "rev-parse", "HEAD")
    r, table, folder = nightly()
    assert r.returncode == 1, r.stdout[-3000:]
    regressed = table[table["verdict"] == "regressed"]
    weak = table[(table["method"] == "weak") & (table["metric"] != "time_ratio")]
    rose = weak[weak["difference"] / weak["baseline"] > 0.02]
    assert len(rose) >= 1 and set(rose["verdict"]) == {"regressed"}
    assert set(regressed["method"]) == {"weak", "para"}
    assert regressed.loc[regressed["method"] == "para", "metric"].tolist() == ["time_ratio"]
    # 5 ticks a trial over the baseline's 1 (its reference calls still last one tick each)
    (growth,) = regressed.loc[regressed["method"] == "para", "difference"]
    assert growth == pytest.approx(4.0, abs=1e-9)  # exp of a median of logs: to rounding
    assert set(regressed.loc[regressed["method"] == "weak", "metric"]) == {"shape_rms_mirror"}
    report = (folder / "report.html").read_text()
    banner = report.split('id="verdict"')[1].split("</section>")[0]
    assert "Regression check: REGRESSED" in banner and "regressed: para speed" in banner
    assert 'href="#ds-approach"' in banner and "history.html" in banner

    git(repo, "revert", "--no-edit", "HEAD")
    r, table, _ = nightly()
    assert r.returncode == 0, r.stdout[-3000:]

    h = history.load(out / "history.sqlite")
    assert h.runs["verdict"].tolist() == ["new baseline", "passed", "regressed", "passed"]
    points = history.change_points(h)
    accuracy = points[points["metric"] != "time_ratio"]
    assert set(accuracy["method"]) == {"weak"}  # para only got slower: same numbers
    first = accuracy.groupby("dataset").first()
    assert len(first) == len(DATASETS)
    unchanged = git(repo, "rev-parse", "HEAD~2")
    assert set(first["commit"]) == {changed} and set(first["run"]) == {3}
    assert set(first["since"]) == {unchanged}  # the range: the run before's commit..this one
    steps = points[(points["metric"] == "time_ratio") & (points["method"] == "para")]
    assert steps["run"].tolist()[:1] == [3]  # the slow para is a speed change point
    page = (out / "history.html").read_text()
    assert f"{unchanged[:12]}..{changed[:12]}" in page.split('id="change-points"')[1].split(
        'id="speed"')[0]


def test_a_bad_threshold_is_refused_before_any_cell_runs(tmp_path):
    r = subprocess.run([sys.executable, "-m", "bench", "suite=nightly",
                        "suite.speed_threshold=fast", f"out_root={tmp_path}"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1] == (
        "error: regression threshold speed='fast'; give a number >= 0")
    assert not list(tmp_path.rglob("results.csv"))


# A generated block and a recorded one; these tests judge coverage and the speed
# reference, not timings (speed thresholds of 100).
TINY = SUITE + """  - methods: [weak]
    datasets: [house]
    recorded: true
recorded: true
allow_missing: []
speed_threshold: 100
speed_threshold_long: 100
"""


def tiny(tmp_path, *extra, data_root, out="out"):
    """`python -m bench suite=tiny ...` with the data root given, out_root tmp_path / out;
    (result, the run's regression.md)."""
    conf = tmp_path / "conf" / "suite"
    if not conf.is_dir():
        conf.mkdir(parents=True)
        (conf / "tiny.yaml").write_text(TINY.format(
            name="tiny", trials=10, baseline=tmp_path / "baseline.csv", methods="weak, para",
            datasets="approach"))
    env = dict(os.environ, BENCH_DATA_ROOT=str(data_root))
    r = subprocess.run([sys.executable, "-m", "bench", "suite=tiny", "progress=false",
                        f"hydra.searchpath=[file://{tmp_path / 'conf'}]",
                        f"out_root={tmp_path / out}", *extra], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=600)
    runs = sorted((tmp_path / out / "runs").iterdir()) if (tmp_path / out / "runs").is_dir() \
        else []
    md = runs[-1] / "regression.md" if runs else None
    return r, md.read_text() if md is not None and md.is_file() else ""


def tiny_baseline(tmp_path):
    """The tiny suite's baseline of its generated cells; the empty data root it ran with."""
    empty = tmp_path / "empty"
    empty.mkdir()
    r, _ = tiny(tmp_path, "suite.recorded=false", "suite.update_baseline=true",
                data_root=empty)
    assert r.returncode == 0, r.stderr[-3000:]
    return empty


def test_cells_that_did_not_run_fail_the_check_unless_left_out_on_purpose(tmp_path):
    empty = tiny_baseline(tmp_path)
    with open(tmp_path / "baseline.csv", "a") as fh:  # as if made with the recorded data
        fh.write("weak,house,0,0,ok,shape_rms_mirror,0.15\n")

    r, md = tiny(tmp_path, data_root=empty)
    assert r.returncode == 1, r.stdout[-3000:]
    why = (f"no recorded data in the data root {empty}; fetch it with `python -m datasets "
           "fetch all`, or point data_root=PATH or BENCH_DATA_ROOT at a copy")
    assert md.splitlines()[0] == f"# 1 of 3 cells did not run: {why}"
    assert f"Note: did not run: weak on house ({why})" in md
    assert "Regression check: FAILED; of the 2 cells that ran: no regression." in r.stdout
    assert r.stdout.splitlines()[0] == f"the recorded cells do not run: {why}"  # said once
    report = sorted((tmp_path / "out" / "runs").iterdir())[-1] / "report.html"
    banner = report.read_text().split('id="verdict"')[1].split("</section>")[0]
    assert f"1 of 3 cells did not run: {why}" in html.unescape(banner)
    assert "missing: weak on house" in banner

    r, md = tiny(tmp_path, "suite.recorded=false", data_root=empty)
    assert r.returncode == 0, r.stdout[-3000:]
    assert md.startswith("# Regression check: passed")
    assert ("Left out on purpose, not judged: 1 baseline cell.\n"
            "- suite.recorded=false: weak on house\n") in md
    r, md = tiny(tmp_path, "suite.allow_missing=[house]", data_root=empty)
    assert r.returncode == 0, r.stdout[-3000:]
    assert "- suite.allow_missing: house: weak on house" in md
    r, _ = tiny(tmp_path, "suite.allow_missing=[colmap]", data_root=empty)
    assert (r.returncode, r.stderr.strip().splitlines()[-1]) == (2, (
        "error: suite.allow_missing: 'colmap' names no cell of the suite; give a method, a "
        "dataset or 'METHOD on DATASET' (wildcards * and ?), e.g. 'weak on approach'"))


def test_a_recorded_suite_without_data_says_so_in_one_line(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    r = subprocess.run([sys.executable, "-m", "bench", "suite=recorded", "progress=false",
                        f"out_root={tmp_path / 'out'}"], cwd=tmp_path, timeout=120,
                       env=dict(os.environ, BENCH_DATA_ROOT=str(empty)),
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr == (f"error: no recorded data in the data root {empty}; fetch it with "
                        "`python -m datasets fetch all`, or point data_root=PATH or "
                        "BENCH_DATA_ROOT at a copy\n")
    assert r.stdout == "" and not list(tmp_path.rglob("results.csv"))


def test_on_another_machine_speed_is_judged_against_the_local_history(tmp_path):
    empty = tiny_baseline(tmp_path)
    r, md = tiny(tmp_path, "suite.recorded=false", data_root=empty)
    assert "Speed, against the baseline's time ratios (made on this machine, commit" in md
    text = (tmp_path / "baseline.csv").read_text()
    (tmp_path / "baseline.csv").write_text(re.sub(  # the baseline made on another machine
        r"(?m)^# machine: .*$", '# machine: {"cpus": 64, "node": "elsewhere"}', text))

    # a fresh machine: its first nightly records and says that speed was not judged
    r, md = tiny(tmp_path, "suite.recorded=false", data_root=empty, out="here")
    assert r.returncode == 0, r.stdout[-3000:]
    assert ("Speed, against nothing: the baseline was made on another machine and the "
            f"history store ({tmp_path / 'here' / 'history.sqlite'}) holds no run of tiny on "
            "this one yet; this run is recorded, and the next one is judged against it") in md
    assert md.count("| not judged |") == 2
    r, md = tiny(tmp_path, "suite.recorded=false", data_root=empty, out="here")
    assert "Speed, against the one earlier run of tiny on this machine in the history" in md
    table = pd.read_csv(sorted((tmp_path / "here" / "runs").iterdir())[-1] / "regression.csv")
    speed = table[table["metric"] == "time_ratio"]
    assert set(speed["pairs"]) == {1} and speed["difference"].notna().all()
    assert set(speed["note"].str[:50]) == {"reference: the one earlier run of tiny on this mac"}
    assert r.returncode == 0, r.stdout[-3000:]
