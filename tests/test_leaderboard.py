"""Coverage, completeness and auc (bench/scoring.py), and the leaderboard: common support,
performance profiles and mean ranks (reports/leaderboard/board.py). Expected values are worked
out by hand or by a second, plain computation."""
from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from scipy.linalg import orthogonal_procrustes

from bench.conformance import model_sequence
from bench.kernel import reconstruction_file
from bench.runner import run_trial, save_reconstruction
from bench.scoring import score
from bench.types import Reconstruction, Sequence, Truth
from methods.orthographic import Orthographic
from methods.weak import Weak
from bench.types import InputError
from reports.leaderboard.board import (OWN, leaderboard, markdown, profiles, ranks,
                                       saved_reconstructions)
from reports.testing import COLUMNS, record
from test_reports import exact_bootstrap_interval

DIGEST = "0123abcd99"  # every cell's config digest in these tables


def _rows(cells) -> pd.DataFrame:
    """A results table from (dataset, method, status, {column: value}) cells, trial 0."""
    rows = [record(dataset=d, method=m, trial=0, seed=0, status=s,
                   error="boom" if s != "ok" else "", points_total=20, config_digest=DIGEST,
                   **v) for d, m, s, v in cells]
    return pd.DataFrame(rows, columns=[*COLUMNS, "config_digest"])


# --------------------------------------------------------------------------- scoring
def _shares(seq, rec) -> tuple[float, float]:
    s = score(seq, rec)
    return s["completeness"], s["auc"]


def test_completeness_and_auc_are_1_on_exact_images_and_fall_with_missing_points():
    seq = model_sequence("orthographic", np.random.default_rng(3))  # 20 points, exact
    rec = Orthographic().reconstruct(seq)
    images_only = Sequence(seq.name, seq.tracks, truth=Truth(images=seq.tracks.copy()))
    for s in (seq, images_only):  # 3-D truth, then image truth
        c, a = _shares(s, rec)
        assert c == 1.0 and a == pytest.approx(1.0, abs=1e-8)
        for missing in (5, 10):  # the points left out count as misses
            part = Reconstruction(rec.points.copy(), rec.R, rec.t, rec.fitted.copy())
            part.points[:missing], part.fitted[:, :missing] = np.nan, np.nan
            c, a = _shares(s, part)
            assert c == (20 - missing) / 20 and a == pytest.approx(c, abs=1e-8)
    assert score(seq, rec)["coverage"] == 1.0 and score(seq, rec)["frame_coverage"] == 1.0


def test_completeness_and_auc_of_known_pixel_errors():
    """Model images off the true ones by 0, 1, 3 and 20 px in every frame (in a direction
    that turns from frame to frame), the fifth point not reconstructed: within 2 px are 2
    of 5 points; auc = mean of max(0, 1 - e / 10) = (1 + 0.9 + 0.7 + 0 + 0) / 5."""
    M, N = 6, 5
    truth = np.random.default_rng(0).uniform(0, 500, (M, N, 2))
    angle = np.arange(M) * 1.1
    step = np.stack([np.cos(angle), np.sin(angle)], axis=1)[:, None, :]  # (M, 1, 2)
    fitted = truth + step * np.array([0.0, 1.0, 3.0, 20.0, 0.0])[None, :, None]
    fitted[:, 4] = np.nan
    points = np.zeros((N, 3))
    points[4] = np.nan
    seq = Sequence("px", truth + 0.5, truth=Truth(images=truth))
    c, a = _shares(seq, Reconstruction(points, fitted=fitted))
    assert c == 2 / 5 and a == pytest.approx((1 + 0.9 + 0.7) / 5, abs=1e-12)
    # frame_coverage: a frame without any model image is not reconstructed
    fitted[2] = np.nan
    assert score(seq, Reconstruction(points, fitted=fitted))["frame_coverage"] == 5 / 6


def test_block_trial_counts_coverage_over_all_points_and_keeps_their_order():
    seq = model_sequence("weak", np.random.default_rng(2), noise=0.5)
    seq.tracks[0, :5] = np.nan  # 5 of 20 tracks incomplete: the block has 15
    template = dict(method="weak", dataset="d", trial=0, seed=0)
    rec, result = run_trial(Weak(), seq, template, "block")
    assert rec.status == "ok" and rec.points == 15 and rec.coverage == 15 / 20
    assert rec.completeness <= 15 / 20 and rec.auc <= 15 / 20
    assert result.points.shape == (20, 3) and np.isnan(result.points[:5]).all()
    assert np.isfinite(result.points[5:]).all() and np.isnan(result.fitted[:, :5]).all()
    block = Weak().reconstruct(seq.subset(np.arange(5, 20)))
    assert np.array_equal(result.fitted[:, 5:], block.fitted)


