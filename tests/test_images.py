"""Tracks made from images and videos (datasets/images.py, tracks.py, video.py,
imagescenes.py): the track building on exact data, the cache, the sequence file's frame names
and image size, the quality against the true cameras on the data root's scenes, a video made
here with PyAV, and every bad input (one line, exit 2, nothing half-written in the cache).

SIFT takes seconds per scene on these CPUs, so the Model House tracks are made once per
session into the session's cache (tests/conftest.py), which the tests share.
"""
from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bench.types import InputError
from datasets.images import Options, make_tracks
from datasets.imagescenes import SceneImages
from datasets.seqfile import load_sequence, save_sequence
from datasets.tracks import consistent, link, project
from needs import missing

REPO = Path(__file__).resolve().parents[1]
HOUSE = "model-house/images"


def run_tracks(*args, cache) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "datasets", "tracks", *map(str, args),
                           "--cache", str(cache), "--no-progress"],
                          capture_output=True, text=True, timeout=600, cwd=REPO)


def complete_only(cache: Path) -> None:
    """Nothing half-written: no temporary folder or file, every entry has matched.json."""
    if not cache.exists():
        return
    for path in cache.rglob("*"):
        assert not path.name.endswith(".tmp"), f"left behind: {path}"
    for entry in cache.iterdir():
        assert (entry / "matched.json").is_file(), f"incomplete entry {entry}"


# --------------------------------------------------------------------------- tracks, exact
def test_link_joins_matches_and_drops_a_track_with_two_keypoints_of_one_frame():
    kp = [np.array([[1.0, 1], [2, 2], [3, 3], [3, 3]]),  # keypoints 2 and 3: one position
          np.array([[10.0, 10], [20, 20], [30, 30]]),
          np.array([[100.0, 100], [200, 200], [300, 300]])]
    matches = {(0, 1): np.array([[0, 0], [1, 1], [3, 2]]),
               (1, 2): np.array([[0, 0], [1, 1], [2, 2]]),
               (0, 2): np.array([[0, 1]])}  # joins track 0 with keypoint 1 of frame 2 too
    tracks = link(kp, matches)
    # Keypoint 0 of frame 0 reaches keypoints 0 and 1 of frame 2, which reach keypoints 0
    # and 1 of frames 1 and 0: one track with two keypoints in every frame, dropped. Left:
    # the track through the repeated position (3, 3).
    assert tracks.shape == (3, 1, 2)
    np.testing.assert_array_equal(tracks[:, 0], [[3, 3], [30, 30], [300, 300]])


def test_link_without_conflicts_keeps_every_track():
    kp = [np.array([[1.0, 1], [2, 2]]), np.array([[10.0, 10], [20, 20]]),
          np.array([[100.0, 100]])]
    tracks = link(kp, {(0, 1): np.array([[0, 0], [1, 1]]), (1, 2): np.array([[1, 0]])})
    order = np.argsort(tracks[0, :, 0])
    np.testing.assert_array_equal(tracks[:, order], [[[1, 1], [2, 2]], [[10, 10], [20, 20]],
                                                     [[np.nan, np.nan], [100, 100]]])


def _scene(rng, M=6, N=80):
    """Perspective cameras around random points and their exact images."""
    X = rng.uniform(-1, 1, (N, 3))
    P = []
    for m in range(M):
        a = 0.15 * m
        R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
        K = np.array([[800.0, 0, 320], [0, 800, 240], [0, 0, 1]])
        P.append(K @ np.c_[R, [0.1 * m, 0, 6]])
    P = np.stack(P)
    return P, np.stack([project(p, X) for p in P])


def _fundamental(P1, P2):
    """F with x2^T F x1 = 0 (Hartley-Zisserman 2003, eq. 9.1): [e']_x P2 P1^+."""
    C = np.linalg.svd(P1)[2][-1]
    e = P2 @ C
    ex = np.array([[0, -e[2], e[1]], [e[2], 0, -e[0]], [-e[1], e[0], 0]])
    return ex @ P2 @ np.linalg.pinv(P1)


