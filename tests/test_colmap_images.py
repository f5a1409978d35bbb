"""COLMAP's mode images: the incremental mapper on a sequence's own images and database,
its points mapped back onto the tracks; on the Model House images against the VGG cameras."""
import numpy as np
import pytest

from bench import scoring
from bench.types import InputError, Sequence
from methods import colmap_images
from methods.colmap import Colmap
from needs import missing

HOUSE = "model-house/images"


# --------------------------------------------------------------------------- no images
def test_the_tracks_entries_are_found_among_the_keypoints_under_their_shift():
    rng = np.random.default_rng(0)
    keypoints = [rng.uniform(0, 500, (40, 2)) for _ in range(3)]
    keypoints[1][7] = keypoints[1][3]  # two keypoints at one place (two orientations)
    tracks = np.full((3, 5, 2), np.nan)
    for m in range(3):
        tracks[m, :4] = keypoints[m][[3, 5, 9, 11]] - 0.5  # a corner-at-the-centre convention
    found, shift = colmap_images.entry_keypoints(tracks, keypoints)
    assert shift == -0.5
    assert sorted(found[1][0].tolist()) == [3, 7] and found[0][1].tolist() == [5]
    assert found[2][4].size == 0  # not observed


def test_tracks_that_are_not_the_databases_keypoints_are_refused():
    rng = np.random.default_rng(1)
    keypoints = [rng.uniform(0, 500, (40, 2)) for _ in range(3)]
    tracks = rng.uniform(0, 500, (3, 6, 2))
    with pytest.raises(InputError, match="not made from it"):
        colmap_images.entry_keypoints(tracks, keypoints)


def test_a_sequence_without_images_is_refused_with_what_to_use():
    rng = np.random.default_rng(2)
    seq = Sequence("tracks", rng.uniform(0, 100, (4, 10, 2)), np.eye(3))
    with pytest.raises(InputError, match="mode=mapper"):
        Colmap(mode="images").reconstruct(seq)
# --------------------------------------------------------------------------- the house
@pytest.fixture(scope="session")
def house(data_root, tracks_cache):
    """The Model House images' sequence with its camera truth, its tracks made once."""
    from datasets.imagescenes import SceneImages
    from pathlib import Path

    if not (Path(data_root) / HOUSE).is_dir():
        missing(f"no Model House images under {data_root} (python -m datasets fetch house "
                "--images)")
    return SceneImages(root=data_root, scene="house_images", cache=str(tracks_cache),
                       progress=False).sequence()


@pytest.mark.recorded
def test_on_the_house_images_the_poses_and_points_are_the_true_ones(house):
    rec = Colmap(mode="images").reconstruct(house)
    s = scoring.score(house, rec)
    # COLMAP from the images with the true K: the shape as the curated house's reference
    # (0.0102 in the leaderboard), under a degree of rotation error, every track placed
    assert s["shape_rms"] < 0.02 and s["mirror_ok"], s
    assert s["rot_err_deg"] < 1.0, s
    assert s["coverage"] >= 0.95 and not rec.info["unregistered_frames"], s
    assert rec.info["intrinsics"] == "given" and s["reproj_px"] < 1.0, s


@pytest.mark.recorded
def test_without_k_it_estimates_the_focal_length(house):
    seq = Sequence(house.name, house.tracks, None, truth=house.truth, meta=dict(house.meta),
                   image_size=house.image_size)
    rec = Colmap(mode="images", starts=1).reconstruct(seq)
    K = np.asarray(rec.info["K"])
    f_true = house.intrinsics()[:, 0, 0].mean()
    # COLMAP's own focal length from the images alone (709 px) against the VGG cameras',
    # which themselves vary from 594 to 673 px over the frames (mean 632): within 15%
    assert abs(K[:, 0, 0].mean() / f_true - 1) < 0.15, (K[0], f_true)
    assert rec.info["intrinsics"] == "estimated"
    assert scoring.score(seq, rec)["fit_px"] < 1.0


@pytest.mark.recorded
def test_the_same_seed_gives_the_same_result(house):
    a = Colmap(mode="images", starts=1).reconstruct(house)
    b = Colmap(mode="images", starts=1).reconstruct(house)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.R, b.R)
