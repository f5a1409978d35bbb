"""python -m reports submit: a method's reconstructions made elsewhere, scored by the harness."""
from __future__ import annotations

import shutil
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

SCORES = ["shape_rms", "shape_rms_mirror", "mirror_ok", "rot_err_deg", "fit_px", "truth_px",
          "points", "coverage", "frame_coverage", "completeness", "auc"]
YAML = "name: mine\ndescription: a copy of para\nlink: https://example.org/mine\n"


def _run(*args):
    return subprocess.run([sys.executable, *args], capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def benchmark(tmp_path_factory):
    """A benchmark sweep with saved reconstructions: weak and para on lateral, 3 trials,
    and another seed's (for sequences not in it)."""
    root = tmp_path_factory.mktemp("submit")
    for name, seed in (("bench", 0), ("other", 7)):
        r = _run("-m", "bench", "-m", "method=weak,para", "dataset=lateral", "trials=3",
                 f"seed={seed}", "save=true", "progress=false",
                 f"hydra.sweep.dir={root / name}")
        assert r.returncode == 0, r.stderr[-2000:]
    return root


@pytest.fixture
def run(benchmark, tmp_path):
    shutil.copytree(benchmark / "bench", tmp_path / "run")
    return tmp_path / "run"


def _copy_of_para(source, folder, yaml=YAML):
    """A submission made of para's saved reconstructions, under other file names."""
    folder.mkdir()
    for i, path in enumerate(sorted(source.rglob("reconstructions/lateral-para-*.npz"))):
        shutil.copyfile(path, folder / f"rec{i}.npz")
    (folder / "submission.yaml").write_text(yaml)
    return folder


def _rows(run, method):
    df = pd.read_csv(run / "results.csv")
    return df[df["method"] == method].sort_values("trial").reset_index(drop=True)


def _submit(folder, run):
    return _run("-m", "reports", "submit", str(folder), "--benchmark", str(run))


def test_a_copy_of_a_runs_files_scores_exactly_as_the_method(run, tmp_path):
    r = _submit(_copy_of_para(run, tmp_path / "sub"), run)
    assert r.returncode == 0, r.stderr
    mine, para = _rows(run, "mine"), _rows(run, "para")
    assert len(mine) == 3
    pd.testing.assert_frame_equal(mine[SCORES], para[SCORES])  # exact: the same arithmetic
    assert mine.filter(like="seconds").isna().all().all()  # nothing timed here
    board = pd.read_csv(run / "leaderboard.csv").set_index("method")
    assert board.loc["mine", "common_score"] == board.loc["para", "common_score"]
    assert board.loc["mine", "submitted"] and not board.loc["para", "submitted"]
    assert "mine (submitted)" in r.stdout
    assert len(list((run / "reconstructions").glob("lateral-mine-0-*.npz"))) == 1
    assert "mine" in (run / "report.html").read_text()


def test_a_claimed_score_is_ignored(run, tmp_path):
    claim = YAML + "score: 0.0001\nshape_rms_mirror: 0.0001\n"
    r = _submit(_copy_of_para(run, tmp_path / "sub", claim), run)
    assert r.returncode == 0, r.stderr
    assert "ignored score, shape_rms_mirror" in r.stderr
    mine = _rows(run, "mine")
    assert (mine["shape_rms_mirror"] > 0.01).all()  # para's errors, nowhere near the claim
    pd.testing.assert_frame_equal(mine[SCORES], _rows(run, "para")[SCORES])


def test_command_output_keys_score_the_same(run, tmp_path):
    folder = tmp_path / "sub"
    folder.mkdir()
    for path in sorted(run.rglob("reconstructions/lateral-para-*.npz")):
        with np.load(path) as z:  # a method=command program's output, plus its input tracks
            np.savez(folder / path.name, tracks=z["tracks"], points3d=z["rec_points3d"],
                     R=z["rec_R"], t=z["rec_t"], images=z["rec_images"])
    (folder / "submission.yaml").write_text(YAML)
    assert _submit(folder, run).returncode == 0
    pd.testing.assert_frame_equal(_rows(run, "mine")[SCORES], _rows(run, "para")[SCORES])


def _snapshot(run):
    return {p.relative_to(run): p.read_bytes() for p in run.rglob("*") if p.is_file()}


def test_a_file_of_a_sequence_not_in_the_run_is_refused(run, benchmark, tmp_path):
    folder = _copy_of_para(run, tmp_path / "sub")
    stray = sorted((benchmark / "other").rglob("reconstructions/lateral-para-0-*.npz"))[0]
    shutil.copyfile(stray, folder / "rec0.npz")  # seed 7's sequence in place of one of seed 0
    before = _snapshot(run)
    r = _submit(folder, run)
    assert r.returncode == 2
    line = r.stderr.strip()
    assert "\n" not in line and "rec0.npz" in line and "not those of any sequence" in line
    assert _snapshot(run) == before


def test_missing_trials_are_refused(run, tmp_path):
    folder = _copy_of_para(run, tmp_path / "sub")
    (folder / "rec2.npz").unlink()
    before = _snapshot(run)
    r = _submit(folder, run)
    assert r.returncode == 2 and "no file for 1 of the 3 sequences" in r.stderr
    assert _snapshot(run) == before


@pytest.mark.parametrize(("change", "said"), [
    (lambda a: dict(a, rec_points3d=a["rec_points3d"][:, :2]), "rec_points3d: expected shape"),
    (lambda a: dict(a, rec_points3d=np.full_like(a["rec_points3d"], np.inf)), "rec_points3d"),
    (lambda a: {k: v for k, v in a.items() if not k.startswith("rec_")}, "no rec_points3d"),
])
def test_malformed_arrays_are_refused(run, tmp_path, change, said):
    folder = _copy_of_para(run, tmp_path / "sub")
    with np.load(folder / "rec1.npz") as z:
        arrays = {k: z[k] for k in z.files}
    np.savez(folder / "rec1.npz", **change(arrays))
    before = _snapshot(run)
    r = _submit(folder, run)
    assert r.returncode == 2 and said in r.stderr and "rec1.npz" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert _snapshot(run) == before


def test_a_name_the_run_has_is_refused(run, tmp_path):
    folder = _copy_of_para(run, tmp_path / "sub", YAML.replace("mine", "para"))
    r = _submit(folder, run)
    assert r.returncode == 2 and "already holds a method named 'para'" in r.stderr
