"""Interrupted runs lose nothing: a real `python -m bench` killed with SIGKILL mid-run leaves
a results.csv of whole rows; `resume=true` into the same folder computes only what is
missing and ends with the table of an uninterrupted run; a killed run leaves no method
process behind."""
from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from bench.records import COLUMNS
from procs import is_running

pytestmark = pytest.mark.slow

TRIALS = 120
TIMING = ["seconds", "ref_seconds"]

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
    env = dict(os.environ, PYTHONPATH=str(tmp / "mods"), CALL_LOG=str(log),
               SLOW_SECONDS=str(slow))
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


def table(path: Path) -> pd.DataFrame:
    df = pd.read_csv(path, dtype=str, keep_default_na=False)
    return df.drop(columns=TIMING).sort_values("trial", key=lambda s: s.astype(int)) \
        .reset_index(drop=True)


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
