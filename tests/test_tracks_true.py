"""The image truth of a sequence file: `tracks_true` in NPZ, tracks_true.csv in a CSV folder."""
from __future__ import annotations

import numpy as np
import pytest

from bench.types import InputError, Sequence, Truth
from datasets.seqfile import load_sequence, save_sequence
from datasets.synthetic import Approach


def _sample(truth_points: bool = True) -> Sequence:
    seq = Approach(frames=5, points=8, scene_seed=2).sequence(np.random.default_rng(1))
    seq.tracks[1, 3] = np.nan  # an unseen entry: its true image is still known
    tr = seq.truth
    truth = tr if truth_points else Truth(images=tr.images)
    return Sequence("s", seq.tracks, seq.K, truth=truth)


@pytest.mark.parametrize("target", ["s.npz", "folder"])
@pytest.mark.parametrize("truth_points", [True, False])
def test_round_trip_is_bit_for_bit(tmp_path, target, truth_points):
    seq = _sample(truth_points)
    save_sequence(seq, tmp_path / target)
    back = load_sequence(tmp_path / target)
    assert back.truth.images.tobytes() == seq.truth.images.tobytes()
    assert (back.truth.points is None) == (not truth_points)
    assert np.isfinite(back.truth.images[1, 3]).all()


def test_stale_images_are_removed(tmp_path):
    save_sequence(_sample(), tmp_path)
    plain = _sample()
    plain.truth.images = None
    save_sequence(plain, tmp_path)
    assert not (tmp_path / "tracks_true.csv").exists()
    assert load_sequence(tmp_path).truth.images is None


def test_npz_wrong_shape_is_refused(tmp_path):
    seq = _sample()
    np.savez(tmp_path / "bad.npz", tracks=seq.tracks, tracks_true=seq.truth.images[:, :5])
    with pytest.raises(InputError, match=r"bad.npz: tracks_true: expected shape \(5, 8, 2\)"):
        load_sequence(tmp_path / "bad.npz")


def _write_images(folder, lines):
    (folder / "tracks_true.csv").write_text("frame,point,x,y\n" + "\n".join(lines) + "\n")


def test_csv_images_must_cover_every_entry_once(tmp_path):
    seq = _sample()
    save_sequence(seq, tmp_path)
    rows = (tmp_path / "tracks_true.csv").read_text().splitlines()[1:]
    assert len(rows) == 5 * 8
    _write_images(tmp_path, rows[:-1])
    with pytest.raises(InputError, match="39 rows; the image truth needs one row for each"):
        load_sequence(tmp_path)
    _write_images(tmp_path, rows + [rows[0]])
    with pytest.raises(InputError, match=r"tracks_true.csv:42: duplicate row for frame 0 point 0"):
        load_sequence(tmp_path)
    _write_images(tmp_path, rows[:-1] + ["9,0,1.0,2.0"])
    with pytest.raises(InputError, match="frame 9 point 0 is outside the 5 frames x 8 points"):
        load_sequence(tmp_path)
    _write_images(tmp_path, rows[:-1] + ["4,7,nan,2.0"])
    with pytest.raises(InputError, match="x must be finite"):
        load_sequence(tmp_path)
