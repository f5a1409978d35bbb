"""Start-up check that `methods`, `datasets` and `reports` are this project's packages.

`datasets` and `reports` are also names of popular PyPI packages; if one of those is
imported instead of ours, say so plainly rather than fail later with a confusing error."""
from __future__ import annotations

import importlib
import sys

OWN_PACKAGES = ("methods", "datasets", "reports")
MARKER = "__affine_bench__"


def check_own_packages() -> None:
    for name in OWN_PACKAGES:
        try:
            mod = importlib.import_module(name)
        except ImportError as exc:
            sys.exit(f"error: cannot import the harness package {name!r} ({exc}); install the "
                     "project (see README.md)")
        if not getattr(mod, MARKER, False):
            where = getattr(mod, "__file__", None) or "?"
            print(f"error: the package {name!r} imported from {where} is not this harness's "
                  f"(another distribution named {name!r} shadows it); run from the project's "
                  "own virtual environment, see README.md", file=sys.stderr)
            sys.exit(2)
