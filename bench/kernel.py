"""What the harness and the reports both need, besides the types of bench/types.py.

Like bench/types.py, it imports nothing else of the project and nothing heavy, so that
`reports` can read results without importing the harness, a method or a dataset.
"""
from __future__ import annotations

import subprocess
from pathlib import Path

#: What a results row's identity is made of: rows that differ here are never counted as
#: each other (bench/records.py writes them, reports/results.py tells them apart).
IDENTITY = ("config_digest", "version", "commit")

#: Hopkins 155's categories, in the order of its tables (the data's README.txt); a row's
#: category travels in its `run_params` (datasets/hopkins.py gives it, reports/realdata.py
#: reads it).
CATEGORIES = ("checkerboard", "traffic", "articulated")


def git_output(*args: str) -> bytes | None:
    """What `git ARGS` prints in the harness's source tree, or None when git fails."""
    try:
        out = subprocess.run(["git", *args], cwd=Path(__file__).parent, capture_output=True,
                             timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout if out.returncode == 0 else None