# --------------------------------------------------------------------------- common support
def _plain_shape_rms(truth: np.ndarray, est: np.ndarray) -> float:
    """Kanatani et al.'s score the long way: centre, scale to RMS radius 1, best orthogonal
    map (scipy's Procrustes rotation, mirror allowed), RMS of the residual."""
    def unit(x):
        x = x - x.mean(axis=0)
        return x / np.sqrt((x ** 2).sum(axis=1).mean())
    g, e = unit(truth), unit(est)
    R, _ = orthogonal_procrustes(e, g)
    return math.sqrt(((e @ R - g) ** 2).sum(axis=1).mean())


def _saved(tmp_path, seq, recs: dict) -> dict:
    folder = tmp_path / "reconstructions"
    folder.mkdir(exist_ok=True)
    for method, rec in recs.items():
        save_reconstruction(folder / reconstruction_file("d", method, 0, DIGEST), seq, rec)
    return saved_reconstructions(tmp_path)


def test_common_support_scores_every_method_on_the_points_all_reconstructed(tmp_path):
    seq = model_sequence("weak", np.random.default_rng(5), noise=1.0)  # 20 points
    full = Weak().reconstruct(seq)
    half = Orthographic().reconstruct(seq)
    half.points[10:], half.fitted[:, 10:] = np.nan, np.nan  # reconstructs points 0-9
    saved = _saved(tmp_path, seq, {"full": full, "half": half})
    df = _rows([("d", "full", "ok", dict(shape_rms_mirror=0.3, points=20, coverage=1.0)),
                ("d", "half", "partial", dict(shape_rms_mirror=0.1, points=10, coverage=0.5)),
                ("d", "broken", "failed", {})])
    board = leaderboard(df, saved).set_index("method")
    X = seq.truth.points
    assert board.loc["full", "common_score"] == pytest.approx(
        _plain_shape_rms(X[:10], full.points[:10]), rel=1e-12)
    assert board.loc["half", "common_score"] == pytest.approx(
        _plain_shape_rms(X[:10], half.points[:10]), rel=1e-12)
    assert board.loc["full", "common_score"] != pytest.approx(
        _plain_shape_rms(X, full.points), rel=1e-3)  # all 20 points give another score
    assert (board.loc[["full", "half"], "common_points"] == 10).all()
    assert board.loc["full", "score"] == 0.3 and board.loc["half", "coverage"] == 0.5
    broken = board.loc["broken"]
    assert broken["status"] == "failed" and broken["reason"] == "boom"
    assert np.isnan(broken["common_score"]) and broken["coverage"] == 0.0
    # ranked on the common score computed by hand above, the failure last
    plain = {m: _plain_shape_rms(X[:10], rec.points[:10]) for m, rec in (("full", full),
                                                                         ("half", half))}
    assert plain["full"] < plain["half"]  # weak on its own model's images: 0.051 vs 0.274
    assert board.loc[["full", "half"], "rank"].tolist() == [1.0, 2.0] and broken["rank"] == 3.0


def test_common_support_in_pixels_leaves_out_the_frames_one_method_lacks(tmp_path):
    seq = model_sequence("weak", np.random.default_rng(6), noise=1.0)
    full = Weak().reconstruct(seq)
    half = Orthographic().reconstruct(seq)
    half.points[10:], half.fitted[:, 10:] = np.nan, np.nan
    half.fitted[3] = np.nan  # and frame 3
    saved = _saved(tmp_path, seq, {"full": full, "half": half})
    df = _rows([("d", "full", "ok", dict(truth_px=5.0)), ("d", "half", "ok", dict(truth_px=4.0))])
    board = leaderboard(df, saved).set_index("method")
    frames = [m for m in range(seq.frames) if m != 3]
    for method, rec in (("full", full), ("half", half)):
        diff = rec.fitted[frames, :10] - seq.truth.images[frames, :10]
        assert board.loc[method, "common_score"] == pytest.approx(
            math.sqrt((diff ** 2).mean()), rel=1e-12)
        assert board.loc[method, "common_frames"] == seq.frames - 1
    assert board["metric"].tolist() == ["truth_px"] * 2


