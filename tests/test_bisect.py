"""`python -m reports bisect` on a copy of the project in its own git repository: five
commits after the good one, the fourth of which stretches weak's depth by 3%. The bisection
names that commit for weak's cells (and for no other), in at most ceil(log2 5) + 1 = 4
reruns, and writes it into regression.csv, regression.md, report.html (with the forensics
of the trial that moved most) and the history store and page. Then: the errors it refuses
with, and what it leaves behind when interrupted (nothing)."""
import json
import math
import sqlite3
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from test_nightly import STRETCH, git, mini_project, run_mini

from bench.types import InputError
from reports.nightly import bisect, forensics, history, regression

pytestmark = pytest.mark.slow

MINI = """
name: mini
trials: 6
baseline: {baseline}
update_baseline: false
history: ${{history}}
blocks:
  - methods: [orthographic, weak]
    datasets: [approach, lateral]
"""
# (file, text appended, subject): the commits after the good one; the fourth is the culprit.
CHANGES = [("datasets/synthetic.py", "\n# generators: unchanged numbers\n", "tidy synthetic"),
           ("methods/orthographic.py", "\n# orthographic: a comment\n", "comment orthographic"),
           ("reports/tables.py", "\n# tables: a comment\n", "comment tables"),
           ("methods/weak.py", STRETCH, "weak stretches depth by 3%"),
           ("bench/runner.py", "\n# runner: a comment\n", "comment runner")]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """The good nightly (the baseline), five commits, tonight's nightly, then the bisect
    command on tonight's run folder."""
    tmp = tmp_path_factory.mktemp("bisect")
    out = tmp / "out"
    repo, env = mini_project(tmp, MINI.format(baseline=tmp / "baseline.csv"))

    def nightly(*extra):
        r, folder = run_mini(env, tmp, out, *extra)
        assert r.returncode in (0, 1), r.stderr[-3000:]
        return folder

    nightly("suite.update_baseline=true")
    commits = []
    for path, text, message in CHANGES:
        with open(repo / path, "a") as fh:
            fh.write(text)
        git(repo, "commit", "-q", "-am", message)
        commits.append(git(repo, "rev-parse", "HEAD"))
    folder = nightly()
    before = regression.load_verdict(folder)
    r = subprocess.run([sys.executable, "-m", "reports", "bisect", str(folder)], cwd=tmp,
                       env=env, capture_output=True, text=True, timeout=600)
    return dict(tmp=tmp, repo=repo, out=out, folder=folder, commits=commits, before=before,
                result=r, env=env)


def test_bisect_names_the_commit_that_stretched_weak(run):
    r = run["result"]
    assert r.returncode == 0, r.stderr[-3000:]
    culprit = run["commits"][3]
    before = run["before"]
    moved = before[before["verdict"].isin(bisect.MOVED) & (before["metric"] != "time_ratio")]
    assert set(moved["method"]) == {"weak"} and len(moved) == 2  # both weak cells, no other

    steps = [ln for ln in r.stdout.splitlines() if ln.startswith("step ")]
    bound = math.ceil(math.log2(len(CHANGES))) + 1
    assert 1 <= len(steps) <= bound
    assert all(ln.startswith(f"step {i}/") for i, ln in enumerate(steps, 1))
    good_sha = git(run["repo"], "rev-parse", f"{culprit}~4")
    assert steps[0] == f"step 1/{bound}: {good_sha[:7]} mini suite: good"
    # the search over 5 commits with the culprit 4th: 2 (good), 3 (good), 4 (bad)
    assert [ln.split(": ", 1)[1] for ln in steps[1:]] == [
        f"{run['commits'][1][:7]} comment orthographic: good",
        f"{run['commits'][2][:7]} comment tables: good",
        f"{culprit[:7]} weak stretches depth by 3%: bad"]
    assert sum(ln.startswith("tonight: ") for ln in r.stdout.splitlines()) == 1

    table = regression.load_verdict(run["folder"])
    weak = table[table["method"] == "weak"]
    named = table[table["culprit"] != ""]
    assert set(named["culprit"]) == {f"{culprit} weak stretches depth by 3%"}
    assert set(zip(named["method"], named["dataset"])) == set(zip(moved["method"],
                                                                  moved["dataset"]))
    assert (weak.drop(columns="culprit").to_numpy().astype(str)
            == before[before["method"] == "weak"].to_numpy().astype(str)).all()
    md = (run["folder"] / "regression.md").read_text()
    assert md.count("## Culprit") == 1 and f"{culprit[:10]}" in md.split("## Culprit")[1]

    conn = sqlite3.connect(run["out"] / "history.sqlite")
    rows = conn.execute("SELECT run, method, dataset, commit_id, subject FROM culprits").fetchall()
    conn.close()
    assert sorted(rows) == [(2, "weak", "approach", culprit, "weak stretches depth by 3%"),
                            (2, "weak", "lateral", culprit, "weak stretches depth by 3%")]
    page = (run["out"] / "history.html").read_text()
    assert culprit in page and "weak stretches depth by 3%" in page
    report = (run["folder"] / "report.html").read_text()
    banner = report.split('id="verdict"')[1].split("</section>")[0]
    assert f"culprit {culprit[:10]} weak stretches depth by 3%" in banner

    # nothing left behind: no worktree, no scratch folder
    assert len(git(run["repo"], "worktree", "list").splitlines()) == 1


