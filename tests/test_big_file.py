"""A sequence file at the size the performance targets are set at (1000 frames x 20000
points, a 320 MB .npz) loads and runs every affine method, within the memory the reader's
limit keeps for a run; the peak memory is printed (run with -s to see it).

One process loads the file once and runs the five methods through the runner's trial
(tracemalloc's peak of the harness's own allocations); one command line run shows that
`python -m bench` takes the file too (the process's peak resident memory).
"""
from __future__ import annotations

import os
import subprocess
import sys
import tracemalloc

import numpy as np
import pandas as pd
import pytest

from bench.runner import run_trial
from bench.types import perspective_projection
from datasets.seqfile import MEMORY_SHARE, load_sequence
from methods.affine_iterative import AffineIterative
from methods.orthographic import Orthographic
from methods.para import Para
from methods.symmetric import Symmetric
from methods.weak import Weak

pytestmark = pytest.mark.slow

M, N = 1000, 20000
METHODS = {"orthographic": Orthographic, "weak": Weak, "para": Para, "symmetric": Symmetric,
           "affine_iterative": AffineIterative}


def rotations(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """(len(angles), 3, 3) rotations about the unit `axis` (Rodrigues)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    s, c = np.sin(angles)[:, None, None], np.cos(angles)[:, None, None]
    return np.eye(3) + s * k + (1 - c) * (k @ k)


@pytest.fixture(scope="module")
def big_file(tmp_path_factory):
    """An off-axis object approaching a 600 x 600 camera (f = 600) while it turns 40
    degrees, 1 px of seeded noise: written as an .npz with its truth."""
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, (N, 3))
    R = rotations(np.array([1.0, 1.0, 0.5]) / 1.5, np.radians(np.linspace(0, 40, M)))
    s = np.linspace(0, 1, M)[:, None]
    t = (1 - s) * [-1.5, 0.8, 15.0] + s * [0.6, 0.5, 8.0]
    K = np.array([[600.0, 0, 300], [0, 600, 300], [0, 0, 1]])
    tracks = perspective_projection(X, R, t, np.broadcast_to(K, (M, 3, 3)))
    tracks += rng.normal(0, 1.0, tracks.shape)
    path = tmp_path_factory.mktemp("big") / "big.npz"
    np.savez(path, tracks=tracks, K=K, points3d=X, R=R, t=t)
    return path


def test_every_affine_method_runs_on_a_1000_x_20000_file(big_file):
    tracemalloc.start()
    try:
        seq = load_sequence(big_file)
        arrays = seq.tracks.nbytes + seq.truth.points.nbytes + seq.truth.R.nbytes + \
            seq.truth.t.nbytes
        loaded = tracemalloc.get_traced_memory()[1]
        peaks, records = {}, {}
        for name, cls in METHODS.items():
            tracemalloc.reset_peak()
            records[name], _ = run_trial(cls(), seq, dict(method=name, dataset="big",
                                                          trial=0, seed=0), "block")
            peaks[name] = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    print(f"\n{M} x {N} file, arrays {arrays / 1e6:.0f} MB; peak while loading "
          f"{loaded / arrays:.2f} x; peak during a trial (the sequence included):")
    for name, peak in peaks.items():
        print(f"  {name}: {peak / 1e6:.0f} MB = {peak / arrays:.2f} x the arrays; "
              f"shape_rms_mirror {records[name].shape_rms_mirror:.3g}")
    for name, rec in records.items():
        assert rec.status == "ok", (name, rec.error)
        assert rec.points == N and rec.frames == M
    # seeded noisy case (1 px): the perspective-aware models are close, orthographic is not
    assert 0.3 < records["orthographic"].shape_rms_mirror < 1.0
    for name in ("weak", "para", "symmetric"):
        assert records[name].shape_rms_mirror < 0.1, name
    assert records["affine_iterative"].shape_rms_mirror < 0.5 * records["para"].shape_rms_mirror
    assert records["affine_iterative"].mirror_ok
    assert loaded < 1.2 * arrays  # read in place: no second copy (a NaN mask is 1/8 of it)
    # what the reader's limit (MEMORY_SHARE of the available memory) keeps for a run
    assert max(peaks.values()) < arrays / MEMORY_SHARE


def test_the_command_line_takes_the_file(big_file, tmp_path):
    out, err = tmp_path / "out.txt", tmp_path / "err.txt"
    with open(out, "w") as fo, open(err, "w") as fe:
        proc = subprocess.Popen(
            [sys.executable, "-m", "bench", "method=orthographic", "dataset=file",
             f"dataset.path={big_file}", "progress=false", f"hydra.run.dir={tmp_path / 'run'}"],
            cwd=tmp_path, stdout=fo, stderr=fe)
        _, status, usage = os.wait4(proc.pid, 0)  # this child's own peak memory
    assert os.waitstatus_to_exitcode(status) == 0, err.read_text()[-2000:]
    rss = usage.ru_maxrss * (1 if sys.platform == "darwin" else 1024)
    print(f"\npython -m bench method=orthographic on the {M} x {N} file: peak resident "
          f"memory {rss / 1e6:.0f} MB ({rss / big_file.stat().st_size:.2f} x the file)")
    df = pd.read_csv(tmp_path / "run" / "results.csv")
    assert df["status"].tolist() == ["ok"] and df["points"].tolist() == [N]
    assert rss < big_file.stat().st_size / MEMORY_SHARE + 400e6  # + the interpreter's own
