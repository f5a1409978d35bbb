"""`python -m reports bisect` on a copy of the project in its own git repository: five
commits after the good one, the fourth of which stretches weak's depth by 3%. The bisection
names that commit for weak's cells (and for no other), in at most ceil(log2 5) + 1 = 4
reruns, and writes it into regression.csv, regression.md, report.html (with the forensics
of the trial that moved most) and the history store and page. Then: the errors it refuses
with, and what it leaves behind when interrupted (nothing)."""
import json
import math
import shutil
import sqlite3
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
import yaml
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
                         trials, trials.assign(value=2.0), 8) for m in first_bad]
    commits = [f"{i:040x}" for i in range(9)]
    p = bisect.Plan(None, {}, None, 2, 1, commits,
                    {c: [commits[i - 1]] for i, c in enumerate(commits) if i}, cells)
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


# A history with merged branches, from the good nightly G (trunk on the left):
#   G - M1 ---------- X1 - M2 ------ X2     X1 merges side: S1, S2 (weak stretches depth)
#    \            /          /              X2 merges depth: D1 (a depth factor module);
#     S1 - S2 ---      D1 ---               M2 makes orthographic stretch by that factor,
# 1.0 without it, so M2 and D1 are each good alone and X2 is orthographic's culprit.
ORTHO = """

try:
    from methods.ortho_depth import DEPTH
except ImportError:  # the factor comes with another branch
    DEPTH = 1.0
_reconstruct = Orthographic.reconstruct


def _stretched(self, sequence):
    rec = _reconstruct(self, sequence)
    rec.points = rec.points * np.array([1.0, 1.0, DEPTH])
    return rec


Orthographic.reconstruct = _stretched
"""


@pytest.fixture(scope="module")
def merged(tmp_path_factory):
    """The good nightly, the history above, tonight's nightly, then the bisect command."""
    tmp = tmp_path_factory.mktemp("merged")
    out = tmp / "out"
    repo, env = mini_project(tmp, MINI.format(baseline=tmp / "baseline.csv"))
    trunk = git(repo, "rev-parse", "--abbrev-ref", "HEAD")

    def nightly(*extra):
        r, folder = run_mini(env, tmp, out, *extra)
        assert r.returncode in (0, 1), r.stderr[-3000:]
        return folder

    def commit(path, text, message):
        with open(repo / path, "a") as fh:
            fh.write(text)
        git(repo, "add", path)
        git(repo, "commit", "-q", "-m", message)
        return git(repo, "rev-parse", "HEAD")

    nightly("suite.update_baseline=true")
    good = git(repo, "rev-parse", "HEAD")
    shas = {"M1": commit("reports/tables.py", "\n# tables: a comment\n", "comment tables")}
    git(repo, "checkout", "-q", "-b", "side", good)
    shas["S1"] = commit("bench/runner.py", "\n# runner: a comment\n", "comment runner")
    shas["S2"] = commit("methods/weak.py", STRETCH, "weak stretches depth by 3%")
    git(repo, "checkout", "-q", "-b", "depth", good)
    shas["D1"] = commit("methods/ortho_depth.py", "DEPTH = 1.03\n", "a depth factor module")
    git(repo, "checkout", "-q", trunk)
    git(repo, "merge", "-q", "--no-ff", "-m", "merge side", "side")
    shas["X1"] = git(repo, "rev-parse", "HEAD")
    shas["M2"] = commit("methods/orthographic.py", ORTHO, "orthographic reads a depth factor")
    git(repo, "merge", "-q", "--no-ff", "-m", "merge depth", "depth")
    shas["X2"] = git(repo, "rev-parse", "HEAD")
    folder = nightly()
    before = regression.load_verdict(folder)
    r = subprocess.run([sys.executable, "-m", "reports", "bisect", str(folder)], cwd=tmp,
                       env=env, capture_output=True, text=True, timeout=900)
    return dict(repo=repo, folder=folder, shas=shas, before=before, result=r)


def test_a_change_on_a_merged_branch_is_blamed_on_its_commit(merged):
    r, shas = merged["result"], merged["shas"]
    assert r.returncode == 0, r.stderr[-3000:]
    before = merged["before"]
    moved = before[before["verdict"].isin(bisect.MOVED) & (before["metric"] != "time_ratio")]
    assert sorted(zip(moved["method"], moved["dataset"])) == [
        ("orthographic", "approach"), ("orthographic", "lateral"),
        ("weak", "approach"), ("weak", "lateral")]
    table = regression.load_verdict(merged["folder"])
    culprits = dict(zip(zip(table["method"], table["dataset"]), table["culprit"]))
    for d in ("approach", "lateral"):
        # the side branch's commit, not the merge that brought it to the trunk (X1)
        assert culprits[("weak", d)] == f"{shas['S2']} weak stretches depth by 3%"
        assert culprits[("orthographic", d)] == f"{shas['X2']} merge depth"
        assert f"culprit of weak on {d}: {shas['S2'][:10]} weak stretches depth by 3%\n" \
            in r.stdout
        assert (f"culprit of orthographic on {d}: {shas['X2'][:10]} merge depth (a merge: its "
                f"parents {shas['M2'][:10]} and {shas['D1'][:10]} are each good alone; "
                "the change is in their combination)\n") in r.stdout
    # the header counts every commit between the runs, the merged branches' included
    assert "7 commits after the good one" in r.stdout
    md = (merged["folder"] / "regression.md").read_text().split("## Culprit")[1]
    assert "merged branches included" in md and md.count("(a merge: its parents") == 2
    assert len(git(merged["repo"], "worktree", "list").splitlines()) == 1


