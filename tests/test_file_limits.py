"""What a sequence must observe, and how large a sequence file may be.

A frame with no observed point (all-NaN tracks included) is refused at load with one line
naming the frame, whatever the source; a track never observed is dropped with a warning.
A sequence file's arrays may take a share of the available memory, or less with
max_file_bytes / BENCH_MAX_FILE_BYTES; past it the reader refuses before allocating.
"""
from __future__ import annotations

import logging

import numpy as np
import pytest

from bench.types import ConfigError, InputError, Sequence, Truth
from datasets import seqfile
from datasets.seqfile import FileDataset, budget, load_sequence, parse_bytes, save_sequence
from datasets.synthetic import Approach


def approach() -> Sequence:
    return Approach(frames=6, points=10, scene_seed=1).sequence(np.random.default_rng(0))


# --------------------------------------------------------------------------- nothing observed
@pytest.mark.parametrize("frames", [[2], [0, 4], list(range(6))], ids=["one", "two", "all"])
def test_a_frame_with_nothing_observed_is_refused_naming_it(frames):
    seq = approach()
    tracks = seq.tracks.copy()
    tracks[frames] = np.nan
    with pytest.raises(InputError) as info:
        Sequence("s", tracks, seq.K, truth=seq.truth)
    assert str(info.value).startswith(f"tracks: frame {frames[0]} has no observed point "
                                      f"({len(frames)} of 6 frames are empty)")


def test_a_file_with_nothing_observed_is_refused_naming_file_and_frame(tmp_path):
    seq = approach()
    np.savez(tmp_path / "nan.npz", tracks=np.full_like(seq.tracks, np.nan), K=seq.K)
    with pytest.raises(InputError, match=r"nan\.npz: tracks: frame 0 has no observed point"):
        load_sequence(tmp_path / "nan.npz")


def test_a_track_never_observed_is_dropped_with_a_warning(tmp_path, caplog):
    seq = approach()
    tracks = seq.tracks.copy()
    tracks[:, [3, 7]] = np.nan
    np.savez(tmp_path / "s.npz", tracks=tracks, K=seq.K, points3d=seq.truth.points)
    with caplog.at_level(logging.WARNING, logger="bench.types"):
        back = load_sequence(tmp_path / "s.npz")
    keep = [0, 1, 2, 4, 5, 6, 8, 9]
    assert back.points == 8 and back.meta["unobserved_points"] == [3, 7]
    assert back.tracks.tobytes() == tracks[:, keep].tobytes()
    assert back.truth.points.tobytes() == seq.truth.points[keep].tobytes()
    assert "2 of 10 points are never observed (first: point 3)" in caplog.text


def test_dropping_leaves_the_callers_truth_alone():
    seq = approach()
    tracks = seq.tracks.copy()
    tracks[:, 0] = np.nan
    truth = Truth(seq.truth.points.copy(), seq.truth.R, seq.truth.t)
    Sequence("s", tracks, seq.K, truth=truth)
    assert truth.points.shape == (10, 3)


def test_too_few_observed_tracks_is_refused():
    tracks = approach().tracks.copy()
    tracks[:, 3:] = np.nan
    with pytest.raises(InputError, match="only 3 of 10 points are ever observed; at least 4"):
        Sequence("s", tracks)


# --------------------------------------------------------------------------- the size limit
@pytest.mark.parametrize("text,expected", [("1000", 1000), (2048, 2048), ("1K", 1024),
                                           ("512M", 512 * 2**20), ("2G", 2 * 2**30),
                                           ("1.5 GB", int(1.5 * 2**30)), ("1T", 2**40)])
def test_parse_bytes(text, expected):
    assert parse_bytes(text) == expected


@pytest.mark.parametrize("text", ["abc", "0", "-5", "G", "inf", "nan", True])
def test_parse_bytes_refuses_what_is_not_a_size(text):
    with pytest.raises(ConfigError, match="max_file_bytes=.*positive number of bytes"):
        parse_bytes(text)


def test_the_limit_is_the_lower_of_memory_and_max_file_bytes(monkeypatch):
    monkeypatch.setattr(seqfile, "available_memory", lambda: 12_000_000)
    monkeypatch.delenv(seqfile.LIMIT_ENV, raising=False)
    assert budget().bytes == 2_000_000 and "1/6 of the 12 MB of memory available" in budget().why
    assert budget("1M").bytes == 2**20 and "max_file_bytes=1048576" in budget("1M").why
    assert budget("1G").bytes == 2_000_000  # a limit above the memory's does not raise it
    monkeypatch.setenv(seqfile.LIMIT_ENV, "1K")
    assert budget().bytes == 1024
    assert budget("2K").bytes == 2048  # the config key before the environment


def test_a_file_beyond_the_memory_limit_is_refused_before_reading(tmp_path, monkeypatch):
    save_sequence(approach(), tmp_path / "s.npz")  # tracks: 6 x 10 x 2 float64, 960 bytes
    monkeypatch.delenv(seqfile.LIMIT_ENV, raising=False)
    monkeypatch.setattr(seqfile, "available_memory", lambda: 6 * 1500)
    with pytest.raises(InputError) as info:
        load_sequence(tmp_path / "s.npz")  # 960 + K + truth > 1500 bytes
    assert "s.npz: " in str(info.value) and "of memory available" in str(info.value)
    monkeypatch.setattr(seqfile, "available_memory", lambda: 6 * 10**6)
    assert load_sequence(tmp_path / "s.npz").points == 10


def test_max_bytes_applies_to_npz_and_csv(tmp_path, monkeypatch):
    monkeypatch.delenv(seqfile.LIMIT_ENV, raising=False)
    save_sequence(approach(), tmp_path / "s.npz")
    save_sequence(approach(), tmp_path / "csv")
    with pytest.raises(InputError, match=r"s\.npz: tracks: declared shape \(6, 10, 2\) of "
                                         r"float64 needs 960 bytes, more than the 500 bytes"):
        FileDataset(str(tmp_path / "s.npz"), max_bytes=500).sequence()
    with pytest.raises(InputError, match=r"tracks\.csv:\d+: more than \d+ rows: above the limit"):
        load_sequence(tmp_path / "csv", max_bytes=3000)
    monkeypatch.setenv(seqfile.LIMIT_ENV, "500")
    with pytest.raises(InputError, match="BENCH_MAX_FILE_BYTES"):
        load_sequence(tmp_path / "s.npz")
    assert load_sequence(tmp_path / "s.npz", max_bytes="1M").points == 10


def test_a_float32_file_counts_its_float64_copy(tmp_path, monkeypatch):
    monkeypatch.delenv(seqfile.LIMIT_ENV, raising=False)
    tracks = approach().tracks.astype(np.float32)  # 480 bytes, 960 more as float64
    np.savez(tmp_path / "f.npz", tracks=tracks)
    with pytest.raises(InputError, match="needs 1440 bytes"):
        load_sequence(tmp_path / "f.npz", max_bytes=1000)
    assert load_sequence(tmp_path / "f.npz", max_bytes=1440).tracks.dtype == np.float64