def test_consistent_keeps_exact_observations_and_drops_moved_ones():
    rng = np.random.default_rng(4)
    P, tracks = _scene(rng)
    moved = [(1, 3), (4, 10), (5, 50), (0, 77)]
    for m, n in moved:
        tracks[m, n] += (6.0, -5.0)  # 7.8 px: off the geometry
    F = {(a, a + 1): _fundamental(P[a], P[a + 1]) for a in range(5)}
    ok = consistent(tracks, F, max_px=1.0, min_views=3)
    expected = np.ones(tracks.shape[:2], dtype=bool)
    for m, n in moved:
        expected[m, n] = False
    np.testing.assert_array_equal(ok, expected)


def test_consistent_without_a_fundamental_matrix_is_an_input_error():
    rng = np.random.default_rng(0)
    _, tracks = _scene(rng)
    with pytest.raises(InputError, match="no verified image pair has a fundamental matrix"):
        consistent(tracks, {}, 1.0, 3)


def test_the_sequence_file_keeps_frame_names_and_image_size(tmp_path):
    rng = np.random.default_rng(1)
    _, tracks = _scene(rng, M=4, N=10)
    from bench.types import Sequence

    seq = Sequence("s", tracks, meta={"frame_names": ["b.png", "a.png", "c.png", "d.png"]},
                   image_size=(640, 480))
    for path in (tmp_path / "s.npz", tmp_path / "csv"):
        save_sequence(seq, path)
        back = load_sequence(path)
        assert back.meta["frame_names"] == ["b.png", "a.png", "c.png", "d.png"]
        assert back.image_size == (640, 480)
        np.testing.assert_array_equal(back.tracks, tracks)
    np.savez(tmp_path / "bad.npz", tracks=tracks, frame_names=np.array(["a.png", "b.png"]))
    with pytest.raises(InputError, match="frame_names: 2 names for 4 frames"):
        load_sequence(tmp_path / "bad.npz")


# --------------------------------------------------------------------------- the data root
@pytest.fixture(scope="session")
def cache(tracks_cache):
    return tracks_cache  # conftest.py: the session's cache, BENCH_TRACKS_CACHE


@pytest.fixture(scope="session")
def house(data_root, cache):
    """The Model House scene with its tracks (made once)."""
    folder = Path(data_root) / HOUSE
    if not folder.is_dir():
        missing(f"no Model House images at {folder} (python -m datasets fetch house --images)")
    return SceneImages(root=data_root, scene="house_images", cache=str(cache),
                       progress=False).sequence()


@pytest.mark.recorded
def test_house_tracks_reproject_with_the_true_cameras(house):
    """Done-when: >= 600 tracks seen in >= 3 frames, >= 92% of them within 1 px of the true
    cameras (a plain union-find of the verified matches reaches 83%)."""
    q = house.meta["track_quality"]
    views = house.observed().sum(axis=0)
    assert (views >= 3).all() and q["tracks"] == house.points >= 600
    assert q["within_1px"] >= 0.92, q
    assert q["median_px"] < 0.5, q


@pytest.mark.recorded
@pytest.mark.slow
@pytest.mark.parametrize("scene", ["rotdino_images", "temple_images"])
def test_rotdino_and_temple_tracks_reproject_with_the_true_cameras(scene, data_root, cache):
    """Done-when: >= 97% within 1 px on the VGG dinosaur (36 frames) and the temple ring
    (its default 19 frames)."""
    seq = SceneImages(root=data_root, scene=scene, cache=str(cache), progress=False).sequence()
    q = seq.meta["track_quality"]
    assert q["within_1px"] >= 0.97 and q["tracks"] >= 600, q


@pytest.mark.recorded
@pytest.mark.slow
def test_on_the_image_made_house_the_affine_iterations_beat_weak_perspective(house, cache,
                                                                            tmp_path):
    """Done-when, as on the curated house: affine_iterative below weak on shape_rms_mirror
    against the true cameras (run through the harness, on the session's cached tracks)."""
    import pandas as pd

    r = subprocess.run([sys.executable, "-m", "bench", "-m", "method=weak,affine_iterative",
                        "dataset=house_images", f"dataset.cache={cache}", "missing=complete",
                        "trials=1", "progress=false", f"hydra.sweep.dir={tmp_path / 'sweep'}"],
                       capture_output=True, text=True, timeout=600, cwd=REPO)
    assert r.returncode == 0, r.stderr[-3000:]
    rows = pd.read_csv(tmp_path / "sweep" / "results.csv").set_index("method")
    assert (rows["status"] == "ok").all()
    assert rows.loc["affine_iterative", "shape_rms_mirror"] < rows.loc["weak",
                                                                       "shape_rms_mirror"]