def test_the_search_follows_merged_branches(monkeypatch, tmp_path):
    """The search alone (reruns faked) on the history above: the commits it reruns, and
    that a merge's parents were each judged good before the merge is named."""
    order = ["G", "M1", "S1", "S2", "X1", "M2", "D1", "X2"]  # parents before children
    parents = {"M1": ["G"], "S1": ["G"], "S2": ["S1"], "X1": ["M1", "S2"], "M2": ["X1"],
               "D1": ["G"], "X2": ["M2", "D1"]}
    # a commit is bad for a cell when it has the culprit among itself and its ancestors
    def has(commit, culprit):
        return commit == culprit or any(has(x, culprit) for x in parents.get(commit, []))

    culprit = {"weak": "S2", "orthographic": "X2"}
    trials = pd.DataFrame({"trial": [0], "seed": [0], "status": ["ok"], "value": [1.0]})
    cells = [bisect.Cell(m, "d", "shape_rms_mirror", [f"method={m}", "dataset=d"], 1,
                         trials, trials.assign(value=2.0), 7) for m in culprit]
    p = bisect.Plan(None, {}, None, 2, 1, order, parents, cells)
    judged = {m: {} for m in culprit}

    def fake_rerun(repo, commit, todo, which, config, scratch):
        rows = []
        for c in todo:
            bad = has(commit, culprit[c.method])
            judged[c.method][commit] = not bad
            rows.append(dict(method=c.method, dataset="d", trial=0, seed=0, status="ok",
                             shape_rms_mirror=2.0 if bad else 1.0))
        return pd.DataFrame(rows), None, ""

    monkeypatch.setattr(bisect, "rerun", fake_rerun)
    monkeypatch.setattr(bisect, "subject", lambda repo, commit: commit)
    monkeypatch.setattr(bisect.forensics, "keep", lambda *args: None)
    monkeypatch.setattr(bisect.regression, "trial_table", lambda df: df.assign(
        metric="shape_rms_mirror", value=df["shape_rms_mirror"]))
    lines = []
    bisect.bisect(p, None, tmp_path, lines.append)
    assert {c.method: order[c.culprit] for c in cells} == culprit
    # weak: S1 (its only parent) good; orthographic: both parents of X2 good
    assert judged["weak"]["S1"] is True
    assert judged["orthographic"]["M2"] is True and judged["orthographic"]["D1"] is True
    assert [bisect.merge_note(p, c) != "" for c in cells] == [False, True]
    # 7 suspects: 3 reruns for a line of 7; the branches cost at most one more per cell
    # The reruns, derived by hand: of the 7 suspects, X1 has 4 among its ancestors (itself
    # included), nearest to half; it is bad for weak (suspects M1 S1 S2 X1, where S2 halves)
    # and good for orthographic (M2 D1 X2: M2 first of the two that split one off); weak's
    # S1 S2 then orthographic's D1 X2 are split by S1 and D1.
    assert [ln.split(": ")[1].split()[0] for ln in lines[2:]] == [
        "G", "X1", "S2", "M2", "S1", "D1"]
    assert lines[3] == "step 2/4: X1 X1: good for orthographic on d; bad for weak on d"


def _copy(run, tmp_path, name):
    """A copy of tonight's run folder, and a copy of the history store that has it."""
    folder = tmp_path / name
    shutil.copytree(run["folder"], folder)
    store = tmp_path / f"{name}.sqlite"
    store.write_bytes((run["out"] / "history.sqlite").read_bytes())
    conn = sqlite3.connect(store)
    conn.execute("UPDATE runs SET folder = ? WHERE id = 2", (str(folder),))
    conn.commit()
    conn.close()
    return folder, store


def _sql(store, sql, *args):
    conn = sqlite3.connect(store)
    conn.execute(sql, args)
    conn.commit()
    conn.close()
    return store


def _edit_config(folder, edit):
    path = folder / "config.yaml"
    config = yaml.safe_load(path.read_text())
    path.write_text(yaml.safe_dump(edit(config)))


