"""The vgg-pba scenes (datasets/pba.py): counts, image truth, the cross-check of its House
and Merton_1 against the VGG loaders, configs, and malformed files."""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from hydra.utils import instantiate
from omegaconf import OmegaConf

from bench.types import ConfigError, InputError
from datasets.pba import PbaScene, load_pba
from datasets.projection import project
from datasets.recorded import House, Merton

REPO = Path(__file__).resolve().parents[1]
CONF = REPO / "bench" / "conf" / "dataset"
SCENES = sorted(p.stem for p in CONF.glob("*.yaml")
                if OmegaConf.load(p).get("_target_") == "datasets.pba.PbaScene")


def scene(name: str, root: str, **params) -> PbaScene:
    """The scene of bench/conf/dataset/<name>.yaml under `root`, its parameters updated."""
    cfg = OmegaConf.load(CONF / f"{name}.yaml")
    cfg.root = root
    return instantiate(OmegaConf.merge(cfg, params), _convert_="all")


def pba_house(root):
    return PbaScene(root, "vgg-pba/House", label="house", file="house.mat",
                    image_size=(768, 576), min_views=1)


def pba_merton1(root):
    return PbaScene(root, "vgg-pba/Merton_1", label="merton", file="merton_1.mat", min_views=1)


@pytest.mark.recorded
@pytest.mark.parametrize("name, shape, observed, centre", [
    ("wadham", (5, 1331, 2), 0.454, (512, 384)),
    ("corridor", (11, 737, 2), 0.498, (256, 256)),
    ("library", (3, 667, 2), 0.708, (512, 384)),
    ("merton2", (3, 475, 2), 0.784, (512, 384)),
    ("merton3", (3, 566, 2), 0.747, (512, 384)),  # 9 of the 575 points seen once
])
def test_counts_and_image_truth(data_root, name, shape, observed, centre):
    seq = scene(name, data_root, f=None).sequence(None)
    assert seq.tracks.shape == shape and seq.truth.images.shape == shape
    assert seq.observed().mean() == pytest.approx(observed, abs=5e-4)
    assert seq.truth.points is None and seq.K is None
    assert tuple(seq.principal_point) == centre
    # the same numbers from the raw file: W's rows 2m (x) seen where non-zero, the points
    # seen in at least min_views = 2 frames kept; the centre of the config's image_size
    cfg = OmegaConf.load(CONF / f"{name}.yaml")
    seen = scipy.io.loadmat(Path(data_root) / cfg.folder / cfg.file)["W"][0::2] != 0
    kept = seen[:, seen.sum(axis=0) >= cfg.min_views]
    assert kept.shape == shape[:2] and kept.mean() == pytest.approx(observed, abs=5e-4)
    assert tuple(np.array(cfg.image_size) / 2) == centre
    assert np.isfinite(seq.truth.images).all()
    # the noise of the tracks about the true images: a few tenths of a pixel
    d = (seq.tracks - seq.truth.images)[seq.observed()]
    assert 0.1 < math.sqrt((d**2).mean()) < 0.45
    K = scene(name, data_root, f=1000.0).sequence(None).K
    assert K[0, 0] == K[1, 1] == 1000.0 and tuple(K[:2, 2]) == centre


@pytest.mark.recorded
@pytest.mark.parametrize("pba, vgg", [
    (pba_house, lambda root: House(root, frames=None, complete=False, min_views=1)),
    (pba_merton1, lambda root: Merton(root, min_views=1)),
])
def test_same_files_as_the_vgg_loaders(data_root, pba, vgg):
    ours, theirs = pba(data_root).sequence(None), vgg(data_root).sequence(None)
    assert np.array_equal(ours.observed(), theirs.observed())
    assert np.array_equal(ours.tracks, theirs.tracks, equal_nan=True)  # bit for bit
    tr = theirs.truth  # M_true: the VGG cameras' images of the VGG points, unseen entries too
    images = project(tr.points, tr.R, tr.t, theirs.K)
    assert np.abs(images - ours.truth.images).max() < 1e-9


@pytest.mark.recorded
@pytest.mark.parametrize("name, shape, f", [("wadham", (5, 1331, 2), 1100.0),
                                            ("corridor", (11, 737, 2), 800.0),
                                            ("library", (3, 667, 2), 1100.0),
                                            ("merton2", (3, 475, 2), 1100.0),
                                            ("merton3", (3, 566, 2), 1100.0)])
