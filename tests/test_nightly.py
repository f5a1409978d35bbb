"""End to end through `python -m bench suite=...` on a copy of the project in its own git
repository: the unchanged copy passes its own baseline with every accuracy row unchanged;
a commit whose `weak` stretches depth by 3% and whose `para` is 1.6x slower (a busy-wait
after its real work) exits 1 with exactly those regressions in regression.csv and in the
report's verdict; the history names that commit as the change point of weak's cells."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from reports import history

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("bench", "methods", "datasets", "reports")
DATASETS = ("approach", "lateral", "orbit", "axial", "christy")

MINI = """
name: mini
trials: 20
baseline: {baseline}
update_baseline: false
history: ${{history}}
blocks:
  - methods: [orthographic, weak, para]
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
BUSY = """

import time as _time

_reconstruct = Para.reconstruct


def _slower(self, sequence):
    start = _time.perf_counter()
    rec = _reconstruct(self, sequence)
    until = _time.perf_counter() + 0.6 * (_time.perf_counter() - start)
    while _time.perf_counter() < until:
        pass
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


def test_nightly_catches_injected_changes_and_remembers_them(tmp_path):
    repo, out = tmp_path / "repo", tmp_path / "out"
    repo.mkdir()
    copy_project(repo)
    (repo / "bench" / "conf" / "suite" / "mini.yaml").write_text(
        MINI.format(baseline=tmp_path / "baseline.csv", datasets=", ".join(DATASETS)))
    git(repo, "add", "-A")
    git(repo, "commit", "-q", "-m", "mini suite")
    env = dict(os.environ, PYTHONPATH=str(repo))

    def nightly(*extra):
        r = subprocess.run([sys.executable, "-m", "bench", "suite=mini", "progress=false",
                            f"out_root={out}", *extra], cwd=tmp_path, env=env,
                           capture_output=True, text=True, timeout=600)
        runs = sorted((out / "runs").iterdir())
        table = runs[-1] / "regression.csv"
        return r, pd.read_csv(table) if table.exists() else None, runs[-1]

    r, _, _ = nightly("suite.update_baseline=true")
    assert r.returncode == 0, r.stderr[-3000:]
    assert f"# commit: {git(repo, 'rev-parse', 'HEAD')}" in (tmp_path / "baseline.csv").read_text()

    r, table, _ = nightly()
    assert r.returncode == 0, r.stdout[-3000:]
    accuracy = table[table["metric"] != "time_ratio"]
    assert len(accuracy) == 3 * len(DATASETS) and set(accuracy["verdict"]) == {"unchanged"}
    assert "regressed" not in set(table["verdict"])

    with open(repo / "methods" / "weak.py", "a") as fh:
        fh.write(STRETCH)
    with open(repo / "methods" / "para.py", "a") as fh:
        fh.write(BUSY)
    git(repo, "commit", "-q", "-am", "weak stretches depth, para busy-waits")
    changed = git(repo, "rev-parse", "HEAD")
    r, table, folder = nightly()
    assert r.returncode == 1, r.stdout[-3000:]
    regressed = table[table["verdict"] == "regressed"]
    weak = table[(table["method"] == "weak") & (table["metric"] != "time_ratio")]
    rose = weak[weak["difference"] / weak["baseline"] > 0.02]
    assert len(rose) >= 1 and set(rose["verdict"]) == {"regressed"}
    assert set(regressed["method"]) == {"weak", "para"}
    assert regressed.loc[regressed["method"] == "para", "metric"].tolist() == ["time_ratio"]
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
    assert set(points["method"]) == {"weak"}  # para only got slower: same numbers
    first = points.groupby("dataset").first()
    assert len(first) == len(DATASETS)
    assert set(first["commit"]) == {changed} and set(first["run"]) == {3}
    page = (out / "history.html").read_text()
    assert changed in page.split('id="change-points"')[1].split('id="speed"')[0]


def test_a_bad_threshold_is_refused_before_any_cell_runs(tmp_path):
    r = subprocess.run([sys.executable, "-m", "bench", "suite=nightly",
                        "suite.speed_threshold=fast", f"out_root={tmp_path}"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1] == (
        "error: regression threshold speed='fast'; give a number >= 0")
    assert not list(tmp_path.rglob("results.csv"))
