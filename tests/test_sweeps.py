"""Sweeps: identical results whichever launcher ran them; the regression check of a suite."""
import os
import subprocess
import sys

import pandas as pd
import pytest

pytestmark = pytest.mark.slow
TIMING = ["seconds", "ref_seconds"]


def bench(cwd, *args, env=None):
    return subprocess.run([sys.executable, "-m", "bench", *args, "progress=false",
                           f"out_root={cwd / 'out'}"], cwd=cwd, capture_output=True,
                          text=True, timeout=600, env=env)


def combined(cwd):
    (sweep,) = (cwd / "out" / "sweeps").iterdir()
    df = pd.read_csv(sweep / "results.csv")
    return df.sort_values(["method", "dataset", "trial"]).drop(columns=TIMING).reset_index(
        drop=True)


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
accuracy_tol: 0.005
speed_ratio: 3.0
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
    conf = tmp_path / "conf" / "suite"
    conf.mkdir(parents=True)
    baseline = tmp_path / "baseline.csv"
    (conf / "mini.yaml").write_text(MINI_SUITE.format(baseline=baseline))
    env = dict(os.environ)
    base = ["suite=mini", f"hydra.searchpath=[file://{tmp_path / 'conf'}]"]

    r = bench(tmp_path, *base, "suite.update_baseline=true", env=env)
    assert r.returncode == 0 and baseline.is_file(), r.stderr[-3000:]
    r = bench(tmp_path, *base, env=env)
    assert r.returncode == 0, r.stdout[-3000:]
    assert "Regression check: passed" in r.stdout
    # the same command, but `weak` is now the worsened variant
    (tmp_path / "inject").mkdir()
    (tmp_path / "inject" / "sitecustomize.py").write_text(WORSE)
    env["PYTHONPATH"] = str(tmp_path / "inject")
    r = bench(tmp_path, *base, env=env)
    assert r.returncode == 1, r.stdout[-3000:]
    assert "Regression check: REGRESSED" in r.stdout
    assert "accuracy: weak on approach" in r.stdout
    assert "para on approach" not in r.stdout.split("REGRESSED", 1)[1].split("Accuracy:")[0]
