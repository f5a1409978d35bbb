"""COLMAP's mode images: the incremental mapper on a sequence's own images and database,
its points mapped back onto the tracks; on the Model House images against the VGG cameras."""
import numpy as np
import pytest

from bench import scoring
from bench.types import InputError, Sequence
from methods import colmap_images
from methods.colmap import Colmap
from tests.needs import missing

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
