"""Determinism: the same config gives the same results.csv (apart from timings) in two
processes, for a single run and for a multirun, and whichever launcher runs the cells."""
from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from helpers import bench, table

pytestmark = pytest.mark.slow


def run(cwd: Path, *args: str) -> None:
    proc = bench(cwd, *args)
    assert proc.returncode == 0, proc.stderr[-2000:]


def cell_tables(sweep: Path) -> dict[str, pd.DataFrame]:
    """{cell folder name: its table} of a multirun folder."""
    return {p.parent.name: table(p) for p in sorted(sweep.glob("*/results.csv"))}


def test_single_run_twice(tmp_path):
    for name in ("a", "b"):
        run(tmp_path, "method=weak", "dataset=approach", "trials=4",
            f"hydra.run.dir={tmp_path / name}")
    a, b = table(tmp_path / "a" / "results.csv"), table(tmp_path / "b" / "results.csv")
    assert len(a) == 4 and (a["status"] == "ok").all()
    pd.testing.assert_frame_equal(a, b)


def test_multirun_twice_with_two_launchers(tmp_path):
    """The four cells once with Hydra's basic launcher (one process, cells in turn), once
    with the joblib launcher (cells in two worker processes)."""
    sweep = ["-m", "method=weak,para", "dataset=approach,lateral", "trials=3",
             "dataset.frames=5", "dataset.points=10"]
    run(tmp_path, *sweep, f"hydra.sweep.dir={tmp_path / 'basic'}")
    run(tmp_path, *sweep, "hydra/launcher=joblib", "hydra.launcher.n_jobs=2",
        f"hydra.sweep.dir={tmp_path / 'joblib'}")
    first, second = cell_tables(tmp_path / "basic"), cell_tables(tmp_path / "joblib")
    assert len(first) == 4
    assert first.keys() == second.keys()
    for cell in first:
        assert (first[cell]["status"] == "ok").all(), cell
        pd.testing.assert_frame_equal(first[cell], second[cell], obj=cell)
