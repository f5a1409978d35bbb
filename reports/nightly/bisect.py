"""The commit that moved a nightly's numbers: `python -m reports bisect RUN_FOLDER`.

The cells of the run's regression.csv whose accuracy moved (regressed, improved or changed)
are looked up in the history store: the run itself (by its folder), and the last run
before it of the same suite and machine in which those cells' trials equal the baseline's
(the good run). Every commit between the good run's and tonight's is a suspect, those of
merged branches included (`git rev-list GOOD..TONIGHT`, as git's own bisection); they are
rerun in temporary `git worktree`s (removed again whatever happens, Ctrl-C included). Trials
are seeded, so a commit is judged exactly by rerunning only the trials that moved: good when
each gives the good run's value again (to rounding, same status), bad otherwise.

Reruns: one of tonight's commit, of the worst trial of each cell only, for the forensics
(reports.nightly.forensics; it must give tonight's value again), one of the good commit
(does it still give its recorded values?), then a search of the suspects as git bisect does
it: a good commit clears itself and its ancestors, a bad one leaves only its own ancestors
suspect; each rerun is the commit that splits the suspects most evenly, ceil(log2 N) reruns
for N commits in a line, and serves every cell whose suspects it splits. The culprit is the
one suspect left: a bad commit whose parents are good. When it is a merge, each parent is
good alone and the culprit is the two sides together.

Written: the culprit (first bad commit and its subject) into a `culprit` column of
regression.csv, a section of regression.md, the history store (table `culprits`) and its
page, and report.html (rebuilt, with the forensics).
"""
from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from bench.types import InputError
from reports.nightly import forensics, history, regression
from reports.results import load_results

#: The verdicts of the accuracy rows that are bisected.
MOVED = ("regressed", "improved", "changed")
#: Top-level keys of the run's config that change numbers, passed on to every rerun (as
#: `++key=value`, like every key set, so that a commit that predates a key still runs).
RUN_KEYS = ("seed", "missing", "ml_bound", "timeout", "data_root", "max_file_bytes")
CULPRITS = ("CREATE TABLE IF NOT EXISTS culprits (run INTEGER, method TEXT, dataset TEXT, "
            "metric TEXT, commit_id TEXT, subject TEXT)")
RERUN_SUITE = "_bisect_rerun"
SECTION = "## Culprit"


@dataclass
class Cell:
    """One moved cell: its labels, its suite overrides, and its trials in the good run and
    tonight (columns trial, seed, status, value; the moved ones only)."""

    method: str
    dataset: str
    metric: str
    overrides: list[str]
    trials: int
    good: pd.DataFrame
    tonight: pd.DataFrame
    bad: int = 0  # index of the commit known bad whose ancestors are the suspects
    passed: set[int] = field(default_factory=set)  # indices of the commits rerun good
    culprit: int | None = None

    @property
    def name(self) -> str:
        return f"{self.method} on {self.dataset}"

    @property
    def moved(self) -> list[int]:
        return [int(k) for k in self.good["trial"]]

    @property
    def worst(self) -> int:
        """The trial that moved most (a change of status counts as infinitely far)."""
        return self.moved[int(np.argmax(history.movement(self.good, self.tonight)))]


@dataclass
class Plan:
    """What is bisected: the run folder, its config, the store, the two runs, and the
    commits: the good run's first, then every commit after it up to tonight's (last), each
    after its parents, with `parents` {commit: its parents}."""

    folder: Path
    config: dict
    store: Path
    run: int
    good_run: int
    commits: list[str]
    parents: dict[str, list[str]]
    cells: list[Cell] = field(default_factory=list)

    def ancestry(self) -> list[set[int]]:
        """Per commit index: the indices of itself and its ancestors after the good one."""
        index = {c: i for i, c in enumerate(self.commits)}
        above: list[set[int]] = []
        for i, c in enumerate(self.commits):
            above.append({i} if i else set())
            for parent in self.parents.get(c, []):
                if index.get(parent, 0):
                    above[i] |= above[index[parent]]
        return above

    def merge(self, i: int) -> list[str]:
        """The parents of commit `i` when it is a merge, else []."""
        found = self.parents.get(self.commits[i], [])
        return found if len(found) > 1 else []


def git(repo: Path, *args: str) -> str:
    out = subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True)
    if out.returncode:
        raise InputError(f"git {' '.join(args)}: {' '.join(out.stderr.split()) or 'failed'}")
    return out.stdout.strip()


