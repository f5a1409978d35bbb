"""Sweeps: identical results whichever launcher ran them; the regression check of a suite."""
import shlex
import subprocess
import sys

import pandas as pd
import pytest

from bench.callbacks import SHARD_DONE
from bench.shards import claimed
from helpers import bench, fake_clock, table

pytestmark = pytest.mark.slow


def combined(cwd):
    (sweep,) = (cwd / "out" / "sweeps").iterdir()
    return table(sweep / "results.csv")


def test_launchers_give_the_same_results(tmp_path):
    tables = {}
    for launcher in ("basic", "joblib", "submitit_local"):
        cwd = tmp_path / launcher
        cwd.mkdir()
        r = bench(cwd, "-m", "method=weak,affine_iterative", "dataset=approach,christy",
                  "trials=4", f"hydra/launcher={launcher}")
        assert r.returncode == 0, r.stderr[-3000:]
        assert "combined report:" in r.stderr + r.stdout
        tables[launcher] = combined(cwd)
    assert len(tables["basic"]) == 16
    pd.testing.assert_frame_equal(tables["basic"], tables["joblib"])
    pd.testing.assert_frame_equal(tables["basic"], tables["submitit_local"])


MINI_SUITE = """
name: mini
trials: 25
baseline: {baseline}
update_baseline: false
blocks:
  - methods: [weak, para]
    datasets: [approach]
"""

# A deliberately worsened `weak`: loaded at interpreter start-up (sitecustomize), so the
# command line and the cell labels stay exactly those of the unchanged run.
WORSE = """
import numpy as np
import methods.weak

_original = methods.weak.Weak.reconstruct


def _squashed(self, sequence):
    rec = _original(self, sequence)
    rec.points = rec.points * np.array([1.0, 1.0, 0.7])
    return rec


methods.weak.Weak.reconstruct = _squashed
"""


def test_suite_passes_its_own_baseline_and_catches_an_injected_regression(tmp_path):
    """On the tests' clock (every trial one tick, helpers.FAKE_CLOCK) speed is unchanged by
    construction, so the verdicts below are decided by the rule, not by the machine's load."""
    conf = tmp_path / "conf" / "suite"
    conf.mkdir(parents=True)
    baseline = tmp_path / "baseline.csv"
    (conf / "mini.yaml").write_text(MINI_SUITE.format(baseline=baseline))
    env = fake_clock(tmp_path / "clock")
    base = ["suite=mini", f"hydra.searchpath=[file://{tmp_path / 'conf'}]"]

    r = bench(tmp_path, *base, "suite.update_baseline=true", env=env)
    assert r.returncode == 0 and baseline.is_file(), r.stderr[-3000:]
    r = bench(tmp_path, *base, env=env)
    assert r.returncode == 0, r.stdout[-3000:]
    assert "Regression check: passed" in r.stdout
    # the same command, but `weak` is now the worsened variant
    r = bench(tmp_path, *base, env=fake_clock(tmp_path / "inject", None, WORSE))
    assert r.returncode == 1, r.stdout[-3000:]
    assert "Regression check: REGRESSED" in r.stdout
    assert "accuracy: weak on approach" in r.stdout
    assert "para on approach" not in r.stdout.split("REGRESSED", 1)[1].split("Accuracy:")[0]


SHARDED_SUITE = """
name: mini
trials: 3
blocks:
  - methods: [weak, para]
    datasets: [approach, christy]
shards: 1
shard: null
"""


def sharded_suite(tmp_path):
    """The overrides that select a 4-cell suite without a baseline, written under tmp_path."""
    conf = tmp_path / "conf" / "suite"
    conf.mkdir(parents=True)
    (conf / "mini.yaml").write_text(SHARDED_SUITE)
    return ["suite=mini", f"hydra.searchpath=[file://{tmp_path / 'conf'}]"]