def test_forensics_of_the_trial_that_moved_most(run):
    folder = run["folder"] / forensics.FOLDER
    index = json.loads((folder / forensics.INDEX).read_text())
    assert set(index) == {"weak on approach", "weak on lateral"}
    h = history.load(run["out"] / "history.sqlite")
    for name, entry in index.items():
        dataset = entry["dataset"]
        good = h.trials[(h.trials["run"] == 1) & (h.trials["method"] == "weak")
                        & (h.trials["dataset"] == dataset)].set_index("trial")["value"]
        now = h.trials[(h.trials["run"] == 2) & (h.trials["method"] == "weak")
                       & (h.trials["dataset"] == dataset)].set_index("trial")["value"]
        assert entry["trial"] == int((now - good).abs().idxmax())
        assert entry["good"]["value"] == pytest.approx(good[entry["trial"]], rel=1e-9)
        assert entry["tonight"]["value"] == pytest.approx(now[entry["trial"]], rel=1e-9)
        assert entry["good"]["commit"] != entry["tonight"]["commit"]
        # the saved reconstructions: tonight's is the good one with depth stretched by 3%
        a = np.load(folder / entry["good"]["npz"])
        b = np.load(folder / entry["tonight"]["npz"])
        assert np.array_equal(a["points3d"], b["points3d"])
        np.testing.assert_allclose(b["rec_points3d"], a["rec_points3d"] * [1, 1, 1.03],
                                   rtol=1e-12, atol=1e-12)
        # each side's aligned per-point errors make up its recorded shape_rms_mirror
        for side, npz in (("good", a), ("tonight", b)):
            g, e = forensics.aligned(npz["points3d"], npz["rec_points3d"])
            rms = np.sqrt(((e - g) ** 2).sum(axis=1).mean())
            assert rms == pytest.approx(entry[side]["value"], rel=1e-9)
    report = (run["folder"] / "report.html").read_text()
    part = report.split('id="forensics"')[1].split('<h2 id="ds-')[0]
    assert part.count("data:image/png;base64,") == 2
    assert "weak on lateral, trial" in part and "<td>value</td>" in part