def test_yaml_configs_instantiate(data_root, name, shape, f):
    cfg = OmegaConf.load(CONF / f"{name}.yaml")
    cfg.root = data_root
    seq = instantiate(cfg, _convert_="all").sequence(None)
    assert seq.tracks.shape == shape and seq.K[0, 0] == f


@pytest.mark.parametrize("kwargs, match", [
    (dict(f=-3.0), "f=-3.0; expected an assumed focal length"),
    (dict(f="big"), "f='big'"),
    (dict(image_size=[1024]), r"image_size=\[1024\]; expected \[width, height\]"),
    (dict(image_size=[0, 5]), "expected positive"),
])
def test_bad_parameters(tmp_path, kwargs, match):
    _write(tmp_path / "vgg-pba" / "Wadham" / "wadham.mat", *_arrays())
    with pytest.raises(ConfigError, match=match):
        scene("wadham", str(tmp_path), **kwargs).sequence(None)


def _arrays(F=3, N=6):
    rng = np.random.default_rng(0)
    M_true = rng.uniform(0, 500, (2 * F, N))
    W = np.ones((2 * F, N), dtype=np.uint8)
    W[0:2, 0] = 0
    M = np.where(W == 1, M_true + 0.1, np.nan)
    return M, W, M_true


def _write(path: Path, M, W, M_true):
    path.parent.mkdir(parents=True, exist_ok=True)
    scipy.io.savemat(path, {"M": M, "W": W, "M_true": M_true})


def test_load_from_a_written_file(tmp_path):
    M, W, M_true = _arrays()
    _write(tmp_path / "s.mat", M, W, M_true)
    seq = load_pba(tmp_path / "s.mat", "s")
    assert seq.tracks.shape == (3, 6, 2) and np.isnan(seq.tracks[0, 0]).all()
    assert seq.tracks[1, 2, 1] == M[3, 2] and seq.truth.images[0, 0, 1] == M_true[1, 0]


@pytest.mark.parametrize("change, match", [
    (lambda M, W, T: (M, W[:5], T[:5]), "W has 5 rows; expected two"),
    (lambda M, W, T: (M, np.r_[W[:1] * 0, W[1:]], T), "W marks x seen and y unseen"),
    (lambda M, W, T: (M[:, :4], W, T), r"M: expected shape \(6, 6\) \(as W\), found \(6, 4\)"),
    (lambda M, W, T: (np.where(W == 1, np.inf, M), W, T), "M .where W is 1.: contains inf"),
    (lambda M, W, T: (M, W, T[:, :2]), r"M_true: expected shape \(\?, \?\)|M_true: expected"),
])
def test_malformed_files_are_refused(tmp_path, change, match):
    _write(tmp_path / "s.mat", *change(*_arrays()))
    with pytest.raises(InputError, match=match) as err:
        load_pba(tmp_path / "s.mat", "s")
    assert str(tmp_path / "s.mat") in str(err.value) and "\n" not in str(err.value)


def test_not_a_mat_file_and_missing_variable(tmp_path):
    (tmp_path / "junk.mat").write_bytes(b"not a matlab file at all" * 10)
    with pytest.raises(InputError, match="junk.mat: not a readable MATLAB .mat file"):
        load_pba(tmp_path / "junk.mat", "s")
    M, W, _ = _arrays()
    scipy.io.savemat(tmp_path / "nov.mat", {"M": M, "W": W})
    with pytest.raises(InputError, match="nov.mat: no variable 'M_true'"):
        load_pba(tmp_path / "nov.mat", "s")


def test_missing_scene_exits_2_naming_the_fetch_command(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "bench", "dataset=wadham",
                           f"data_root={tmp_path}", f"out_root={tmp_path / 'out'}"],
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    last = proc.stderr.strip().splitlines()[-1]
    assert "python -m datasets fetch wadham" in last


@pytest.mark.parametrize("name", sorted(SCENES))
def test_missing_scene_names_its_own_fetch_command(tmp_path, name):
    with pytest.raises(ConfigError, match=f"fetch it with `python -m datasets fetch {name}`"):
        scene(name, str(tmp_path)).sequence(None)
    cfg = OmegaConf.load(CONF / f"{name}.yaml")
    folder, file = cfg.folder, cfg.file
    (tmp_path / folder).mkdir(parents=True)  # the folder without its file
    with pytest.raises(ConfigError, match=f"{file}; fetch it with .*fetch {name}`"):
        scene(name, str(tmp_path)).sequence(None)
