"""The command line end to end, in a temporary folder (docs/results.md, "Command line")."""
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from bench.types import RESULT_COLUMNS, SCHEMA_VERSION
from helpers import bench

pytestmark = pytest.mark.slow


def run_dirs(tmp_path, kind="runs"):
    root = tmp_path / "out" / kind
    return sorted(root.iterdir()) if root.exists() else []


def test_single_run_writes_results_summary_config_and_report(tmp_path):
    r = bench(tmp_path, "method=weak", "dataset=approach", "trials=12", "save=true")
    assert r.returncode == 0, r.stderr
    (run,) = run_dirs(tmp_path)
    df = pd.read_csv(run / "results.csv")
    assert list(df.columns[:len(RESULT_COLUMNS)]) == list(RESULT_COLUMNS)
    assert len(df) == 12 and (df["status"] == "ok").all()
    assert df["trial"].tolist() == list(range(12))
    # noise of 1 px on a 600 px image: a few percent of the object's RMS radius
    assert 0.01 < df["shape_rms_mirror"].mean() < 0.15
    assert (df["shape_rms_mirror"] <= df["shape_rms"] + 1e-12).all()
    assert df["fit_px"].between(0.5, 1.5).all() and df["reproj_px"].isna().all()
    assert (df["points"] == 50).all() and (df["frames"] == 11).all()
    assert (df["schema"] == SCHEMA_VERSION).all() and (df["seconds"] > 0).all()
    for name in ("summary.md", "config.yaml", "report.html"):
        assert (run / name).is_file()
    assert "| weak" in r.stdout and "approach" in r.stdout
    digest = pd.read_csv(run / "results.csv", dtype=str)["config_digest"].iloc[3]
    saved = run / "reconstructions" / f"approach-weak-3-{digest[:8]}.npz"  # one per cell
    assert len(list(saved.parent.glob("approach-weak-*.npz"))) == 12 and saved.is_file()
    with np.load(saved, allow_pickle=False) as z:
        assert {"tracks", "K", "points3d", "R", "t", "rec_points3d", "rec_R", "rec_t",
                "rec_images"} <= set(z)
        assert z["tracks"].shape == (11, 50, 2) and z["rec_points3d"].shape == (50, 3)
        assert z["rec_images"].shape == (11, 50, 2)
        assert z["image_size"].tolist() == [600.0, 600.0]  # approach's image_size


def test_overridden_parameters_label_the_cell(tmp_path):
    r = bench(tmp_path, "method=para", "method.f=300", "dataset=christy", "dataset.D=4",
              "trials=2")
    assert r.returncode == 0, r.stderr
    df = pd.read_csv(run_dirs(tmp_path)[0] / "results.csv")
    assert set(df["method"]) == {"para[f=300]"} and set(df["dataset"]) == {"christy[D=4]"}
    assert '"f": 300' in df["method_params"][0]


def test_multirun_runs_every_cell_and_combines_them(tmp_path):
    r = bench(tmp_path, "-m", "method=orthographic,weak,para", "dataset=approach,lateral",
              "trials=3")
    assert r.returncode == 0, r.stderr
    (sweep,) = run_dirs(tmp_path, "sweeps")
    df = pd.read_csv(sweep / "results.csv")
    cells = set(zip(df["method"], df["dataset"]))
    assert cells == {(m, d) for m in ("orthographic", "weak", "para")
                     for d in ("approach", "lateral")}
    assert (sweep / "report.html").is_file()


@pytest.mark.parametrize("args, expected", [
    (["method=nosuch"], "unknown method 'nosuch'; valid: "),
    (["dataset=nosuch"], "unknown dataset 'nosuch'; valid: "),
    (["nosuchkey=1"], "nosuchkey"),
    (["missing=sometimes"], "missing='sometimes'; valid: block, complete, skip"),
    (["dataset.frames=2"], "`frames` must be an integer >= 3"),
    (["dataset.points=3"], "`points` must be an integer >= 4"),
    (["trials=0"], "trials=0"),
    (["dataset=file", "dataset.path=nothere.npz"], "nothere.npz"),
])
def test_bad_input_exits_2_with_one_line_and_no_output(tmp_path, args, expected):
    r = bench(tmp_path, "method=weak", *args)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    assert expected in lines[0]
    assert run_dirs(tmp_path) == []


def test_a_method_that_cannot_run_is_skipped_with_the_reason(tmp_path):
    # para without an assumed f needs K; a sequence file without K cannot give it
    from datasets.projection import project
    from datasets.seqfile import save_sequence
    from bench.types import Sequence
    from scipy.spatial.transform import Rotation

    X = np.random.default_rng(0).uniform(-1, 1, (20, 3))
    R = Rotation.from_rotvec(np.outer(np.linspace(0, 0.4, 5), [0, 1, 0.3])).as_matrix()
    t = np.tile([0, 0, 10.0], (5, 1))
    K = np.array([[500, 0, 320], [0, 500, 240], [0, 0, 1.0]])
    save_sequence(Sequence("noK", project(X, R, t, K)), tmp_path / "noK.npz")
    r = bench(tmp_path, "method=para", "dataset=file", f"dataset.path={tmp_path / 'noK.npz'}")
    assert r.returncode == 0, r.stderr
    df = pd.read_csv(run_dirs(tmp_path)[0] / "results.csv")
    assert df["status"].tolist() == ["skipped"]
    assert "needs camera intrinsics K" in df["error"][0]


def test_ml_bound_adds_the_ratio_to_the_bound_on_the_same_trial(tmp_path):
    r = bench(tmp_path, "-m", "method=affine_iterative,para", "dataset=christy",
              "dataset.D=3", "trials=6", "ml_bound=true")
    assert r.returncode == 0, r.stderr
    (sweep,) = run_dirs(tmp_path, "sweeps")
    df = pd.read_csv(sweep / "results.csv")
    ratio = df.groupby("method")["ml_ratio"].mean()
    # the bound is the perspective ML estimate: nobody beats it by much on average
    assert 0.95 < ratio["affine_iterative"] < 1.5 and ratio["para"] > 2.5, ratio


def test_a_closed_stdout_stops_quietly_with_the_results_kept(tmp_path):
    """`python -m bench ... | head`: a reader that went away is no traceback, and the
    results stay."""
    read_end, write_end = os.pipe()
    os.close(read_end)  # every write to stdout now fails with EPIPE
    try:
        r = subprocess.run([sys.executable, "-m", "bench", "method=weak", "trials=3",
                            "progress=false", f"out_root={tmp_path / 'out'}"], cwd=tmp_path,
                           stdout=write_end, stderr=subprocess.PIPE, text=True, timeout=300)
    finally:
        os.close(write_end)
    assert "Traceback" not in r.stderr and "BrokenPipe" not in r.stderr, r.stderr
    assert r.returncode == 1
    (run,) = run_dirs(tmp_path)
    assert len(pd.read_csv(run / "results.csv")) == 3
