"""What the harness and the reports both need besides the types (bench/types.py) and the
scores (bench/scoring.py), the kernel's other two modules: the identity and file names of
result rows, the cells of a suite and their labels, the Hopkins 155 categories, the
machine record, the git helper.

Like them, it imports nothing else of the project and nothing heavy, so that
`reports` can read results (and rerun a suite's cells) without importing the harness, a
method or a dataset.
"""
from __future__ import annotations

import itertools
import os
import platform
import re
import subprocess
from pathlib import Path
from typing import TYPE_CHECKING

from bench.types import ConfigError, InputError

if TYPE_CHECKING:
    from omegaconf import DictConfig


# --------------------------------------------------------------------------- result rows
#: What a results row's identity is made of: rows that differ here are never counted as
#: each other (bench/records.py writes them, reports/results.py tells them apart).
IDENTITY = ("config_digest", "version", "commit")

_UNSAFE = re.compile(r"[^A-Za-z0-9._,=+@\[\]-]")


def file_name(label: str, suffix: str) -> str:
    """`label` + `suffix` as one file name inside its folder: every character outside
    letters, digits and ._,=+@[]- (path separators above all) becomes '_'."""
    name = _UNSAFE.sub("_", label)
    if name.strip(".") == "":
        raise InputError(f"{label!r} cannot be a file name")
    return name + suffix


def reconstruction_file(dataset: str, method: str, trial: int, config_digest: str) -> str:
    """The file name of a trial's saved reconstruction (in its run's reconstructions/):
    the dataset and method labels with their parameters, the trial, and the first 8
    characters of the cell's config digest, which tell apart cells of one label (another
    `missing`, other data) as the reports' `(config ...)` tags do: unique per cell."""
    return file_name(f"{dataset}-{method}-{trial}-{config_digest[:8]}", ".npz")


# --------------------------------------------------------------------------- suites
def label(group: str, choice: str, overrides: list[str]) -> str:
    """`para[f=300]`: the config name plus the parameters overridden for that group."""
    prefix = group + "."
    params = [o.lstrip("+~")[len(prefix):] for o in overrides if o.lstrip("+~").startswith(prefix)]
    return f"{choice}[{','.join(params)}]" if params else choice


def block_sweep(suite: DictConfig, block: DictConfig) -> dict:
    """A block's swept values: its `sweep`, or with `grid: true` the grid that `suite.grid`
    names among `suite.grids` (ConfigError naming the valid ones)."""
    if not block.get("grid"):
        return dict(block.get("sweep") or {})
    grids = suite.get("grids") or {}
    if suite.get("grid") not in grids:
        raise ConfigError(f"suite.grid={suite.get('grid')!r} is not valid; valid: "
                          f"{', '.join(grids)}")
    return dict(grids[suite.grid])


def suite_cells(suite: DictConfig,
                recorded: bool | None = None) -> list[tuple[list[str], int, bool]]:
    """(overrides, trials, recorded) for every cell of a suite's blocks (cross products of
    methods x datasets x swept values); the recorded blocks only when `recorded` (default:
    the suite's `recorded`, true unless set)."""
    if recorded is None:
        recorded = bool(suite.get("recorded", True))
    cells = []
    for block in suite.blocks:
        if block.get("recorded", False) and not recorded:
            continue
        sweep = block_sweep(suite, block)
        keys = list(sweep)
        for m, d, *values in itertools.product(block.methods, block.datasets,
                                               *(sweep[k] for k in keys)):
            overrides = [f"method={m}", f"dataset={d}"] + [f"{k}={v}" for k, v in
                                                           zip(keys, values)]
            overrides += list(block.get("overrides") or [])
            cells.append((overrides, int(block.get("trials") or suite.trials),
                          bool(block.get("recorded", False))))
    return cells


def cell_labels(overrides: list[str]) -> tuple[str, str]:
    """(method label, dataset label) of a suite cell's overrides (see suite_cells)."""
    return (label("method", overrides[0].split("=", 1)[1], overrides),
            label("dataset", overrides[1].split("=", 1)[1], overrides))


# --------------------------------------------------------------------------- data
#: Hopkins 155's categories, in the order of its tables (the data's README.txt); a row's
#: category travels in its `run_params` (datasets/hopkins.py gives it, reports/leaderboard/hopkins.py
#: reads it).
CATEGORIES = ("checkerboard", "traffic", "articulated")


# --------------------------------------------------------------------------- machine
#: The file in a run folder that says which machine made it (bench/app.py writes it; the
#: merge of results tables keeps each row's machine with it).
MACHINE_FILE = "machine.json"


def machine() -> dict:
    """What identifies this machine for speed: host name, architecture, CPU count and
    model, memory (GB)."""
    model = platform.processor()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            model = next((ln.split(":", 1)[1] for ln in fh if ln.startswith("model name")),
                         model)
    except OSError:
        pass
    try:
        memory = round(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2 ** 30)
    except (ValueError, OSError, AttributeError):
        memory = None
    return {"node": platform.node(), "machine": platform.machine(), "cpus": os.cpu_count(),
            "cpu": " ".join(str(model).split()), "memory_gb": memory}


# --------------------------------------------------------------------------- source tree
def git_output(*args: str) -> bytes | None:
    """What `git ARGS` prints in the harness's source tree, or None when git fails."""
    try:
        out = subprocess.run(["git", *args], cwd=Path(__file__).parent, capture_output=True,
                             timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout if out.returncode == 0 else None