@pytest.mark.recorded
def test_the_image_made_sequence_carries_what_the_mapper_needs(house, data_root):
    import pycolmap

    meta = house.meta
    names = [f"house.{k:03d}.pgm" for k in range(10)]
    assert meta["frame_names"] == names and meta["image_size"] == [768, 576]
    assert house.image_size == (768, 576)
    assert Path(meta["image_dir"]) == (Path(data_root) / HOUSE).resolve()
    with pycolmap.Database.open(meta["colmap_database"]) as db:
        assert sorted(im.name for im in db.read_all_images()) == names
        assert len(db.read_two_view_geometries()[0]) == meta["made"]["verified_pairs"] > 0
    # the truth: Euclidean cameras, points triangulated from them, so the 3-D scores apply
    assert house.K.shape == (10, 3, 3) and house.truth.points.shape == (house.points, 3)


@pytest.mark.recorded
def test_a_second_run_reads_the_cache(house, data_root, cache, monkeypatch):
    from datasets import colmapdb, tracks

    def refuse(*args, **kwargs):
        raise AssertionError("recomputed although cached")

    for module, name in ((colmapdb, "extract"), (colmapdb, "match"), (tracks, "consistent")):
        monkeypatch.setattr(module, name, refuse)
    again = make_tracks(Path(data_root) / HOUSE, Options(), cache)
    np.testing.assert_array_equal(again.tracks, house.tracks)


@pytest.mark.recorded
def test_other_track_options_reuse_the_database(house, data_root, cache, monkeypatch):
    """min_views and max_px shape only the tracks: the database is not made again."""
    from datasets import colmapdb

    monkeypatch.setattr(colmapdb, "extract", lambda *a, **k: pytest.fail("extracted again"))
    seq = make_tracks(Path(data_root) / HOUSE, Options(min_views=4), cache)
    assert (seq.observed().sum(axis=0) >= 4).all() and seq.points < house.points


@pytest.mark.recorded
def test_too_few_tracks_is_one_line_exit_2(house, data_root, cache):
    r = run_tracks(Path(data_root) / HOUSE, "--out", cache / "x.npz", "--max-px", "0.001",
                   cache=cache)
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert "at least 4 are needed" in r.stderr and "max_px=0.001" in r.stderr
    assert not (cache / "x.npz").exists()
    complete_only(cache)


@pytest.mark.recorded
@pytest.mark.slow
def test_the_command_writes_the_sequence_file(house, data_root, cache, tmp_path):
    out = tmp_path / "house.npz"
    r = run_tracks(Path(data_root) / HOUSE, "--out", out, cache=cache)
    assert r.returncode == 0, r.stderr
    seq = load_sequence(out)
    np.testing.assert_array_equal(seq.tracks, house.tracks)
    assert seq.meta["frame_names"] == house.meta["frame_names"]


# --------------------------------------------------------------------------- video
def encode(frames: list[Path], video: Path) -> None:
    """A video of the frames (H.264 at a high quality, 5 frames a second) by PyAV."""
    import av
    from PIL import Image

    with av.open(str(video), "w") as out:
        stream = out.add_stream("libx264", rate=5, options={"crf": "12"})
        first = Image.open(frames[0])
        stream.width, stream.height, stream.pix_fmt = *first.size, "yuv420p"
        for path in frames:
            image = Image.open(path).convert("RGB")
            for packet in stream.encode(av.VideoFrame.from_image(image)):
                out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)


