"""What a test does when something it needs is not there: skip, saying why; under CI=true,
where the data root and the tools are set up, fail instead (a check that could not judge
has not passed)."""
from __future__ import annotations

import os

import pytest


def missing(reason: str) -> None:
    """Skip with `reason`, or fail with it under CI=true."""
    if os.environ.get("CI") == "true":
        pytest.fail(f"CI=true, but {reason}", pytrace=False)
    pytest.skip(reason)
