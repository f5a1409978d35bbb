"""Acceptance numbers: Model House (the affine iterations against weak perspective, every
affine method on all of it through the completion step) and COLMAP against its perspective
bound over 50 seeded trials of `approach`. Seeded trials and recorded data give the same
numbers on any machine; only their time depends on it (seconds each on 2 cores: slow)."""
import numpy as np
import pytest

from bench.runner import prepare, trial_rng
from bench.scoring import score
from datasets.recorded import House
from datasets.synthetic import Approach
from methods.affine_iterative import AffineIterative
from methods.colmap import Colmap
from methods.orthographic import Orthographic
from methods.para import Para
from methods.symmetric import Symmetric
from methods.weak import Weak

pytestmark = pytest.mark.slow


@pytest.mark.recorded
def test_house_affine_iterations_beat_weak_and_resolve_the_reversal(data_root):
    seq = House(data_root).sequence(None)  # frames 0-4, 182 complete tracks
    it = score(seq, AffineIterative().reconstruct(seq))
    weak = score(seq, Weak().reconstruct(seq))
    assert it["mirror_ok"] is True
    assert it["shape_rms"] * 4 < weak["shape_rms_mirror"]  # measured 0.0104 against 0.172
    assert it["reproj_px"] < 0.5  # the truth itself reprojects at 0.44 px per coordinate


@pytest.mark.recorded
@pytest.mark.parametrize("method", [Orthographic(), Weak(), Para(), Symmetric(),
                                    AffineIterative()], ids=lambda m: type(m).__name__)
def test_every_affine_method_runs_on_all_of_house_through_completion(data_root, method):
    seq = House(data_root, frames=None, complete=False).sequence(None)
    prep = prepare(seq, method, "complete")
    # 2.75 px: what a plain alternating least squares of the same model (rank 3 plus the
    # centroid, numpy alone, from the SVD of the row-mean-filled matrix) reaches on these
    # 672 tracks after 4000 sweeps, 2.7509 px (2.838 after 500: it crawls, see
    # methods/completion.py); the damped Wiberg steps give 2.7509 px as well
    assert prep.given.complete() and prep.completion_px == pytest.approx(2.75, abs=0.05)
    out = score(prep.scored, method.reconstruct(prep.given))
    assert out["points"] == 672 and np.isfinite(out["shape_rms_mirror"])
    assert out["shape_rms_mirror"] < 0.5


def test_colmap_matches_the_bound_and_the_affine_iterations_over_50_trials():
    ds = Approach()
    errors = {"mapper": [], "bound": [], "affine_iterative": []}
    reproj = []
    for k in range(50):
        seq = ds.sequence(trial_rng(0, k))
        for name, method in (("mapper", Colmap()), ("bound", Colmap(mode="bound")),
                             ("affine_iterative", AffineIterative())):
            out = score(seq, method.reconstruct(seq))
            errors[name].append(out["shape_rms"])
            if name == "mapper":
                reproj.append(out["reproj_px"])
    mean = {k: float(np.mean(v)) for k, v in errors.items()}
    assert mean["mapper"] <= 1.02 * mean["bound"], mean
    assert mean["mapper"] <= 1.02 * mean["affine_iterative"], mean
    assert 0.8 < np.mean(reproj) < 1.0  # sigma = 1 px, less the fitted degrees of freedom