def test_refused_before_any_rerun(run, tmp_path):
    """Each refusal of plan(): every one would otherwise bisect something it cannot."""
    repo = run["repo"]
    folder, store = _copy(run, tmp_path, "nothing")  # nothing moved
    verdict = pd.read_csv(folder / "regression.csv", dtype=str, keep_default_na=False)
    verdict.assign(verdict="unchanged").to_csv(folder / "regression.csv", index=False)
    with pytest.raises(InputError, match="no accuracy cell regressed, improved or changed"):
        bisect.plan(folder, store, repo)

    folder, store = _copy(run, tmp_path, "noconfig")
    (folder / "config.yaml").unlink()
    with pytest.raises(InputError, match="no config.yaml; give the run folder of a nightly"):
        bisect.plan(folder, store, repo)

    folder, store = _copy(run, tmp_path, "single")  # the config of one cell, no suite
    _edit_config(folder, lambda c: {k: v for k, v in c.items() if k != "suite"})
    with pytest.raises(InputError, match="not the config of a suite's run"):
        bisect.plan(folder, store, repo)

    folder, store = _copy(run, tmp_path, "nohistory")
    _edit_config(folder, lambda c: {**c, "history": None})
    with pytest.raises(InputError, match="its run recorded no history store; give --history"):
        bisect.plan(folder, None, repo)

    folder, store = _copy(run, tmp_path, "orphan")  # a good commit off tonight's history
    orphan = git(repo, "commit-tree", "HEAD^{tree}", "-m", "unrelated")
    _sql(store, "UPDATE runs SET commit_id = ? WHERE id = 1", orphan)
    with pytest.raises(InputError, match=f"the good run's commit {orphan[:10]} is not an "
                                         "ancestor of tonight's"):
        bisect.plan(folder, store, repo)

    folder, store = _copy(run, tmp_path, "same")
    tonight = git(repo, "rev-parse", "HEAD")
    _sql(store, "UPDATE runs SET commit_id = ? WHERE id = 1", tonight)
    with pytest.raises(InputError, match=f"the good run and tonight's are both commit "
                                         f"{tonight[:10]}"):
        bisect.plan(folder, store, repo)

    folder, store = _copy(run, tmp_path, "nocell")  # the suite no longer has weak's cells
    _edit_config(folder, lambda c: {**c, "suite": {**c["suite"], "blocks": [
        {**c["suite"]["blocks"][0], "methods": ["orthographic"]}]}})
    with pytest.raises(InputError, match="weak on approach: not a cell of the run's suite"):
        bisect.plan(folder, store, repo)

    folder, store = _copy(run, tmp_path, "trials")  # tonight lacks one trial of a cell
    _sql(store, "DELETE FROM trials WHERE run = 2 AND method = 'weak' AND "
                "dataset = 'approach' AND trial = 0")
    with pytest.raises(InputError, match="weak on approach: its trials differ from the "
                                         "baseline's"):
        bisect.plan(folder, store, repo)


@pytest.mark.parametrize("side", ["tonight", "good"])
def test_refused_when_an_end_does_not_give_its_values(run, tmp_path, monkeypatch, side):
    """Tonight's commit must give tonight's values again, the good one the good run's; the
    reruns are faked as not doing so (the search would otherwise name a commit)."""
    p = bisect.plan(run["folder"], run["out"] / "history.sqlite", run["repo"])
    monkeypatch.setattr(bisect, "rerun", lambda *args: (None, tmp_path, "the rerun's error"))
    monkeypatch.setattr(bisect, "_judge", lambda results, cell, trials, which="good":
                        which == "tonight" and side == "good")
    monkeypatch.setattr(bisect.forensics, "keep", lambda *args: None)
    want = (f"tonight's commit {p.commits[-1][:10]} does not give tonight's values again "
            "\\(the rerun's error\\)" if side == "tonight" else
            f"the good run's commit {p.commits[0][:10]} no longer gives its recorded values "
            "for weak on approach \\(the rerun's error\\)")
    with pytest.raises(InputError, match=want):
        bisect.bisect(p, run["repo"], tmp_path, echo=lambda line: None)


def test_the_command_line_options(run, tmp_path):
    """--history and --repo are used: each names what only it could have pointed at (the
    run's own store and this checkout would go on to a bisection)."""
    folder, store = _copy(run, tmp_path, "options")
    _sql(store, "UPDATE trials SET value = value * 2 WHERE run = 1")

    def cli(*args):
        r = subprocess.run([sys.executable, "-m", "reports", "bisect", str(folder), *args],
                           env=run["env"], capture_output=True, text=True, timeout=120)
        return r.returncode, r.stderr.strip()

    assert cli("--history", str(store)) == (2, (
        f"error: {folder}: no earlier run of suite 'mini' on this machine in {store} has the "
        "baseline's values for weak on approach, weak on lateral; nothing to bisect from"))
    _sql(store, "UPDATE trials SET value = value / 2 WHERE run = 1")
    assert cli("--history", str(store), "--repo", str(tmp_path)) == (2, (
        f"error: {tmp_path}: not a git checkout; bisect needs the harness's git repository "
        "(give --repo DIR)"))