def source_repo(repo: Path | None = None) -> Path:
    """The git checkout of the harness (default: the one this module is imported from)."""
    where = repo or Path(__file__).resolve().parents[1]
    out = subprocess.run(["git", "-C", str(where), "rev-parse", "--show-toplevel"],
                         capture_output=True, text=True)
    if out.returncode:
        raise InputError(f"{where}: not a git checkout; bisect needs the harness's git "
                         "repository (give --repo DIR)")
    return Path(out.stdout.strip())


def subject(repo: Path, commit: str) -> str:
    return git(repo, "log", "-1", "--format=%s", commit)


def run_config(folder: Path) -> dict:
    """The resolved config of a suite's run folder (a sharded one: its first job's)."""
    found = [folder / "config.yaml"] if (folder / "config.yaml").is_file() else \
        sorted(folder.glob("*/config.yaml"))
    if not found:
        raise InputError(f"{folder}: no config.yaml; give the run folder of a nightly "
                         "(python -m bench suite=NAME)")
    config = yaml.safe_load(found[0].read_text(encoding="utf-8"))
    if not isinstance(config, dict) or not config.get("suite"):
        raise InputError(f"{found[0]}: not the config of a suite's run; bisect takes the run "
                         "folder of a nightly")
    return config


def _rows(table: pd.DataFrame, method: str, dataset: str) -> pd.DataFrame:
    rows = table[(table["method"] == method) & (table["dataset"] == dataset)]
    return rows.sort_values("trial")[["trial", "seed", "status", "value"]].reset_index(drop=True)


def _same(a: pd.DataFrame, b: pd.DataFrame) -> bool:
    """Whether two runs of one cell have the same trials with the same results."""
    keys = ["trial", "seed"]
    return (len(a) == len(b) and np.array_equal(a[keys].to_numpy(np.float64),
                                                b[keys].to_numpy(np.float64))
            and not history.movement(a, b).any())


def plan(folder: Path, store: Path | None = None, repo: Path | None = None) -> Plan:
    """Everything a bisection of run folder `folder` needs, or InputError saying what is
    missing (no moved cell, no history, no good run, not a git checkout, a dirty run)."""
    from bench.kernel import cell_labels, suite_cells
    from reports.nightly.regression import baseline_path
    from omegaconf import OmegaConf

    folder = Path(folder)
    verdict = regression.load_verdict(folder)
    if verdict is None:
        raise InputError(f"{folder}: no regression.csv; bisect takes the run folder of a "
                         "checked nightly")
    moved = verdict[verdict["verdict"].isin(MOVED) & (verdict["metric"] != regression.TIME_RATIO)]
    if moved.empty:
        raise InputError(f"{folder}: no accuracy cell regressed, improved or changed; nothing "
                         "to bisect (speed is not bisected: timings do not repeat exactly)")
    config = run_config(folder)
    suite = config["suite"]
    store = store or config.get("history")
    if not store:
        raise InputError(f"{folder}: its run recorded no history store; give --history FILE")
    store = Path(store)
    if not store.is_file():
        raise InputError(f"{store}: no history store there; the nightly records its runs in "
                         "it (give --history FILE)")
    hist = history.load(store)
    runs = hist.runs
    mine = runs[[Path(f or "").resolve() == folder.resolve() for f in runs["folder"]]]
    if mine.empty:
        raise InputError(f"{folder}: not in the history store {store}; record it with "
                         f"python -m reports history --history {store} --add {folder}")
    tonight = mine.iloc[-1]
    commit = str(tonight["commit_id"] or "")
    if not re.fullmatch(r"[0-9a-f]{40}", commit):
        raise InputError(f"{folder}: its results were made on commit {commit or '?'!r}, not "
                         "one clean commit (a dirty tree?); commit the change and rerun the "
                         "nightly to bisect it")
    base = regression.read_baseline(baseline_path(suite["baseline"])).table
    base = base[base["metric"] != regression.TIME_RATIO]
    earlier = runs[(runs["id"] < tonight["id"]) & (runs["suite"] == tonight["suite"])
                   & (runs["machine"] == tonight["machine"])
                   & runs["commit_id"].fillna("").str.fullmatch(r"[0-9a-f]{40}")]
    keys = [(r.method, r.dataset, r.metric) for r in moved.itertuples()]
    good = None
    for run in earlier["id"][::-1]:
        trials = hist.trials[hist.trials["run"] == run]
        if all(_same(_rows(trials, m, d), _rows(base, m, d)) for m, d, _ in keys):
            good = runs[runs["id"] == run].iloc[0]
            break
    if good is None:
        raise InputError(f"{folder}: no earlier run of suite {tonight['suite']!r} on this "
                         f"machine in {store} has the baseline's values for "
                         f"{', '.join(f'{m} on {d}' for m, d, _ in keys)}; nothing to bisect from")
    repo = source_repo(repo)
    for c in (good["commit_id"], commit):
        git(repo, "cat-file", "-e", f"{c}^{{commit}}")
    if subprocess.run(["git", "-C", str(repo), "merge-base", "--is-ancestor",
                       good["commit_id"], commit]).returncode:
        raise InputError(f"the good run's commit {good['commit_id'][:10]} is not an ancestor "
                         f"of tonight's {commit[:10]}; cannot bisect between them")
    # every commit in between, merged branches included, each after its parents
    listed = [line.split() for line in git(repo, "rev-list", "--parents", "--topo-order",
                                           "--reverse", f"{good['commit_id']}..{commit}")
              .splitlines()]
    commits = [good["commit_id"]] + [c for c, *_ in listed]
    if len(commits) < 2:
        raise InputError(f"the good run and tonight's are both commit {commit[:10]}: the "
                         "change is not in the code (package versions? data?)")
    labels = {}
    for overrides, n, _ in suite_cells(OmegaConf.create(suite)):
        labels[cell_labels(overrides)] = (overrides, n)
    out = Plan(folder, config, store, int(tonight["id"]), int(good["id"]), commits,
               {c: parents for c, *parents in listed})
    now = hist.trials[hist.trials["run"] == tonight["id"]]
    for m, d, metric in keys:
        if (m, d) not in labels:
            raise InputError(f"{m} on {d}: not a cell of the run's suite; cannot rerun it")
        a, b = _rows(base, m, d), _rows(now, m, d)
        if not np.array_equal(a["trial"].to_numpy(np.float64), b["trial"].to_numpy(np.float64)):
            raise InputError(f"{m} on {d}: its trials differ from the baseline's; cannot "
                             "pair them")
        step = history.movement(a, b) > 0
        out.cells.append(Cell(m, d, metric, *labels[(m, d)], a[step].reset_index(drop=True),
                              b[step].reset_index(drop=True), len(commits) - 1))
    return out