@pytest.mark.parametrize("shards, shard, message", [
    ("2", "range(3)", "suite.shard=2 is not valid; valid: an integer from 0 to 1 (suite.shards=2)"),
    ("2", "-1", "suite.shard=-1 is not valid; valid: an integer from 0 to 1 (suite.shards=2)"),
    ("0", "0,1", "suite.shards=0 is not valid; valid: an integer from 1 to 2 (the suite's "
                 "datasets: a shard runs every method of a dataset)"),
    ("3", "0,1", "suite.shards=3 is not valid; valid: an integer from 1 to 2 (the suite's "
                 "datasets: a shard runs every method of a dataset)"),
])
def test_a_bad_shard_setting_exits_2_with_one_line_before_any_job(tmp_path, shards, shard,
                                                                  message):
    r = bench(tmp_path, "-m", *sharded_suite(tmp_path), f"suite.shards={shards}",
              f"suite.shard={shard}", "hydra/launcher=joblib")
    assert r.returncode == 2, r.stderr[-3000:]
    assert (r.stdout, r.stderr) == ("", f"error: {message}\n")
    assert not (tmp_path / "out").exists()  # no job ran: not even the sweep folder is there


def test_a_shard_out_of_range_in_a_single_run_exits_2(tmp_path):
    r = bench(tmp_path, *sharded_suite(tmp_path), "suite.shards=2", "suite.shard=2")
    assert r.returncode == 2
    assert r.stderr == ("error: suite.shard=2 is not valid; valid: an integer from 0 to 1 "
                        "(suite.shards=2)\n")
    assert not list((tmp_path / "out").rglob("results.csv"))


def resume_words(stderr):
    """The resume command that an incomplete sweep printed, as arguments of `python`."""
    (line,) = [x for x in stderr.splitlines() if x.startswith("resume ")]
    words = shlex.split(line.split(": ", 1)[1])
    assert words[:2] == ["python", "-m"], line
    return words[1:]


def test_a_sweep_missing_a_shard_exits_3_and_its_resume_completes_the_table(tmp_path):
    suite = sharded_suite(tmp_path)
    r = bench(tmp_path, "-m", *suite, "suite.shards=2", "suite.shard=range(1)")
    assert r.returncode == 3, r.stderr[-3000:]
    # the shards' datasets, dealt out by bench.shards.shard_cells: christy, then approach
    assert "incomplete: shard 1 of suite.shards=2 did not finish\n" \
           "  shard 1: weak on approach, para on approach\n" in r.stderr
    assert "Traceback" not in r.stderr
    part = combined(tmp_path)  # what finished is combined
    assert sorted(set(zip(part.method, part.dataset))) == [("para", "christy"),
                                                           ("weak", "christy")]
    (sweep,) = (tmp_path / "out" / "sweeps").iterdir()
    assert (sweep / "report.html").is_file()

    r = subprocess.run([sys.executable, *resume_words(r.stderr)], cwd=tmp_path,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    (tmp_path / "whole").mkdir()
    r = bench(tmp_path / "whole", *suite)  # the same suite in one job
    assert r.returncode == 0, r.stderr[-3000:]
    (run,) = (tmp_path / "whole" / "out" / "runs").iterdir()
    pd.testing.assert_frame_equal(combined(tmp_path), table(run / "results.csv"))


def test_the_shards_of_a_sweep_share_its_work(tmp_path):
    """The basic launcher runs a sweep's jobs one after the other: the first shard runs its
    own dataset, then takes the second shard's over, and the second finds nothing left."""
    suite = sharded_suite(tmp_path)
    r = bench(tmp_path, "-m", *suite, "suite.shards=2", "suite.shard=range(2)")
    assert r.returncode == 0, r.stderr[-3000:]
    assert "para on approach (taken over from shard 1)" in r.stdout + r.stderr
    (sweep,) = (tmp_path / "out" / "sweeps").iterdir()
    assert sorted(claimed(sweep).values()) == [0, 0]
    (first,) = [p.parent for p in sweep.glob("*/results.csv")]  # one job made rows
    assert sorted(set(table(first / "results.csv").dataset)) == ["approach", "christy"]
    assert len(list(sweep.glob(f"*/{SHARD_DONE}"))) == 2  # both jobs ended well
    (tmp_path / "whole").mkdir()
    r = bench(tmp_path / "whole", *suite)
    assert r.returncode == 0, r.stderr[-3000:]
    (run,) = (tmp_path / "whole" / "out" / "runs").iterdir()
    pd.testing.assert_frame_equal(combined(tmp_path), table(run / "results.csv"))
