"""A suite and a sweep resolve every cell's method and dataset before running any, with the
command line's hydra.searchpath: a method of one's own from a searchpath folder runs beside
the built-in ones, and a cell that cannot run (an unknown name, a `_target_` that cannot be
imported) stops the command before the first cell, in one line naming every such cell."""
import pandas as pd
import pytest
from hydra import compose, initialize_config_module
from test_sweeps import bench

from bench.app import check_cells
from bench.kernel import suite_cells
from bench.types import ConfigError

# A method of one's own, outside the project: weak with its depth stretched.
STRETCH = """
from dataclasses import dataclass

import numpy as np

from methods.weak import Weak


@dataclass
class Stretch(Weak):
    factor: float = 1.0

    def reconstruct(self, sequence):
        rec = super().reconstruct(sequence)
        rec.points = rec.points * np.array([1.0, 1.0, self.factor])
        return rec
"""
TINY = """
name: tiny
trials: 2
blocks:
  - methods: [{methods}]
    datasets: [approach, lateral]
"""
RECORDED_DATASETS = 9  # suite=recorded's first block: bench/conf/suite/recorded.yaml


@pytest.fixture
def own(tmp_path, monkeypatch):
    """tmp_path with stretch.py and conf/method/stretch.yaml (and a method whose module does
    not exist); the hydra.searchpath override that adds conf/."""
    (tmp_path / "stretch.py").write_text(STRETCH)
    method = tmp_path / "conf" / "method"
    method.mkdir(parents=True)
    (method / "stretch.yaml").write_text("_target_: stretch.Stretch\nfactor: 1.03\n")
    (method / "ghost.yaml").write_text("_target_: ghost_module.Ghost\n")
    monkeypatch.syspath_prepend(str(tmp_path))  # as `python -m bench` run from tmp_path
    return f"hydra.searchpath=[file://{tmp_path / 'conf'}]"


def recorded_cells(searchpath, methods):
    with initialize_config_module(config_module="bench.conf", version_base="1.3"):
        suite = compose(config_name="config", overrides=[
            searchpath, "suite=recorded", f"suite.blocks.0.methods=[{methods}]"]).suite
        return suite_cells(suite)


def resolve(cells, overrides):
    with initialize_config_module(config_module="bench.conf", version_base="1.3"):
        check_cells(cells, overrides, "recorded")


def test_suite_recorded_resolves_a_searchpath_method_beside_the_built_in_ones(own):
    cells = recorded_cells(own, "colmap,weak,stretch")
    assert sum(c[0][0] == "method=stretch" for c in cells) == RECORDED_DATASETS
    resolve(cells, [own])  # nothing raised: every cell can run
    # without the search path, stretch is unknown, and each of its cells is named
    with pytest.raises(ConfigError) as info:
        resolve(cells, [])
    text = str(info.value)
    assert text.startswith(f"suite recorded: {RECORDED_DATASETS} of {len(cells)} cells cannot "
                           "run, so none ran: unknown method 'stretch'; valid: ")
    assert "stretch on house, stretch on merton, " in text and "weak on" not in text


def test_every_cell_that_cannot_run_is_named(own):
    cells = recorded_cells(own, "weak,nosuch,ghost")
    with pytest.raises(ConfigError) as info:
        resolve(cells, [own])
    text = str(info.value)
    assert "\n" not in text
    assert text.startswith(f"suite recorded: {2 * RECORDED_DATASETS} of {len(cells)} cells "
                           "cannot run, so none ran: ")
    assert "unknown method 'nosuch'; valid: affine_iterative, colmap, command, ghost, " in text
    assert "(config search path: " in text and own.split("[")[1].rstrip("]") in text
    assert ("method ghost: cannot import module 'ghost_module' (_target_ "
            "ghost_module.Ghost): Python looked in ") in text
    assert text.count(" on house") == 2 and "weak on" not in text


def test_a_searchpath_method_runs_in_a_suite(tmp_path, own):
    (tmp_path / "conf" / "suite").mkdir()
    (tmp_path / "conf" / "suite" / "tiny.yaml").write_text(TINY.format(methods="weak, stretch"))
    r = bench(tmp_path, "suite=tiny", own)
    assert r.returncode == 0, r.stderr[-3000:]
    (folder,) = (tmp_path / "out" / "runs").iterdir()
    df = pd.read_csv(folder / "results.csv")
    assert set(zip(df["method"], df["dataset"], df["status"])) == {
        (m, d, "ok") for m in ("weak", "stretch") for d in ("approach", "lateral")}
    # the same trials with the depth stretched by the YAML's 3%: stretch's own code ran
    pivot = df.pivot_table(index=["dataset", "trial"], columns="method",
                           values="shape_rms_mirror")
    assert (pivot["stretch"] != pivot["weak"]).all()


def test_an_unknown_method_stops_a_suite_before_its_first_cell(tmp_path, own):
    (tmp_path / "conf" / "suite").mkdir()
    (tmp_path / "conf" / "suite" / "tiny.yaml").write_text(
        TINY.format(methods="weak, stretch, nosuch"))
    r = bench(tmp_path, "suite=tiny", own)
    assert r.returncode == 2
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith(
        "error: suite tiny: 2 of 6 cells cannot run, so none ran: unknown method 'nosuch'; "
        "valid: affine_iterative, colmap, command, ghost, orthographic, para, stretch, "
        "symmetric, weak (config search path: ")
    assert line.endswith(f"file://{tmp_path / 'conf'}): nosuch on approach, nosuch on lateral")
    assert not any((tmp_path / "out").rglob("results.csv"))  # weak's and stretch's too


def test_a_sweep_names_an_unknown_method_and_the_search_path_before_any_job(tmp_path, own):
    r = bench(tmp_path, "-m", own, "method=weak,stretch,nosuch", "dataset=approach", "trials=2")
    assert r.returncode == 2
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith("error: the sweep cannot run: unknown method 'nosuch'; valid: "
                           "affine_iterative, colmap, command, ghost, orthographic, para, "
                           "stretch, symmetric, weak (config search path: ")
    assert line.endswith(f"file://{tmp_path / 'conf'})")
    assert not any((tmp_path / "out").rglob("results.csv"))


def test_one_cell_whose_module_does_not_import_says_where_python_looked(tmp_path, own):
    r = bench(tmp_path, own, "method=ghost", "dataset=approach", "trials=2")
    assert r.returncode == 2
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith("error: cannot import module 'ghost_module' (_target_ "
                           f"ghost_module.Ghost): Python looked in {tmp_path}, ")
    assert line.endswith("the installed packages; run from the folder that holds "
                         "ghost_module.py (or its package), or add that folder to PYTHONPATH")
    assert not (tmp_path / "out" / "runs").exists() or not any(
        (tmp_path / "out" / "runs").iterdir())