def test_common_truth_px_leaves_the_true_images_outside_the_image_apart(tmp_path):
    seq = model_sequence("weak", np.random.default_rng(6), noise=1.0)
    x = seq.truth.images[..., 0]
    seq.image_size = (float(np.median(x)), 1e6)  # about half the true images lie right of it
    full = Weak().reconstruct(seq)
    saved = _saved(tmp_path, seq, {"full": full})
    board = leaderboard(_rows([("d", "full", "ok", dict(truth_px=5.0))]), saved).iloc[0]
    # by hand: inside is 0 <= x <= width (and 0 <= y <= height, here all)
    inside = (x >= 0) & (x <= seq.image_size[0])
    diff = full.fitted - seq.truth.images
    assert 0 < inside.sum() < inside.size
    assert board["common_score"] == pytest.approx(math.sqrt((diff[inside] ** 2).mean()),
                                                  rel=1e-12)
    assert board["outside_px"] == pytest.approx(math.sqrt((diff[~inside] ** 2).mean()),
                                                rel=1e-12)
    assert board["outside_entries"] == (~inside).sum() and board["support"] == "common"


def test_a_reconstruction_not_saved_or_saved_twice_refuses_the_common_support(tmp_path):
    seq = model_sequence("weak", np.random.default_rng(5), noise=1.0)
    df = _rows([("d", "full", "ok", dict(shape_rms_mirror=0.3)),
                ("d", "half", "ok", dict(shape_rms_mirror=0.1))])
    saved = _saved(tmp_path, seq, {"full": Weak().reconstruct(seq)})
    name = reconstruction_file("d", "half", 0, DIGEST)
    with pytest.raises(InputError, match=rf"{name} of half \(trial 0\) is not saved: rerun its "
                                         r"cell with save=true, or .* --own-support d$"):
        leaderboard(df, saved)
    saved[name] = [tmp_path / "a" / name, tmp_path / "b" / name]
    with pytest.raises(InputError, match=rf"{name} of half \(trial 0\) is saved 2 times"):
        leaderboard(df, saved)
    with pytest.raises(InputError, match="--own-support e: no such dataset in the results; datasets: d"):
        leaderboard(df, saved, own_support=("e",))
    board = leaderboard(df, saved, own_support=("d",))  # asked by name: each on its own
    assert (board["support"] == OWN).all() and board["common_score"].isna().all()
    assert board.set_index("method")["rank"].to_dict() == {"half": 1.0, "full": 2.0}
    note = "not like for like: own support on d"
    assert (ranks(board)["support"] == note).all() and (profiles(board)["support"] == note).all()
    assert note in markdown(board, ranks(board))


# --------------------------------------------------------------------------- ranking
def _small_board() -> pd.DataFrame:
    """d1: A 1, B 2, C failed; d2: A 4, B 2, C 8; d3: A 3, B skipped, C 3 (own scores: no
    reconstructions saved, so ranked on them, asked by name)."""
    cells = [("d1", "A", "ok", 1.0), ("d1", "B", "ok", 2.0), ("d1", "C", "failed", None),
             ("d2", "A", "ok", 4.0), ("d2", "B", "ok", 2.0), ("d2", "C", "ok", 8.0),
             ("d3", "A", "ok", 3.0), ("d3", "B", "skipped", None), ("d3", "C", "ok", 3.0)]
    return leaderboard(_rows([(d, m, s, {} if v is None else {"fit_px": v})
                              for d, m, s, v in cells]), own_support=("d1", "d2", "d3"))


def test_performance_profile_by_hand():
    """Ratios to the best: d1 A 1, B 2, C inf; d2 A 2, B 1, C 4; d3 A 1, B inf, C 1."""
    table = profiles(_small_board())
    assert table["tau"].tolist() == [1.0, 2.0, 4.0]
    assert table["A"].tolist() == pytest.approx([2 / 3, 1, 1])
    assert table["B"].tolist() == pytest.approx([1 / 3, 2 / 3, 2 / 3])
    assert table["C"].tolist() == pytest.approx([1 / 3, 1 / 3, 2 / 3])


def test_mean_ranks_by_hand_with_a_seeded_interval():
    """Ranks: d1 A 1, B 2, C 3 (failed); d2 B 1, A 2, C 3; d3 A and C tie at 1.5, B 3
    (skipped): means A 1.5, B 2, C 2.5."""
    board = _small_board()
    assert board["rank"].tolist() == [1, 2, 3, 2, 1, 3, 1.5, 3, 1.5]
    table = ranks(board).set_index("method")
    assert table.index.tolist() == ["A", "B", "C"]
    assert table["mean_rank"].tolist() == pytest.approx([1.5, 2.0, 2.5])
    assert table["best"].tolist() == [1, 1, 0]
    for m, r in (("A", [1, 2, 1.5]), ("B", [2, 1, 3]), ("C", [3, 3, 1.5])):
        assert min(r) <= table.loc[m, "ci95_low"] <= table.loc[m, "mean_rank"]
        assert table.loc[m, "mean_rank"] <= table.loc[m, "ci95_high"] <= max(r)
    for m, r in (("A", [1, 2, 1.5]), ("B", [2, 1, 3]), ("C", [3, 3, 1.5])):  # 27 resamples
        assert tuple(table.loc[m, ["ci95_low", "ci95_high"]]) == exact_bootstrap_interval(r)
    assert "inf" not in board.to_csv()


