"""Shared test set-up: one BLAS thread (many small problems; repeatable timings under load)
and the recorded-data root."""
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

import pytest  # noqa: E402

from datasets.fetch import data_root as resolve_root  # noqa: E402
from needs import data_missing, need  # noqa: E402


@pytest.fixture(scope="session")
def data_root() -> str:
    """The recorded-data root: env BENCH_DATA_ROOT, else the per-user cache that `python -m
    datasets fetch all` fills. Unless every file of the registry is there with its size and
    SHA-256, the test skips (fails under CI=true), naming the data root and the fetch
    command."""
    need(data_missing())
    return str(resolve_root())


def pytest_collection_modifyitems(items):
    """A test that takes the recorded data is marked `recorded`, so that `-m "not recorded"`
    leaves out exactly the tests that need it."""
    for item in items:
        if "data_root" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.recorded)


@pytest.fixture(scope="session", autouse=True)
def tracks_cache(tmp_path_factory):
    """One cache of image-made tracks for the session and the processes it starts (made
    once, shared; nothing written to the per-user cache)."""
    from datasets.images import CACHE_ENV

    folder = tmp_path_factory.mktemp("tracks-cache")
    previous = os.environ.get(CACHE_ENV)
    os.environ[CACHE_ENV] = str(folder)
    yield folder
    if previous is None:
        del os.environ[CACHE_ENV]
    else:
        os.environ[CACHE_ENV] = previous


#: The small map grid as the tests run it (tests/test_map.py, tests/test_slurm.py).
SMALL_MAP = ["suite=map", "suite.grid=small", "suite.trials=4", "suite.looks=null"]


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


@pytest.fixture(scope="session")
def tracks_cache(tmp_path_factory):
    """One cache of tracks made from images for the session (datasets.images): the Model
    House images' SIFT is extracted and matched once, whichever test comes first."""
    return tmp_path_factory.mktemp("tracks-cache")
