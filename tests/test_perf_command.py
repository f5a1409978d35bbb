"""The benchmark command runs and writes its table and plot (no timing is asserted)."""
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow


def table_rows(text: str) -> dict[tuple[str, str], dict[str, str]]:
    """The rows of perf.md's method table by (size, what), as {column: text}."""
    lines = [ln for ln in text.splitlines() if ln.startswith("| ")]
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    rows = {}
    for ln in lines[1:]:
        cells = [c.strip() for c in ln.strip("|").split("|")]
        if len(cells) == len(header) and cells[0] != "target":
            row = dict(zip(header, cells))
            rows[row["size (M x N)"], row["what"]] = row
    return rows


def test_perf_command_writes_table_and_plot(tmp_path):
    r = subprocess.run([sys.executable, "-m", "bench.perf", "--sizes", "11x50,40x300",
                        "--repeats", "1", "--cold-trials", "5", "--main-job", "1",
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    table = (tmp_path / "perf.md").read_text()
    for name in ("orthographic", "weak", "para", "symmetric", "affine_iterative", "colmap",
                 "pass", "svd", "numpy", "Runner overhead", "cold / pass", "Main job",
                 "Harness per suite cell", "harness CPU seconds per suite cell"):
        assert name in table, name
    rows = table_rows(table)
    # the cold figures come from the command line: a number for every method but colmap
    for size in ("11x50", "40x300"):
        for name in ("orthographic", "weak", "para", "symmetric", "affine_iterative"):
            assert float(rows[size, name]["cold seconds"]) > 0, (size, name)
    assert rows["11x50", "colmap"]["cold seconds"] == ""
    assert "cold median trial / svd at 11x50" in table
    assert (tmp_path / "perf.png").stat().st_size > 1000
    assert not list(tmp_path.glob("*.npz"))  # the cold runs' sequence files are removed


def test_perf_main_job_alone(tmp_path):
    r = subprocess.run([sys.executable, "-m", "bench.perf", "--sizes", "none", "--main-job",
                        "2", "--out", str(tmp_path)], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    table = (tmp_path / "perf.md").read_text()
    assert "wall seconds of 2 runs" in table
    assert "main job wall / import-only wall (medians of 2)" in table
    assert 'Each followed by `python -c "import hydra, numpy, pandas, matplotlib.pyplot"`' in table
    assert not (tmp_path / "perf.png").exists()


# A `weak` that spends BURN seconds of CPU in every call, loaded at start-up
# (sitecustomize) by every process of the suite, shards included.
BURN = 1.0
SPENDING = f"""
import time
import methods.weak

_original = methods.weak.Weak.reconstruct


def _spending(self, sequence):
    start = time.process_time()
    while time.process_time() - start < {BURN}:
        pass
    return _original(self, sequence)


methods.weak.Weak.reconstruct = _spending
"""

SUITE = """
name: mini
trials: 4
blocks:
  - methods: [weak]
    datasets: [approach, christy]
shards: 1
shard: null
"""


def test_a_suites_overhead_counts_the_cpu_of_all_its_processes(tmp_path):
    (tmp_path / "conf" / "suite").mkdir(parents=True)
    (tmp_path / "conf" / "suite" / "mini.yaml").write_text(SUITE)
    (tmp_path / "inject").mkdir()
    (tmp_path / "inject" / "sitecustomize.py").write_text(SPENDING)
    env = {**os.environ, "PYTHONPATH": str(tmp_path / "inject")}
    r = subprocess.run([sys.executable, "-m", "bench.perf", "--sizes", "none", "--suite",
                        "mini", "--suite-args", f"hydra.searchpath=[file://{tmp_path}/conf]",
                        "--shards", "2", "--out", str(tmp_path / "perf")],
                       capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    lines = [ln for ln in (tmp_path / "perf" / "perf.md").read_text().splitlines()
             if ln.startswith("| ")]
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    row = dict(zip(header, (c.strip() for c in lines[1].strip("|").split("|"))))
    cpu, methods = float(row["CPU s"]), float(row["methods s"])
    prepare = float(row["preparation s"])
    assert (row["processes"], row["cells"], row["trials"]) == ("2", "2", "8")
    # 8 calls of `weak` spent BURN s of CPU each in the two shards' processes: counted in
    # the CPU, and in the methods' wall seconds (a call's wall is at least its CPU)
    assert cpu >= 8 * BURN and methods >= 8 * BURN and prepare > 0
    assert float(row["CPU / (methods + preparation)"]) == pytest.approx(
        cpu / (methods + prepare), rel=0.01)
    # the machine's speed beside the wall: the reference call's median, before and after
    speed = [float(v) for v in row["reference call ms (before, after)"].split(",")]
    assert len(speed) == 2 and all(0.001 < v < 100 for v in speed), speed
