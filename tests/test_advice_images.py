"""The advice on image sequences with camera truth: the Model House images, and a video made
from them, recommend a model that is best or equivalent by the truth (docs/advice.md)."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from datasets.imagescenes import SCENES, track_quality
from datasets.vgg import metric_cameras
from needs import missing
from reports.advice import evidence
from test_images import encode

HOUSE = SCENES["house_images"]
GOOD = ("best", "equivalent")


def advise(tmp_path: Path, cache: Path, *dataset: str) -> Path:
    run = tmp_path / "advice"
    proc = subprocess.run([sys.executable, "-m", "bench", "suite=advise", *dataset,
                           f"dataset.cache={cache}", f"hydra.run.dir={run}", "progress=false"],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    return run


def house_frames(data_root: str) -> list[Path]:
    frames = sorted((Path(data_root) / HOUSE.images).glob("house.*.pgm"))
    if len(frames) != 10:
        missing(f"no Model House images under {data_root} (python -m datasets fetch house "
                "--images)")
    return frames


@pytest.mark.recorded
def test_the_advice_on_the_house_images_holds_by_the_truth(data_root, tracks_cache, tmp_path):
    house_frames(data_root)
    run = advise(tmp_path, tracks_cache, "dataset=house_images")
    table = pd.read_csv(run / "advice.csv")
    chosen = table[table["recommended"]]
    assert len(chosen) == 1 and chosen["truth_verdict"].iloc[0] in GOOD, table
    assert "(the advice holds)" in (run / "advice.md").read_text()


@pytest.mark.recorded
@pytest.mark.slow
def test_the_advice_on_a_video_of_the_house_holds_by_the_truth(data_root, tracks_cache,
                                                               tmp_path):
    """The video's tracks have no truth of their own: the test triangulates them with the
    house's true cameras (its frames are the ten images, in order) and ranks the methods'
    saved shapes against those points as the advice ranks them against COLMAP's."""
    frames = house_frames(data_root)
    video = tmp_path / "house.mp4"
    encode(frames, video)
    run = advise(tmp_path, tracks_cache, "dataset=images", f"dataset.path={video}")
    table = pd.read_csv(run / "advice.csv")
    chosen = table.loc[table["recommended"], "method"].tolist()
    assert len(chosen) == 1, table
    with np.load(run / "reference.npz") as f:
        tracks = f["tracks"]  # the tracks COLMAP placed: those the methods ran on
    shift = np.array([[1.0, 0, HOUSE.shift], [0, 1.0, HOUSE.shift], [0, 0, 1.0]])
    P = shift @ HOUSE.cameras(Path(data_root), [f.name for f in frames])
    points, quality = track_quality(P, tracks)
    assert quality["within_1px"] > 0.9, quality  # the video's tracks are the house's
    seen = ~np.isnan(tracks[..., 0])
    points = metric_cameras(P, points, seen, [f.name for f in frames], video)[3]
    shapes = {}
    for m in table["method"]:  # a method that failed saved nothing
        saved = run / "reconstructions" / f"{m}-0.npz"
        if saved.is_file():
            with np.load(saved) as f:
                shapes[m] = f["rec_points3d"]
        else:
            shapes[m] = None
    by_truth = evidence.distances(points, shapes)
    assert by_truth[chosen[0]][1] in ("closest", "equivalent"), by_truth
