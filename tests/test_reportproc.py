"""The report process of a single run (bench.reportproc): when it is started, that it builds
the run's report, and that it never outlives the run."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bench import reportproc
from helpers import bench


@pytest.mark.parametrize("argv, wanted", [
    (["method=weak", "dataset=approach", "trials=3"], True),
    ([], True),
    (["-m", "method=weak,para"], False),
    (["--multirun", "method=weak,para"], False),
    (["suite=nightly"], False),
    (["+suite=nightly"], False),
    (["hydra.mode=MULTIRUN"], False),
    (["--cfg", "job"], False),
    (["--help"], False),
])
def test_only_a_single_run_wants_the_report_process(argv, wanted):
    assert reportproc.wants_report(argv) is wanted


def report_processes(parent: int) -> list[int]:
    """Pids of report processes started by `parent` (their command line names it)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                argv = (entry / "cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            if b"bench.reportproc" in argv and str(parent).encode() in argv:
                found.append(int(entry.name))
    return found


@pytest.fixture
def run_folder(tmp_path):
    """A finished run of 3 trials, its report removed."""
    r = bench(tmp_path, "method=weak", "dataset=approach", "trials=3")
    assert r.returncode == 0, r.stderr
    (run,) = (tmp_path / "out" / "runs").iterdir()
    for name in ("report.html", "summary.md", "summary.csv", "summary.tex"):
        (run / name).unlink()
    return run


@pytest.mark.slow
def test_the_report_process_builds_the_report(run_folder):
    reportproc.start(["method=weak"])
    assert reportproc.build(run_folder)
    for name in ("report.html", "summary.md", "summary.csv", "summary.tex",
                 "plots/dist-approach.png"):
        assert (run_folder / name).is_file(), name
    assert "| weak" in (run_folder / "summary.md").read_text()
    assert not reportproc.build(run_folder)  # used once: a second call builds nothing


@pytest.mark.slow
def test_a_failed_report_process_says_so(tmp_path):
    reportproc.start(["method=weak"])
    assert not reportproc.build(tmp_path)  # no results.csv there: the caller builds itself
    assert not list(tmp_path.iterdir())
    assert report_processes(os.getpid()) == []


@pytest.mark.slow
def test_the_command_line_report_matches_one_built_in_process(tmp_path):
    import shutil

    from reports.pages.report import build

    r = bench(tmp_path, "method=weak", "dataset=approach", "trials=3",
              f"hydra.run.dir={tmp_path / 'cli'}")
    assert r.returncode == 0, r.stderr
    assert "| weak" in r.stdout and f"results: {tmp_path / 'cli'}" in r.stdout
    (tmp_path / "here").mkdir()
    shutil.copy(tmp_path / "cli" / "results.csv", tmp_path / "here")
    build(tmp_path / "here")  # the same table, built in this process
    for name in ("summary.md", "summary.csv", "summary.tex", "plots/dist-approach.png"):
        assert (tmp_path / "cli" / name).read_bytes() == (tmp_path / "here" / name).read_bytes()
    assert (tmp_path / "cli" / "summary.md").read_text() in r.stdout


@pytest.mark.slow
def test_bad_input_leaves_no_report_process(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "bench", "method=nosuch", "progress=false",
                             f"out_root={tmp_path / 'out'}"], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2 and "unknown method 'nosuch'" in err
    assert report_processes(proc.pid) == []


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="parent-death signal: Linux")
def test_a_killed_run_takes_its_report_process_along(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "bench", "method=weak", "trials=100000",
                             "progress=false", f"hydra.run.dir={tmp_path / 'run'}"],
                            cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        end = time.monotonic() + 60
        while not (tmp_path / "run" / "results.csv").exists():
            assert time.monotonic() < end and proc.poll() is None, "the run did not start"
            time.sleep(0.05)
        assert report_processes(proc.pid), "no report process was started"
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    end = time.monotonic() + 10
    while report_processes(proc.pid):
        assert time.monotonic() < end, "the report process outlived the run"
        time.sleep(0.05)


@pytest.mark.slow
def test_the_report_process_passes_its_warnings_on(run_folder, capsys):
    import pandas as pd

    # rows of one label made with two configs: loading them warns that they are shown apart
    table = pd.read_csv(run_folder / "results.csv", dtype=str, keep_default_na=False)
    table.loc[0, "config_digest"] = "ffff0000eeee9999"
    table.to_csv(run_folder / "results.csv", index=False)
    reportproc.start(["method=weak"])
    assert reportproc.build(run_folder)
    assert "holds rows made with 2 different configs" in capsys.readouterr().err
    assert "weak (config ffff0000)" in (run_folder / "summary.md").read_text()
