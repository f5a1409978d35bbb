"""Shared test set-up: one BLAS thread (many small problems; repeatable timings under load)
and the recorded-data root."""
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

from bench.types import ConfigError  # noqa: E402
from datasets.recorded import data_folder  # noqa: E402


@pytest.fixture(scope="session")
def data_root() -> str:
    """The recorded-data root: env BENCH_DATA_ROOT, else ../shared/data/recorded beside the
    repository; skips the test (with the loader's own message) when it is absent."""
    root = os.environ.get("BENCH_DATA_ROOT") or str(
        Path(__file__).resolve().parents[2] / "shared" / "data" / "recorded")
    try:
        data_folder(root, "", "recorded")
    except ConfigError as exc:
        pytest.skip(str(exc))
    return root
