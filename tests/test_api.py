"""bench.api: the harness from Python gives the command line's numbers and errors, again and
again in one process."""
from __future__ import annotations

import subprocess
import sys

import pandas as pd
import pytest
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra

from bench import api
from bench.records import TIMINGS
from bench.types import ConfigError
from reports.compare import comparison_markdown
from reports.results import load_results

TIMING = list(TIMINGS)  # measurements of the moment, not results
CELL = {"method": "para", "dataset": "lateral", "trials": 4, "seed": 3,
        "dataset.noise": 2.0}


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "bench", *args, "progress=false"],
                          capture_output=True, text=True, timeout=300, cwd=cwd)


def _untimed(df: pd.DataFrame) -> pd.DataFrame:
    return df.drop(columns=TIMING).reset_index(drop=True)


def test_run_twice_gives_the_command_lines_table(tmp_path):
    args = [api.override(k, v) for k, v in CELL.items()]
    r = _cli(*args, f"hydra.run.dir={tmp_path / 'cli'}")
    assert r.returncode == 0, r.stderr
    cli = load_results(tmp_path / "cli")
    first = api.run(**CELL, write=False, progress=False)
    second = api.run(**CELL, progress=False, **{"hydra.run.dir": str(tmp_path / "api")})
    assert len(cli) == 4
    pd.testing.assert_frame_equal(_untimed(first), _untimed(cli))
    pd.testing.assert_frame_equal(_untimed(second), _untimed(cli))
    assert second.attrs["folder"] == str((tmp_path / "api").absolute())
    assert (tmp_path / "api" / "report.html").is_file() and first.attrs["folder"] is None


def test_run_leaves_no_hydra_state_and_keeps_the_callers(tmp_path):
    api.run(method="weak", dataset="lateral", trials=1, write=False, progress=False)
    assert not GlobalHydra.instance().is_initialized()
    with initialize_config_module("bench.conf", version_base="1.3"):
        df = api.run(method="weak", dataset="lateral", trials=1, write=False, progress=False)
        assert GlobalHydra.instance().is_initialized()  # the caller's, still usable
        assert compose(config_name="config", overrides=["trials=7"]).trials == 7
    assert list(df["method"]) == ["weak"]


@pytest.mark.parametrize("overrides", [
    {"method": "nope"},
    {"method": "weak", "dataset": "lateral", "trials": "many"},
    {"method": "weak", "dataset": "christy", "dataset.D": -1},
    {"method": "weak", "dataset": "lateral", "no_such_key": 1},
])
def test_bad_arguments_raise_the_command_lines_one_line_error(overrides, tmp_path):
    r = _cli(*(api.override(k, v) for k, v in overrides.items()),
             f"hydra.run.dir={tmp_path / 'cli'}")
    assert r.returncode == 2
    line = r.stderr.strip().splitlines()[-1]
    assert line.startswith("error: ")
    with pytest.raises(ConfigError) as caught:
        api.run(write=False, progress=False, **overrides)
    assert str(caught.value) == line[len("error: "):]
    assert not (tmp_path / "cli").exists()


def test_compare_is_the_command_lines_comparison(tmp_path):
    sweep = tmp_path / "sweep"
    r = _cli("-m", "method=weak,para", "dataset=lateral", "trials=6",
             f"hydra.sweep.dir={sweep}")
    assert r.returncode == 0, r.stderr
    shown = subprocess.run([sys.executable, "-m", "reports", "compare", str(sweep), "--a",
                            "weak", "--b", "para"], capture_output=True, text=True, timeout=120)
    table = api.compare(load_results(sweep), "weak", "para")
    assert list(table["dataset"]) == ["lateral"] and table["pairs"].iloc[0] == 6
    assert shown.stdout == comparison_markdown(table, "weak", "para", "shape_rms_mirror",
                                               0.005) + "\n"
