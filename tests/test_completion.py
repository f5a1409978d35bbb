"""The low-rank completion of missing track entries (methods/completion.py)."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bench.types import ConfigError, DegenerateError
from datasets.recorded import Dino
from methods.completion import complete

#: Buchanan-Fitzgibbon's best known rank-4 RMS on the dinosaur (px per observed coordinate).
DINO_RANK4 = 1.0847


def affine_tracks(rng: np.random.Generator, M: int = 8, N: int = 40) -> np.ndarray:
    """Noise-free tracks (M, N, 2) of W = U V^T + m0 1^T, rank 3 plus centroid."""
    W = rng.standard_normal((2 * M, 3)) * 100 @ rng.standard_normal((3, N)) + rng.uniform(200, 400, (2 * M, 1))
    return W.reshape(M, 2, N).transpose(0, 2, 1).copy()


def drop(tracks: np.ndarray, rng: np.random.Generator, share: float) -> np.ndarray:
    out = tracks.copy()
    out[rng.random(tracks.shape[:2]) < share] = np.nan
    return out


@pytest.mark.parametrize("seed, share", [(1, 0.3), (2, 0.35), (3, 0.4)])
def test_noise_free_affine_recovered(seed, share):
    rng = np.random.default_rng(seed)
    truth = affine_tracks(rng)
    c = complete(drop(truth, rng, share))
    assert c.converged and c.rms_observed < 1e-10
    np.testing.assert_allclose(c.tracks, truth, atol=1e-8)


def test_noise_free_rank4_recovered():
    rng = np.random.default_rng(7)
    truth = affine_tracks(rng)  # rank 3 + centroid is a rank-4 matrix
    c = complete(drop(truth, rng, 0.3), rank=4, affine=False)
    assert c.converged and c.rms_observed < 1e-10
    np.testing.assert_allclose(c.tracks, truth, atol=1e-8)


def test_complete_data_gives_the_svd_optimum():
    rng = np.random.default_rng(8)
    tracks = affine_tracks(rng) + rng.normal(0, 1.0, (8, 40, 2))
    W = tracks.transpose(0, 2, 1).reshape(16, 40)
    s = np.linalg.svd(W - W.mean(axis=1, keepdims=True), compute_uv=False)
    c = complete(tracks)
    assert c.rms_observed == pytest.approx(np.sqrt((s[3:] ** 2).sum() / W.size), rel=1e-9)
    np.testing.assert_array_equal(c.tracks, tracks)  # observed entries are never changed


def test_noisy_fit_keeps_observed_and_is_seeded():
    rng = np.random.default_rng(9)
    noisy = drop(affine_tracks(rng) + rng.normal(0, 0.5, (8, 40, 2)), rng, 0.3)
    a = complete(noisy, starts=3, rng=np.random.default_rng(0))
    b = complete(noisy, starts=3, rng=np.random.default_rng(0))
    np.testing.assert_array_equal(a.tracks, b.tracks)
    seen = ~np.isnan(noisy)
    np.testing.assert_array_equal(a.tracks[seen], noisy[seen])
    assert not np.isnan(a.tracks).any() and len(a.rms_starts) == 3
    assert a.rms_observed == pytest.approx(a.rms_starts.min())
    assert 0.3 < a.rms_observed < 0.5  # sigma 0.5 less the fitted degrees of freedom


def blocks(shared: int) -> np.ndarray:
    """Tracks whose frames 0-3 and 4-7 see disjoint points apart from `shared` of them."""
    tracks = affine_tracks(np.random.default_rng(10))
    tracks[4:, : 20 - shared] = np.nan
    tracks[:4, 20:] = np.nan
    return tracks


@pytest.mark.parametrize("tracks, words", [
    (blocks(0), "fall into 2 groups that share fewer than 4 points"),
    (blocks(3), "fall into 2 groups that share fewer than 4 points"),
])
def test_too_little_overlap(tracks, words):
    with pytest.raises(DegenerateError, match=words):
        complete(tracks)


def test_four_shared_points_are_enough():
    c = complete(blocks(4))
    np.testing.assert_allclose(c.tracks, affine_tracks(np.random.default_rng(10)), atol=1e-7)


def test_too_few_views_or_points():
    tracks = affine_tracks(np.random.default_rng(11))
    one_view = tracks.copy()
    one_view[1:, 5] = np.nan
    with pytest.raises(DegenerateError, match="point 5 is seen in 1 frames; a rank-3 fit needs >= 2"):
        complete(one_view)
    few = tracks.copy()
    few[2, 3:] = np.nan
    with pytest.raises(DegenerateError, match="frame 2 sees 3 points; a rank-3 \\+ centroid fit needs >= 4"):
        complete(few)


@pytest.mark.parametrize("kwargs, words", [
    (dict(rank=0), "rank"), (dict(rank=16), "rank"), (dict(rank=2.5), "rank"),
    (dict(starts=0), "starts"), (dict(starts=2), "numpy Generator"),
])
def test_bad_parameters(kwargs, words):
    with pytest.raises(ConfigError, match=words):
        complete(affine_tracks(np.random.default_rng(12)), **kwargs)


@pytest.mark.slow
@pytest.mark.recorded
def test_dino_rank4_optimum_and_affine_fit(data_root):
    tracks = Dino(data_root, cameras=None).sequence(None).tracks  # all 319 tracks
    general = complete(tracks, rank=4, affine=False)
    assert general.converged
    assert general.rms_observed == pytest.approx(DINO_RANK4, rel=0.01)
    affine = complete(tracks, rank=3, affine=True)
    assert affine.converged
    # Rank 3 + centroid is a special case of rank 4: it cannot fit better.
    assert affine.rms_observed >= general.rms_observed - 1e-9


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), share=st.floats(0.0, 0.8), scale=st.sampled_from([0.0, 1e-3, 1.0, 1e6]))
def test_any_mask_gives_a_fit_or_a_degenerate_error(seed, share, scale):
    rng = np.random.default_rng(seed)
    tracks = drop(affine_tracks(rng, M=5, N=12) * scale, rng, share)
    try:
        c = complete(tracks)
    except DegenerateError as exc:
        assert "\n" not in str(exc)
    else:
        assert np.isfinite(c.tracks).all() and np.isfinite(c.rms_observed)