def _value(v) -> str:
    """One Hydra override value."""
    if v is None:
        return "null"
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, (int, float)) or re.fullmatch(r"[A-Za-z0-9_./:-]+", str(v)):
        return str(v)
    return "'" + str(v).replace("\\", "\\\\").replace("'", "\\'") + "'"


def rerun(repo: Path, commit: str, cells: list[Cell], trials: dict, config: dict,
          scratch: Path) -> tuple[pd.DataFrame | None, Path, str]:
    """Run `trials` ({cell name: trial indices}) of `cells` at `commit` in a temporary
    worktree below `scratch` (removed before returning). Returns (the results table or
    None, the run folder, the last line of stderr)."""
    tree, out = scratch / f"tree-{commit[:12]}", scratch / f"run-{commit[:12]}"
    git(repo, "worktree", "add", "--detach", "--quiet", str(tree), commit)
    try:
        blocks = [{"methods": [c.overrides[0].split("=", 1)[1]],
                   "datasets": [c.overrides[1].split("=", 1)[1]], "trials": c.trials,
                   "overrides": c.overrides[2:] + [
                       f"++only_trials=[{','.join(map(str, trials[c.name]))}]"]}
                  for c in cells]
        suite = tree / "bench" / "conf" / "suite" / f"{RERUN_SUITE}.yaml"
        suite.write_text(yaml.safe_dump({"name": RERUN_SUITE, "trials": 1, "blocks": blocks}))
        run = dict(config)
        if run.get("data_root"):  # the reruns start in the worktree
            run["data_root"] = str(Path(run["data_root"]).resolve())
        args = [f"++{k}={_value(run[k])}" for k in RUN_KEYS if k in run]
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            [str(tree), *filter(None, [os.environ.get("PYTHONPATH")])]))
        done = subprocess.run([sys.executable, "-m", "bench", f"suite={RERUN_SUITE}", *args,
                               "++save=true", "++progress=false", f"++out_root={scratch}",
                               f"hydra.run.dir={out}"],
                              cwd=tree, env=env, capture_output=True, text=True)
    finally:  # never raises: an error or Ctrl-C on its way out stays the one reported
        subprocess.run(["git", "-C", str(repo), "worktree", "remove", "--force", str(tree)],
                       capture_output=True)
    lines = done.stderr.strip().splitlines()
    results = out / "results.csv"
    return (load_results(results) if results.is_file() else None), out, \
        (lines[-1] if lines else f"exit status {done.returncode}")


