"""The benchmark command runs and writes its table and plot (no timing is asserted)."""
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow


def test_perf_command_writes_table_and_plot(tmp_path):
    r = subprocess.run([sys.executable, "-m", "bench.perf", "--sizes", "11x50,40x300",
                        "--repeats", "1", "--out", str(tmp_path)], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    table = (tmp_path / "perf.md").read_text()
    for name in ("orthographic", "weak", "para", "symmetric", "affine_iterative", "colmap",
                 "pass", "svd", "numpy", "Runner overhead"):
        assert name in table, name
    assert (tmp_path / "perf.png").stat().st_size > 1000
