"""Shared test set-up: one BLAS thread (many small problems; repeatable timings under load)
and the recorded-data root."""
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

import pytest  # noqa: E402

from bench.types import ConfigError  # noqa: E402
from datasets.fetch import data_root as resolve_root, files, names  # noqa: E402
from datasets.recorded import data_file  # noqa: E402
from needs import missing  # noqa: E402


@pytest.fixture(scope="session")
def data_root() -> str:
    """The recorded-data root: env BENCH_DATA_ROOT, else the per-user cache that `python -m
    datasets fetch all` fills. Unless every dataset's files are there, the test skips (fails
    under CI=true) with the loader's own message, naming the data root and the fetch
    command."""
    try:
        for name in names():
            for entry in files([name]):
                data_file(None, entry.path, name)
    except ConfigError as exc:
        reason = (f"{exc} (these tests need every dataset under the data root "
                  f"{resolve_root()}: python -m datasets fetch all)")
    else:
        return str(resolve_root())
    missing(reason)  # outside the except: the failure is this line, not a chain


#: The small map grid as the tests run it (tests/test_map.py, tests/test_slurm.py).
SMALL_MAP = ["suite=map", "suite.grid=small", "suite.trials=4"]


@pytest.fixture(scope="session")
def small_map(tmp_path_factory):
    """The run folder of the small map grid, run once, unsharded (what it printed in
    stdout.txt beside it)."""
    import subprocess
    import sys

    out = tmp_path_factory.mktemp("small-map")
    r = subprocess.run([sys.executable, "-m", "bench", *SMALL_MAP, "progress=false",
                        f"out_root={out}", f"hydra.run.dir={out / 'run'}"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    (out / "stdout.txt").write_text(r.stdout)
    return out / "run"