def _judge(results: pd.DataFrame | None, cell: Cell, trials: list[int],
           side: str = "good") -> bool:
    """Whether a rerun gave the cell's `trials` as in the good run (side "good") or tonight;
    a cell that did not run gives neither."""
    if results is None:
        return False
    rows = _rows(regression.trial_table(results), cell.method, cell.dataset)
    want = getattr(cell, side)
    return _same(rows[rows["trial"].isin(trials)].reset_index(drop=True),
                 want[want["trial"].isin(trials)].reset_index(drop=True))


def suspects(cell: Cell, above: list[set[int]]) -> set[int]:
    """The commits that may still be the cell's first bad one: its known bad commit and
    the ancestors of it that no good commit has (Plan.ancestry gives `above`)."""
    return above[cell.bad].difference(*(above[i] for i in cell.passed))


def next_commit(cells: list[Cell], above: list[set[int]]) -> tuple[int | None, list[Cell]]:
    """The commit to rerun next and the cells it serves: of the cell with the most
    suspects, the suspect whose ancestors make the share of them nearest to half (the
    first such in the order of the commits); every cell whose suspects it splits."""
    sets = {c.name: suspects(c, above) for c in cells}
    widest = max(cells, key=lambda c: len(sets[c.name]))
    left = sets[widest.name]
    if len(left) < 2:
        return None, []
    index = max(sorted(left), key=lambda i: min(len(above[i] & left),
                                                 len(left) - len(above[i] & left)))
    return index, [c for c in cells if 0 < len(above[index] & sets[c.name]) < len(sets[c.name])]


def _planned(cells: list[Cell], above: list[set[int]], done: int, checked: bool) -> int:
    """Reruns done plus those still needed (the good end, then the search; the search's
    count exact for commits in a line, a merge's branches can ask for more)."""
    left = max((math.ceil(math.log2(n)) for n in (len(suspects(c, above)) for c in cells)
                if n > 1), default=0)
    return done + left + (0 if checked else 1)


def bisect(p: Plan, repo: Path, scratch: Path, echo=print) -> list[Cell]:
    """Find each cell's first bad commit (worktrees and reruns below `scratch`, the
    forensics in scratch/forensics); one line per rerun through `echo`."""
    commits, cells = p.commits, p.cells
    above = p.ancestry()
    n = len(commits) - 1
    echo(f"bisect: {len(cells)} cells moved between run {p.good_run} (commit "
         f"{commits[0][:7]}, good) and run {p.run} ({commits[-1][:7]}): {n} commits after "
         f"the good one, {_planned(cells, above, 0, False)} reruns")
    kept = scratch / "forensics"
    worst = {c.name: [c.worst] for c in cells}
    results, folder, err = rerun(repo, commits[-1], cells, worst, p.config, scratch)
    if not all(_judge(results, c, worst[c.name], "tonight") for c in cells):
        raise InputError(f"tonight's commit {commits[-1][:10]} does not give tonight's values "
                         f"again ({err}): the change is not in the code (package versions? "
                         "data?)")
    forensics.keep(kept, folder, cells, "tonight", commits[-1])
    echo(f"tonight: {commits[-1][:7]} {subject(repo, commits[-1])}: its values again (the "
         "worst trials, for the forensics)")
    step, index, todo = 0, 0, cells
    while todo:
        step += 1
        results, folder, err = rerun(repo, commits[index], todo,
                                     {c.name: c.moved for c in todo}, p.config, scratch)
        good = {c.name: _judge(results, c, c.moved) for c in todo}
        for c in todo:
            if index == 0 and not good[c.name]:
                raise InputError(f"the good run's commit {commits[0][:10]} no longer gives its "
                                 f"recorded values for {c.name} ({err}): other package "
                                 "versions or data? cannot bisect")
            if good[c.name]:
                c.passed.add(index)
            else:
                c.bad = index
        if index == 0:
            forensics.keep(kept, folder, cells, "good", commits[0])
        word = ("good" if all(good.values()) else "bad" if not any(good.values()) else
                "good for " + ", ".join(k for k, v in good.items() if v) + "; bad for "
                + ", ".join(k for k, v in good.items() if not v))
        echo(f"step {step}/{_planned(cells, above, step, True)}: {commits[index][:7]} "
             f"{subject(repo, commits[index])}: {word}"
             + ("" if results is not None else f" (did not run: {err})"))
        index, todo = next_commit(cells, above)
    for c in cells:
        c.culprit = c.bad
    return cells


