"""What a test needs that may not be on this machine: the recorded data, a Slurm cluster, the
C toolchain. Each check returns why it cannot run (None when it can); `need` skips with that
reason, or under CI=true, where all three are set up, fails with it (a check that could not
judge has not passed)."""
from __future__ import annotations

import os
import shutil
import subprocess
from functools import lru_cache

import pytest

from datasets.fetch import data_root, missing as invalid_files, registry


def missing(reason: str) -> None:
    """Skip with `reason`, or fail with it under CI=true."""
    if os.environ.get("CI") == "true":
        pytest.fail(f"CI=true, but {reason}", pytrace=False)
    pytest.skip(reason)


def need(reason: str | None) -> None:
    """Nothing when `reason` is None, else `missing(reason)`."""
    if reason is not None:
        missing(reason)


@lru_cache(maxsize=None)
def data_missing(root: str | None = None) -> str | None:
    """Why the data root (`root`, else BENCH_DATA_ROOT or the per-user cache) cannot serve the
    recorded tests: the files of the registry (datasets/registry.tsv, images included) that
    are absent there or differ from their registered size and SHA-256."""
    root, entries = data_root(root), registry()
    bad = invalid_files(root, entries)
    if not bad:
        return None
    return (f"{len(bad)} of the {len(entries)} registered files are missing or invalid under the "
            f"data root {root} (the first: {bad[0].path}); set BENCH_DATA_ROOT to a copy, or run "
            "python -m datasets fetch all --images")


def _run(*cmd: str) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60)


@lru_cache(maxsize=None)
def slurm_missing() -> str | None:
    """Why the Slurm tests cannot run here, or None when a cluster with accounting answers."""
    for tool in ("sbatch", "squeue", "scancel", "sinfo", "sacct"):
        if shutil.which(tool) is None:
            return f"no Slurm here ({tool} not found; ci/slurm-cluster.sh start runs one)"
    r = _run("sinfo", "-h", "-o", "%T")
    if r.returncode or not {"idle", "mixed", "allocated"} & set(r.stdout.split()):
        return f"no Slurm node is up (sinfo: {' '.join((r.stdout + r.stderr).split())})"
    r = _run("sacct", "-n", "-X", "-S", "now")
    if r.returncode:
        return (f"Slurm has no job accounting (sacct: {' '.join(r.stderr.split())}): "
                "submitit could not see a job that died")
    return None


def toolchain_missing() -> str | None:
    """Why C programs cannot be built here (make or a C compiler absent), or None."""
    for tool in ("make", "cc"):
        if shutil.which(tool) is None:
            return f"no {tool} here (Debian: gcc make)"
    return None
