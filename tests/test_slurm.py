"""Sweeps on a real Slurm cluster through hydra-submitit-launcher (`ci/slurm-cluster.sh
start` runs a single-node one with accounting): the sharded nightly gives the basic
launcher's results, the small map sharded gives the unsharded map.csv; a cancelled job and a
missing shard give the incomplete status (3), and a resume completes the table (on a small suite: a cancelled job's sweep waits for the others). Skipped where no cluster answers, except under CI=true."""
import os
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from omegaconf import OmegaConf

from bench.kernel import suite_cells
from bench.shards import CLAIMS, data_groups, group_digest
from conftest import SMALL_MAP
from helpers import bench, table
from needs import need, slurm_missing
from test_sweeps import combined, resume_words, sharded_suite

pytestmark = pytest.mark.slow
# The README's sharded nightly with few trials per cell (COLMAP's cells keep their 10).
NIGHTLY = ["suite=nightly", "suite.trials=2"]
SLURM = ["hydra/launcher=submitit_slurm", "hydra.launcher.timeout_min=10"]


def run(*cmd):
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60)


@pytest.fixture(scope="module")
def slurm():
    need(slurm_missing())


@pytest.fixture(scope="module")
def reference(slurm, data_root, tmp_path_factory):
    """The sharded nightly's combined table from the basic launcher (its recorded cells read
    the data root)."""
    cwd = tmp_path_factory.mktemp("basic")
    r = bench(cwd, "-m", *NIGHTLY, "suite.shards=4", "suite.shard=range(4)")
    assert r.returncode == 0, r.stderr[-3000:]
    return combined(cwd)


def test_the_sharded_nightly_on_slurm_gives_the_basic_launchers_results(reference, tmp_path):
    r = bench(tmp_path, "-m", *NIGHTLY, "suite.shards=4", "suite.shard=range(4)", *SLURM)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "Regression check: passed" in r.stdout
    (sweep,) = (tmp_path / "out" / "sweeps").iterdir()
    for name in ("results.csv", "report.html", "regression.md"):
        assert (sweep / name).is_file(), name
    assert len(list(sweep.glob(".submitit/*_3/*_result.pkl"))) == 1  # it ran on Slurm
    pd.testing.assert_frame_equal(combined(tmp_path), reference)


def test_the_small_map_sharded_on_slurm_gives_the_unsharded_map(slurm, small_map, tmp_path):
    r = bench(tmp_path, "-m", *SMALL_MAP, "suite.shards=3", "suite.shard=range(3)", *SLURM)
    assert r.returncode == 0, r.stderr[-3000:]
    (sweep,) = (tmp_path / "out" / "sweeps").iterdir()
    assert len(list(sweep.glob(".submitit/*_2/*_result.pkl"))) == 1  # it ran on Slurm
    assert (sweep / "map.html").is_file() and not (sweep / "report.html").exists()
    assert (sweep / "map.csv").read_text() == (small_map / "map.csv").read_text()


def running_task(name: str, task: int, within: float = 60.0) -> str:
    """The Slurm id of array task `task` of the job named `name`, once it runs."""
    end = time.monotonic() + within
    while time.monotonic() < end:
        ids = run("squeue", "-h", "-n", name, "-t", "R", "-o", "%i").stdout.split()
        found = [i for i in ids if i.endswith(f"_{task}")]
        if found:
            return found[0]
        time.sleep(0.1)
    raise AssertionError(f"task {task} of {name} did not start within {within} s")


def hold(tmp_path: Path, sweep: Path, dataset: str, shard: int) -> None:
    """Claim the dataset of sharded_suite's suite for `shard` before its sweep starts
    (bench.shards: a file in the sweep's claims folder holding the shard's number)."""
    suite = OmegaConf.load(tmp_path / "conf" / "suite" / "mini.yaml")
    (group,) = [g for g in data_groups(suite_cells(suite)) if f"dataset={dataset}" in g[0][0]]
    (sweep / CLAIMS).mkdir(parents=True)
    (sweep / CLAIMS / group_digest(group)).write_text(f"{shard}\n")


def begun(folder: Path, within: float = 60.0) -> None:
    """Wait until a job has written rows into its folder's results.csv."""
    end = time.monotonic() + within
    while time.monotonic() < end:
        if (folder / "results.csv").is_file():
            return
        time.sleep(0.1)
    raise AssertionError(f"no rows in {folder} within {within} s")


def test_a_cancelled_job_gives_the_incomplete_status_and_a_resume_completes_it(slurm,
                                                                               tmp_path):
    # enough trials that shard 1 still runs its dataset when cancelled; shard 1 holds it
    # from the start, so that shard 0, done with its own, cannot have taken it over
    # (bench.shards) whichever job Slurm starts first
    suite = [*sharded_suite(tmp_path), "suite.trials=2000"]
    folder = tmp_path / "out" / "sweeps" / "cancelled"
    hold(tmp_path, folder, "approach", 1)
    name = f"affine-bench-test-{os.getpid()}"
    sweep = subprocess.Popen(
        [sys.executable, "-m", "bench", "-m", *suite, "suite.shards=2", "suite.shard=range(2)",
         *SLURM, f"hydra.launcher.name={name}", "progress=false",
         f"out_root={tmp_path / 'out'}", f"hydra.sweep.dir={folder}"], cwd=tmp_path,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        job = running_task(name, 1)
        begun(folder / "1_mini")
        assert run("scancel", job).returncode == 0
        cancelled = time.monotonic()
        out, err = sweep.communicate(timeout=300)
    finally:
        sweep.kill()
    assert time.monotonic() - cancelled < 60
    assert sweep.returncode == 3, err[-3000:]
    assert f"failed job {job}: CANCELLED" in err and "(suite.shard=1)" in err
    assert "incomplete: shard 1 of suite.shards=2 did not finish\n" \
           "  shard 1: weak on approach, para on approach\n" in err
    assert "Traceback" not in err + out
    assert "combined report:" in err + out  # shard 0's results were combined

    r = subprocess.run([sys.executable, *resume_words(err)], cwd=tmp_path, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    (tmp_path / "whole").mkdir()
    r = bench(tmp_path / "whole", *suite)  # the same suite in one job, on this machine
    assert r.returncode == 0, r.stderr[-3000:]
    (run_dir,) = (tmp_path / "whole" / "out" / "runs").iterdir()
    pd.testing.assert_frame_equal(combined(tmp_path), table(run_dir / "results.csv"))


def test_a_slurm_sweep_missing_a_shard_gives_the_incomplete_status(slurm, tmp_path):
    r = bench(tmp_path, "-m", *sharded_suite(tmp_path), "suite.shards=2", "suite.shard=range(1)",
              *SLURM)
    assert r.returncode == 3, r.stderr[-3000:]
    assert "incomplete: shard 1 of suite.shards=2 did not finish\n" \
           "  shard 1: weak on approach, para on approach\n" in r.stderr
