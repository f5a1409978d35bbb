"""Hopkins 155 (datasets/hopkins.py), CMU house (datasets/cmu.py) and its real-data table."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.io
from hydra.utils import instantiate
from omegaconf import OmegaConf

from bench.kernel import CATEGORIES
from bench.records import ResultsFile
from bench.runner import run_cell
from bench.types import ConfigError, InputError, unmet_camera
from datasets.cmu import CmuHouse
from datasets.hopkins import Hopkins, category, load_group, sequences
from methods.para import Para
from methods.weak import Weak
from reports.leaderboard.hopkins import hopkins_table
from reports.results import load_results

CONF = Path(__file__).resolve().parents[1] / "bench" / "conf" / "dataset"


@pytest.mark.recorded
def test_one_motion_group(data_root):
    seq = Hopkins(data_root, sequence="1R2RC", body=0).sequence(None)
    # 1R2RC: 29 frames, 459 points in groups of 89, 121 and 249 (labels 1, 2, 3)
    assert seq.tracks.shape == (29, 89, 2) and seq.complete()
    assert seq.K is None and tuple(seq.principal_point) == (320.0, 240.0)
    raw = scipy.io.loadmat(f"{data_root}/hopkins155/1R2RC/1R2RC_truth.mat")
    y, s = raw["y"], raw["s"].ravel()
    third = np.flatnonzero(s == 3)
    group = Hopkins(data_root, sequence="1R2RC", body=2).sequence(None)
    assert group.points == 249
    assert group.tracks[5, 7, 1] == y[1, third[7], 5] / y[2, third[7], 5]
    with_f = Hopkins(data_root, sequence="1R2RC", body=0, f=700.0).sequence(None)
    assert with_f.K[0, 0] == 700.0 and tuple(with_f.K[:2, 2]) == (320.0, 240.0)


@pytest.mark.recorded
def test_k_methods_skip_saying_the_focal_length_is_unknown(data_root):
    seq = Hopkins(data_root).sequence(None)
    reason = unmet_camera(Para(), seq)
    assert "focal length is unknown" in reason and "dataset.f=PX" in reason
    assert unmet_camera(Weak(), seq) is None


@pytest.mark.recorded
def test_sequences_and_categories(data_root):
    names = sequences(data_root)
    assert len(names) == 51 and not [n for n in names if "_g" in n]
    counts = pd.Series([category(n) for n in names]).value_counts().to_dict()
    # README.txt: 26 checkerboard, 17 traffic and 7 articulated sequences of their own
    # (the rest of the 155 are sub-sequences), plus dancing
    assert counts == {"checkerboard": 26, "traffic": 17, "articulated": 8}
    assert set(counts) == set(CATEGORIES)


@pytest.mark.recorded
def test_the_category_travels_with_the_results(data_root, tmp_path):
    from hydra import compose, initialize_config_module

    with initialize_config_module(config_module="bench.conf", version_base=None):
        cfg = compose("config", ["method=weak", "dataset=hopkins", "dataset.sequence=cars1",
                                 f"data_root={data_root}", "progress=false"])
    run_cell(cfg, "weak", "hopkins", ResultsFile(tmp_path / "results.csv"), tmp_path, None)
    rows = load_results(tmp_path)
    assert json.loads(rows["run_params"].iloc[0])["category"] == "traffic"
    t = hopkins_table(rows).set_index("category")
    assert t["groups"].tolist() == [0, 1, 0, 1]  # checkerboard, traffic, articulated, all


@pytest.mark.recorded
@pytest.mark.parametrize("kwargs, match", [
    (dict(sequence="1R2RC_g12"), "sub-sequences.*use sequence=1R2RC with dataset.body"),
    (dict(sequence="nope"), "unknown sequence 'nope'; valid: 1R2RC, 1R2RCR"),
    (dict(sequence="../rotdino"), "unknown sequence"),
    (dict(body=3), "body=3; 1R2RC has 3 motion groups: body 0..2"),
    (dict(body=-1), "body=-1"),
    (dict(f=0), "f=0"),
])
def test_bad_parameters(data_root, kwargs, match):
    with pytest.raises(ConfigError, match=match):
        Hopkins(data_root, **kwargs).sequence(None)


def _write(path, **change):
    arrays = dict(y=np.ones((3, 6, 4)), s=np.array([[1], [1], [2], [2], [2], [2]]),
                  width=np.array([[640]]), height=np.array([[480]]))
    arrays.update(change)
    scipy.io.savemat(path, arrays)


@pytest.mark.parametrize("change, match", [
    (dict(s=np.array([[1], [3], [3], [3], [3], [3]])), "expected group labels 1, 2, ..., found"),
    (dict(y=np.ones((2, 6, 4))), r"y: expected shape \(3, \?, \?\)"),
    (dict(y=-np.ones((3, 6, 4))), "homogeneous coordinate must be positive"),
    (dict(s=np.ones((5, 1))), r"s: expected shape \(6, 1\)"),
])
def test_malformed_truth_files(tmp_path, change, match):
    _write(tmp_path / "t.mat", **change)
    with pytest.raises(InputError, match=match) as err:
        load_group(tmp_path / "t.mat", 0, None, "t")
    assert str(tmp_path / "t.mat") in str(err.value)


@pytest.mark.recorded
def test_cmu_house(data_root):
    seq = CmuHouse(data_root).sequence(None)
    assert seq.tracks.shape == (101, 215, 2) and seq.complete()
    assert seq.K is None and tuple(seq.principal_point) == (256.0, 240.0)
    with open(f"{data_root}/cmu-house/PointViewMatrix.txt") as fh:
        first = [float(v) for v in fh.readline().split()]
    assert seq.tracks[0, :, 0].tolist() == first
    cfg = OmegaConf.load(CONF / "cmu_house.yaml")
    cfg.root = data_root
    assert instantiate(cfg, _convert_="all").sequence(None).points == 215


@pytest.mark.recorded
def test_hopkins_yaml(data_root):
    cfg = OmegaConf.load(CONF / "hopkins.yaml")
    cfg.root = data_root
    assert instantiate(cfg, _convert_="all").sequence(None).tracks.shape == (29, 89, 2)


# --------------------------------------------------------------------------- tables
def _rows(cells):
    rows = []
    for method, dataset, params, status, scores in cells:
        run = {"category": category(params["sequence"])} if "sequence" in params else {}
        rows.append(dict(method=method, dataset=dataset, status=status,
                         dataset_params=json.dumps(params), run_params=json.dumps(run),
                         points=10.0,
                         shape_rms_mirror=scores.get("shape"), truth_px=scores.get("truth"),
                         fit_px=scores.get("fit")))
    return pd.DataFrame(rows).astype({"shape_rms_mirror": float, "truth_px": float,
                                      "fit_px": float})


def test_hopkins_table_medians_per_category():
    cells = []
    for seqname, body, fits in (("1R2RC", 0, (1.0, 2.0)), ("1R2RC", 1, (3.0, 4.0)),
                                ("cars1", 0, (5.0, 6.0)), ("arm", 0, (7.0, None))):
        p = {"sequence": seqname, "body": body}
        cells.append(("weak", "h", p, "ok", {"fit": fits[0]}))
        cells.append(("symmetric", "h", p, "ok" if fits[1] else "failed", {"fit": fits[1]}))
        cells.append(("para", "h", p, "skipped", {}))
    t = hopkins_table(_rows(cells)).set_index("category")
    assert t.loc["checkerboard", "groups"] == 2 and t.loc["checkerboard", "weak"] == 2.0
    assert t.loc["traffic", "symmetric"] == 6.0
    assert t.loc["articulated", "symmetric"] == np.inf  # its one group failed
    assert t.loc["all", "weak"] == 4.0 and t.loc["all", "symmetric"] == 5.0  # 2, 4, 6, inf
    assert np.isnan(t.loc["all", "para"])


def test_suites_cover_every_group_and_recorded_sequence():
    from bench.kernel import suite_cells

    suites = CONF.parent / "suite"
    cells = suite_cells(OmegaConf.load(suites / "hopkins155.yaml"))
    groups = {tuple(o for o in c[0] if o.startswith("dataset.")) for c in cells}
    assert len(groups) == 15 * 2 + 35 * 3 + 5  # 2-, 3- and 5-group sequences
    assert not [g for g in groups if "_g" in g[0]] and all(c[2] for c in cells)
    cells = suite_cells(OmegaConf.load(suites / "recorded.yaml"))
    datasets = {c[0][1] for c in cells}
    assert datasets == {f"dataset={d}" for d in (
        "house", "merton", "dino", "wadham", "corridor", "library", "merton2", "merton3",
        "cmu_house", "house_images", "merton_images", "temple_images", "dinoring_images",
        "rotdino_images")}
    assert {c[0][0] for c in cells} >= {"method=colmap", "method=symmetric"}


def test_cmu_house_missing_names_its_fetch_command(tmp_path):
    with pytest.raises(ConfigError, match="fetch it with `python -m datasets fetch cmu_house`"):
        CmuHouse(str(tmp_path)).sequence(None)
