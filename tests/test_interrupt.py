"""Interrupted runs lose nothing: a real `python -m bench` killed with SIGKILL mid-run leaves
a results.csv of whole rows; `resume=true` into the same folder computes only what is
missing and ends with the table of an uninterrupted run; a killed run leaves no method
process behind. Resume continues only the same run: rows of another seed, config file,
code version or input file are refused with one line naming the difference."""
from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bench.records import COLUMNS
from helpers import bench, table
from procs import is_running

pytestmark = pytest.mark.slow

TRIALS = 120

METHODS = '''
import os, time
from methods.weak import Weak


def log_call():
    with open(os.environ["CALL_LOG"], "a") as fh:
        fh.write(f"{os.getpid()}\\n")


class Slow(Weak):
    """Weak, slowed down by SLOW_SECONDS per call, logging each call's pid to CALL_LOG."""

    def reconstruct(self, sequence):
        log_call()
        time.sleep(float(os.environ.get("SLOW_SECONDS", "0")))
        return super().reconstruct(sequence)


class Hang(Weak):
    def reconstruct(self, sequence):
        log_call()
        time.sleep(600)
'''


def start(tmp: Path, run_dir: Path, log: Path, slow: float, *extra: str) -> subprocess.Popen:
    (tmp / "mods").mkdir(exist_ok=True)
    (tmp / "mods" / "slowmethods.py").write_text(METHODS)
    path = os.pathsep.join(p for p in (str(tmp / "mods"), os.environ.get("PYTHONPATH")) if p)
    env = dict(os.environ, PYTHONPATH=path, CALL_LOG=str(log), SLOW_SECONDS=str(slow))
    cmd = [sys.executable, "-m", "bench", "method=weak", "method._target_=slowmethods.Slow",
           "dataset=approach", "dataset.frames=5", "dataset.points=8", f"trials={TRIALS}",
           "progress=false", f"hydra.run.dir={run_dir}", *extra]
    return subprocess.Popen(cmd, cwd=tmp, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def finish(proc: subprocess.Popen) -> None:
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err[-2000:]


def data_lines(path: Path) -> int:
    try:
        return max(path.read_bytes().count(b"\n") - 1, 0)
    except FileNotFoundError:
        return 0


def wait_for(predicate, seconds: float = 60.0) -> None:
    end = time.monotonic() + seconds
    while not predicate():
        assert time.monotonic() < end, "timed out waiting"
        time.sleep(0.02)


def calls(log: Path) -> list[int]:
    return [int(x) for x in log.read_text().split()] if log.exists() else []


def whole_rows(path: Path) -> list[dict]:
    """Every line of results.csv parsed: the header, then rows with all columns."""
    text = path.read_text()
    assert text.endswith("\n"), "the file ends inside a row"
    rows = list(csv.reader(text.splitlines()))
    assert tuple(rows[0]) == COLUMNS
    assert all(len(r) == len(COLUMNS) for r in rows[1:])
    return [dict(zip(COLUMNS, r)) for r in rows[1:]]


def test_killed_run_resumes_to_the_uninterrupted_table(tmp_path):
    reference = tmp_path / "reference"
    finish(start(tmp_path, reference, tmp_path / "ref.log", 0.0))

    run = tmp_path / "run"
    proc = start(tmp_path, run, tmp_path / "first.log", 0.02)
    try:
        wait_for(lambda: data_lines(run / "results.csv") >= 10 or proc.poll() is not None)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.communicate()
    rows = whole_rows(run / "results.csv")
    assert 10 <= len(rows) < TRIALS, "the run was not killed mid-way"
    assert [int(r["trial"]) for r in rows] == list(range(len(rows)))
    assert not (run / "summary.md").exists()

    finish(start(tmp_path, run, tmp_path / "resume.log", 0.0, "resume=true"))
    assert len(calls(tmp_path / "resume.log")) == TRIALS - len(rows)
    final = whole_rows(run / "results.csv")
    assert len(final) == TRIALS
    pd.testing.assert_frame_equal(table(run / "results.csv"),
                                  table(reference / "results.csv"))
    assert (run / "summary.md").exists()


def test_resume_cuts_a_partial_last_row(tmp_path):
    """A kill inside a write leaves part of a row: resume drops it and redoes that trial."""
    reference = tmp_path / "reference"
    finish(start(tmp_path, reference, tmp_path / "ref.log", 0.0, "trials=6"))
    run = tmp_path / "run"
    run.mkdir()
    lines = (reference / "results.csv").read_text().splitlines(keepends=True)
    (run / "results.csv").write_text("".join(lines[:4]) + lines[4][: len(lines[4]) // 2])
    finish(start(tmp_path, run, tmp_path / "resume.log", 0.0, "trials=6", "resume=true"))
    assert len(calls(tmp_path / "resume.log")) == 3  # trials 3, 4, 5
    assert len(whole_rows(run / "results.csv")) == 6
    pd.testing.assert_frame_equal(table(run / "results.csv"),
                                  table(reference / "results.csv"))


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="parent-death signal: Linux")
def test_killed_run_leaves_no_method_process(tmp_path):
    log = tmp_path / "calls.log"
    proc = start(tmp_path, tmp_path / "run", log, 0.0, "method._target_=slowmethods.Hang",
                 "timeout=60")
    try:
        wait_for(lambda: calls(log) or proc.poll() is not None)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.communicate()
    (child,) = calls(log)
    assert child != proc.pid  # it ran under the time limit, in a child process
    wait_for(lambda: not is_running(child), 10.0)


# --------------------------------------------------------------------------- run identity
def weak(cwd: Path, run_dir: Path, *args: str) -> subprocess.CompletedProcess:
    """`python -m bench method=weak trials=4 ARGS` into `run_dir`."""
    return bench(cwd, "method=weak", "trials=4", f"hydra.run.dir={run_dir}", *args,
                 timeout=120)


def refused(proc: subprocess.CompletedProcess, *needles: str) -> None:
    """Exit 2, one line on stderr naming what differs and how to start afresh."""
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr + proc.stdout
    for text in needles + ("resume=true", "start a fresh folder"):
        assert text in lines[0], lines[0]


@pytest.fixture
def mine(tmp_path):
    """A user's config folder with a dataset `mine` (5 frames x 8 points), on the search path."""
    (tmp_path / "conf" / "dataset").mkdir(parents=True)
    path = tmp_path / "conf" / "dataset" / "mine.yaml"
    path.write_text("_target_: datasets.synthetic.Approach\nframes: 5\npoints: 8\n")
    return path, (f"hydra.searchpath=[file://{tmp_path / 'conf'}]", "dataset=mine")


def test_resume_refuses_another_seed_or_an_edited_parameter(tmp_path, mine):
    config, args = mine
    run = tmp_path / "run"
    assert weak(tmp_path, run, *args).returncode == 0
    before = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()}

    refused(weak(tmp_path, run, *args, "trials=6", "seed=7", "resume=true"),
            "weak on mine", "seed 0 (this run: 7)")
    refused(weak(tmp_path, run, *args), "already holds rows of weak on mine")  # no resume
    config.write_text(config.read_text() + "noise: 2.0\n")  # the config file edited
    refused(weak(tmp_path, run, *args, "trials=6", "resume=true"),
            "dataset.noise unset (this run: 2.0)")
    after = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()}
    assert after == before, "a refused resume changed the run folder"

    # the same edited config in a fresh folder: fresh rows, not the old ones
    fresh = tmp_path / "fresh"
    assert weak(tmp_path, fresh, *args).returncode == 0
    old, new = table(run / "results.csv"), table(fresh / "results.csv")
    assert (old["config_digest"] != new["config_digest"]).all()
    assert (old["shape_rms"] != new["shape_rms"]).all()