# --------------------------------------------------------------------------- command line
@pytest.mark.slow
def test_leaderboard_command_on_a_sweep_and_its_report(tmp_path):
    sweep = tmp_path / "sweep"
    run = subprocess.run(
        [sys.executable, "-m", "bench", "-m", "method=weak,orthographic,symmetric",
         "dataset=orbit", "trials=2", "save=true", f"hydra.sweep.dir={sweep}",
         "progress=false"], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    out = subprocess.run([sys.executable, "-m", "reports", "leaderboard", str(sweep)],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    board = pd.read_csv(sweep / "leaderboard.csv")
    assert {"dataset", "method", "metric", "score", "coverage", "common_score",
            "common_points", "auc", "status", "reason", "rank"} <= set(board.columns)
    assert board.set_index("method").loc["symmetric", "status"] == "failed"  # refuses orbit
    assert board["common_points"].dropna().tolist() == [50, 50]
    assert "inf" not in out.stdout and "| failed" in out.stdout
    for name in ("profiles.csv", "ranks.csv", "profile.png", "leaderboard.md"):
        assert (sweep / name).is_file()
    build = subprocess.run([sys.executable, "-m", "reports", "build", str(sweep)],
                           capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stderr[-2000:]
    html = (sweep / "report.html").read_text()
    board_at, first_dataset = html.index("Leaderboard: the common support"), html.index("<h2 id=")
    assert board_at < first_dataset and html.index('alt="performance profiles"') > board_at
    assert "Support: common<" in html and "own support on" not in html
    # one method's reconstruction gone: refused, naming it and the fix
    gone = sorted(sweep.rglob("reconstructions/orbit-weak-1-*.npz"))
    assert len(gone) == 1
    gone[0].unlink()
    out = subprocess.run([sys.executable, "-m", "reports", "leaderboard", str(sweep)],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
    assert gone[0].name in out.stderr and "save=true" in out.stderr
    # asked by name: ranked on each method's own support, and every output says so
    out = subprocess.run([sys.executable, "-m", "reports", "leaderboard", str(sweep),
                          "--own-support", "orbit"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert (pd.read_csv(sweep / "leaderboard.csv")["support"] == "own support").all()
    for name in ("ranks.csv", "profiles.csv"):
        assert (pd.read_csv(sweep / name)["support"]
                == "not like for like: own support on orbit").all()
    glance = [line for line in out.stdout.splitlines() if line.startswith("| orbit")]
    assert glance and all("| own support " in line for line in glance)
    subprocess.run([sys.executable, "-m", "reports", "build", str(sweep)], check=True,
                   capture_output=True, timeout=300)
    assert "not like for like: own support on orbit" in (sweep / "report.html").read_text()


def test_a_schema_2_table_reads_with_the_coverage_columns_empty(tmp_path):
    """What an older commit writes (a bisect's rerun): schema 2 had no coverage columns."""
    from reports.results import load_results

    old = [c for c in COLUMNS if c not in ("coverage", "frame_coverage", "completeness", "auc")]
    row = record(method="weak", dataset="d", trial=0, seed=0, status="ok", error="",
                 shape_rms_mirror=0.1, schema=2)
    pd.DataFrame([row], columns=old).to_csv(tmp_path / "results.csv", index=False)
    df = load_results(tmp_path / "results.csv")
    assert df["shape_rms_mirror"].tolist() == [0.1] and df["coverage"].isna().all()


def test_a_schema_4_table_reads_with_the_outside_columns_empty(tmp_path):
    """Schema 4 (metric version 1) had no truth_px_outside or outside_entries."""
    from reports.results import load_results

    old = [c for c in COLUMNS if c not in ("truth_px_outside", "outside_entries")]
    row = record(method="weak", dataset="d", trial=0, seed=0, status="ok", error="",
                 truth_px=4.0, schema=4)
    pd.DataFrame([row], columns=old).to_csv(tmp_path / "results.csv", index=False)
    df = load_results(tmp_path / "results.csv")
    assert df["truth_px"].tolist() == [4.0] and df["outside_entries"].isna().all()
    row["schema"] = 1
    pd.DataFrame([row], columns=old).to_csv(tmp_path / "results.csv", index=False)
    with pytest.raises(InputError, match="results schema '1'; this version reads schema 5"):
        load_results(tmp_path / "results.csv")