def merge_note(p: Plan, c: Cell) -> str:
    """What a culprit that is a merge means ("" for any other commit)."""
    parents = p.merge(c.culprit)
    return (f" (a merge: its parents {' and '.join(x[:10] for x in parents)} are each good "
            "alone; the change is in their combination)") if parents else ""


def write(p: Plan, repo: Path, kept: Path) -> dict[str, str]:
    """The culprits into regression.csv, regression.md, the history store and its page,
    the forensics (folder `kept`) beside them, and report.html. Returns {cell name:
    "commit subject"}."""
    from reports.nightly.regression import baseline_path
    from reports.pages.report import build

    named = {(c.method, c.dataset): p.commits[c.culprit] for c in p.cells}
    subjects = {c: subject(repo, c) for c in set(named.values())}
    verdict = regression.load_verdict(p.folder)
    verdict["culprit"] = [f"{named[k]} {subjects[named[k]]}" if k in named else ""
                          for k in zip(verdict["method"], verdict["dataset"])]
    path = p.folder / "regression.csv"
    verdict.to_csv(path.with_suffix(".tmp"), index=False)
    path.with_suffix(".tmp").replace(path)
    md = p.folder / "regression.md"
    text = md.read_text(encoding="utf-8").split(f"\n{SECTION}\n")[0].rstrip() + "\n"
    rows = pd.DataFrame([dict(method=c.method, dataset=c.dataset, metric=c.metric,
                              commit=p.commits[c.culprit][:10],
                              subject=subjects[p.commits[c.culprit]] + merge_note(p, c))
                         for c in p.cells])
    md.write_text(text + f"\n{SECTION}\n\nFirst bad commit per moved cell, bisected over the "
                  f"{len(p.commits) - 1} commits after {p.commits[0][:10]}, merged branches "
                  f"included (run "
                  f"{p.good_run}, the last with the baseline's values):\n\n"
                  + rows.to_markdown(index=False) + "\n", encoding="utf-8")
    conn = history.connect(p.store)
    try:
        conn.execute(CULPRITS)
        conn.execute("BEGIN IMMEDIATE")
        conn.execute("DELETE FROM culprits WHERE run = ?", (p.run,))
        conn.executemany("INSERT INTO culprits VALUES (?, ?, ?, ?, ?, ?)",
                         [(p.run, c.method, c.dataset, c.metric, p.commits[c.culprit],
                           subjects[p.commits[c.culprit]]) for c in p.cells])
        conn.execute("COMMIT")
    finally:
        conn.close()
    shutil.rmtree(p.folder / forensics.FOLDER, ignore_errors=True)
    shutil.copytree(kept, p.folder / forensics.FOLDER)
    base = regression.read_baseline(baseline_path(p.config["suite"]["baseline"]))
    page = history.write_page(p.store, baseline=base)
    build(p.folder, history=os.path.relpath(page.resolve(), p.folder.resolve()))
    return {c.name: f"{p.commits[c.culprit][:10]} {subjects[p.commits[c.culprit]]}"
                    + merge_note(p, c) for c in p.cells}


def bisect_folder(folder: str | Path, store: str | Path | None = None,
                  repo: Path | None = None, echo=print) -> dict[str, str]:
    """Plan, bisect and write the culprits of run folder `folder`; one line per culprit."""
    p = plan(Path(folder), None if store is None else Path(store), repo)
    repo = source_repo(repo)
    scratch = Path(tempfile.mkdtemp(prefix="bisect-"))
    try:  # the worktrees and reruns go, whatever happens (Ctrl-C too)
        bisect(p, repo, scratch, echo)
        named = write(p, repo, scratch / forensics.FOLDER)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
        subprocess.run(["git", "-C", str(repo), "worktree", "prune"], capture_output=True)
    for name, culprit in named.items():
        echo(f"culprit of {name}: {culprit}")
    return named