@pytest.mark.recorded
@pytest.mark.slow
def test_tracks_from_a_video(data_root, tmp_path):
    frames = [Path(data_root) / HOUSE / f"house.{k:03d}.pgm" for k in range(7)]
    if not all(f.is_file() for f in frames):
        missing("no Model House images (python -m datasets fetch house --images)")
    video = tmp_path / "house.mp4"
    encode(frames, video)
    cache = tmp_path / "cache"
    seq = make_tracks(video, Options(step=2, max_frames=3), cache)
    kept = ["frame_00000.png", "frame_00002.png", "frame_00004.png"]
    assert seq.meta["frame_names"] == kept and seq.frames == 3
    image_dir = Path(seq.meta["image_dir"])
    assert image_dir.parent == Path(seq.meta["cache"]) and sorted(
        p.name for p in image_dir.iterdir()) == kept
    assert seq.points >= 100 and (seq.observed().sum(axis=0) == 3).all()
    complete_only(cache)


# --------------------------------------------------------------------------- bad input
def _image(path: Path, size=(160, 120), seed=0):
    from PIL import Image

    rng = np.random.default_rng(seed)
    Image.fromarray(rng.integers(0, 256, (size[1], size[0]), dtype=np.uint8)).save(path)


def _empty(folder: Path) -> Path:
    folder.mkdir()
    (folder / "README.txt").write_text("frames go here\n")
    (folder / "cameras.txt").write_text("1 0 0\n")
    return folder


def _undecodable(folder: Path) -> Path:
    folder.mkdir()
    for k in range(2):
        _image(folder / f"f{k}.png", seed=k)
    (folder / "f2.png").write_bytes(b"not a png at all\n")
    return folder


def _sizes(folder: Path) -> Path:
    folder.mkdir()
    _image(folder / "a.png")
    _image(folder / "b.png", size=(120, 160))
    _image(folder / "c.png")
    return folder


def _bad_video(folder: Path) -> Path:
    folder.mkdir()
    (folder / "clip.mp4").write_bytes(np.random.default_rng(0).bytes(5000))
    return folder / "clip.mp4"


def _unrelated(folder: Path) -> Path:
    folder.mkdir()
    for k in range(3):  # independent noise: nothing to match
        _image(folder / f"n{k}.png", size=(200, 150), seed=10 + k)
    return folder


@pytest.mark.parametrize("make, words", [
    (_empty, "no image files (valid: .pgm"),
    (_undecodable, "f2.png: not a readable image"),
    (_sizes, "b.png: 120 x 160 pixels, but"),
    (_bad_video, "clip.mp4: cannot be decoded as a video"),
    (_unrelated, "no pair of its 3 frames has geometrically verified matches"),
], ids=["empty-folder", "undecodable-image", "different-sizes", "undecodable-video",
        "no-verified-pairs"])
def test_bad_input_is_one_line_exit_2_and_leaves_nothing(make, words, tmp_path):
    source = make(tmp_path / "in")
    cache = tmp_path / "cache"
    r = run_tracks(source, "--out", tmp_path / "seq.npz", cache=cache)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and words in lines[0], r.stderr
    assert not (tmp_path / "seq.npz").exists()
    complete_only(cache)
    if make is not _unrelated:  # nothing was made at all
        assert not cache.exists() or not any(cache.iterdir())


def test_bad_options_are_config_errors(tmp_path):
    from bench.types import ConfigError

    for bad, words in ((Options(matching="vocab"), "valid: sequential, exhaustive"),
                       (Options(min_views=1), "min_views=1; expected an integer >= 2"),
                       (Options(max_px=0.0), "max_px=0.0")):
        with pytest.raises(ConfigError, match=words):
            make_tracks(tmp_path, bad, tmp_path / "cache")


def test_progress_is_shown_for_extraction_and_matching(tmp_path, capsys):
    source = _unrelated(tmp_path / "in")
    with pytest.raises(InputError, match="no pair of its 3 frames"):
        make_tracks(source, Options(), tmp_path / "cache", progress=True)
    err = capsys.readouterr().err
    # a bar per stage, with its total; tqdm may skip drawing the last count when it comes
    # within its refresh interval, so the count reached is not asserted
    assert re.search(r"extract: +\d+%\|.*\| \d/3 ", err), err
    assert re.search(r"match: +\d+%\|.*\| \d/2 ", err), err