def test_resume_refuses_rows_of_another_code_version(tmp_path):
    run = tmp_path / "run"
    assert weak(tmp_path, run, "dataset=approach").returncode == 0
    df = pd.read_csv(run / "results.csv", dtype=str, keep_default_na=False)
    df["commit"] = "0123abc"
    df.to_csv(run / "results.csv", index=False)
    refused(weak(tmp_path, run, "dataset=approach", "resume=true"),
            "the code version", "0123abc (this run:")


def test_resume_refuses_an_edited_sequence_file(tmp_path):
    from datasets.seqfile import save_sequence
    from datasets.synthetic import Approach

    seq = Approach(frames=5, points=8).sequence(np.random.default_rng(0))
    save_sequence(seq, tmp_path / "s.npz")
    run, args = tmp_path / "run", ("dataset=file", "dataset.path=s.npz")
    assert weak(tmp_path, run, *args).returncode == 0
    assert weak(tmp_path, run, *args, "resume=true").returncode == 0  # same file: done
    assert data_lines(run / "results.csv") == 1
    seq.tracks[0, 0] += 0.5
    save_sequence(seq, tmp_path / "s.npz")
    refused(weak(tmp_path, run, *args, "resume=true"), "the input data")


def test_resume_keeps_rows_of_its_identity_and_of_other_cells(tmp_path, mine):
    """A folder holding another cell (other labels) and part of this one: only the missing
    trials of this cell are computed."""
    _, args = mine
    run = tmp_path / "run"
    assert weak(tmp_path, run, "dataset=approach", "trials=2").returncode == 0
    assert weak(tmp_path, run, *args, "trials=2", "resume=true").returncode == 0
    assert weak(tmp_path, run, *args, "trials=5", "resume=true").returncode == 0
    rows = whole_rows(run / "results.csv")
    assert [(r["dataset"], int(r["trial"])) for r in rows] == \
        [("approach", 0), ("approach", 1)] + [("mine", k) for k in range(5)]
    reference = tmp_path / "reference"
    assert weak(tmp_path, reference, *args, "trials=5").returncode == 0
    mine_rows = table(run / "results.csv").query("dataset == 'mine'").reset_index(drop=True)
    pd.testing.assert_frame_equal(mine_rows, table(reference / "results.csv"))