def test_one_line_errors(run, tmp_path):
    folder, store = run["folder"], run["out"] / "history.sqlite"
    with pytest.raises(InputError, match="not a git checkout"):
        bisect.plan(folder, store, repo=tmp_path)
    with pytest.raises(InputError, match="no history store there"):
        bisect.plan(folder, tmp_path / "none.sqlite", run["repo"])

    def altered(sql):
        copy = tmp_path / f"h{len(list(tmp_path.iterdir()))}.sqlite"
        copy.write_bytes(store.read_bytes())
        conn = sqlite3.connect(copy)
        conn.execute(sql)
        conn.commit()
        conn.close()
        return copy

    with pytest.raises(InputError, match="no earlier run of suite 'mini'"):
        bisect.plan(folder, altered("UPDATE trials SET value = value * 2 WHERE run = 1"),
                    run["repo"])
    with pytest.raises(InputError, match="not one clean commit"):
        bisect.plan(folder, altered("UPDATE runs SET commit_id = commit_id || '+dirty.1' "
                                    "WHERE id = 2"), run["repo"])
    with pytest.raises(InputError, match="not in the history store"):
        bisect.plan(folder, altered("UPDATE runs SET folder = 'elsewhere' WHERE id = 2"),
                    run["repo"])
    r = subprocess.run([sys.executable, "-m", "reports", "bisect", str(tmp_path)],
                       env=run["env"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stderr.strip() == (
        f"error: {tmp_path}: no regression.csv; bisect takes the run folder of a checked "
        "nightly")


def test_an_interrupted_bisect_leaves_no_worktree_and_no_change(run, tmp_path, monkeypatch):
    folder = run["folder"]
    kept = {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}
    monkeypatch.setattr(bisect.tempfile, "tempdir", str(tmp_path))

    def interrupt(*args, **kwargs):  # Ctrl-C while the first worktree is checked out
        assert len(git(run["repo"], "worktree", "list").splitlines()) == 2
        raise KeyboardInterrupt

    monkeypatch.setattr(bisect.yaml, "safe_dump", interrupt)
    with pytest.raises(KeyboardInterrupt):
        bisect.bisect_folder(folder, run["out"] / "history.sqlite", run["repo"],
                             echo=lambda line: None)
    assert len(git(run["repo"], "worktree", "list").splitlines()) == 1
    assert list(tmp_path.iterdir()) == []
    assert {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()} == kept


def test_cells_with_different_culprits_each_get_their_own(monkeypatch, tmp_path):
    """The search itself, with reruns faked: commit 2 moves cell a, commit 6 moves cell b
    (8 commits after the good one): each gets its own culprit, reruns shared while their
    intervals agree."""
    first_bad = {"a": 2, "b": 6}
    trials = pd.DataFrame({"trial": [0], "seed": [0], "status": ["ok"], "value": [1.0]})
    cells = [bisect.Cell(m, "d", "shape_rms_mirror", [f"method={m}", "dataset=d"], 1,
                         trials, trials.assign(value=2.0), 0, 8) for m in first_bad]
    commits = [f"{i:040x}" for i in range(9)]
    p = bisect.Plan(None, {}, None, 2, 1, commits, cells)
    tested = []

    def fake_rerun(repo, commit, todo, which, config, scratch):
        i = commits.index(commit)
        tested.append((i, sorted(c.method for c in todo)))
        return pd.DataFrame([dict(method=c.method, dataset="d", trial=0, seed=0, status="ok",
                                  shape_rms_mirror=2.0 if i >= first_bad[c.method] else 1.0)
                             for c in todo]), None, ""

    monkeypatch.setattr(bisect, "rerun", fake_rerun)
    monkeypatch.setattr(bisect, "subject", lambda repo, commit: "s")
    monkeypatch.setattr(bisect.forensics, "keep", lambda *args: None)
    monkeypatch.setattr(bisect.regression, "trial_table", lambda df: df.assign(
        metric="shape_rms_mirror", value=df["shape_rms_mirror"]))
    lines = []
    bisect.bisect(p, None, tmp_path, lines.append)
    assert {c.method: c.culprit for c in cells} == first_bad
    # tonight, the good end, then 4 shared (both cells), then each cell's own search
    assert tested[:3] == [(8, ["a", "b"]), (0, ["a", "b"]), (4, ["a", "b"])]
    assert len(tested) - 1 <= 1 + 2 * math.ceil(math.log2(8))
    assert lines[-1].startswith(f"step {len(tested) - 1}/{len(tested) - 1}: ")
