"""Import checks: that `methods`, `datasets` and `reports` are this project's packages,
and that a config's `_target_` can be imported.

`datasets` and `reports` are also names of popular PyPI packages; if one of those is
imported instead of ours, say so plainly rather than fail later with a confusing error.
Likewise a method of one's own whose module is not on Python's path gets one line naming
the module and the folders Python looked in, not Hydra's "Error locating target"."""
from __future__ import annotations

import importlib
import sys
from pathlib import Path

from bench.types import ConfigError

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


def _looked_in() -> str:
    """The folders Python imports from, those of the installation summed up."""
    installed = {Path(p).resolve() for p in (sys.prefix, sys.base_prefix, sys.exec_prefix)}
    own = []
    for entry in sys.path:
        path = Path(entry or ".").resolve()
        if path.is_dir() and not installed & {path, *path.parents} and str(path) not in own:
            own.append(str(path))
    return ", ".join(own + ["the installed packages"])


def import_target(target: str):
    """The object that a `_target_` ('package.module.Class') names, as Hydra locates it, or
    ConfigError in one line: the module that cannot be imported and where Python looked for
    it, or the name the module lacks."""
    from hydra._internal.utils import _locate  # instantiate's lookup (get_object logs)

    try:
        return _locate(str(target))
    except Exception as exc:  # noqa: BLE001 - said plainly below
        hydra_says = " ".join(str(exc).split())
    module, _, name = str(target).rpartition(".")
    if not module:
        raise ConfigError(f"_target_ {target!r} is not a module and a name, e.g. "
                          "mymethod.MyMethod")
    try:
        found = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        missing = exc.name or module
        parent = sys.modules.get(missing.rpartition(".")[0])
        if parent is not None and (module == missing or module.startswith(missing + ".")):
            raise ConfigError(f"cannot import module {missing!r} (_target_ {target}): the "
                              f"package {parent.__name__!r} ({Path(parent.__file__).parent}) "
                              "has no such module") from None
        if module == missing or module.startswith(missing + "."):
            raise ConfigError(
                f"cannot import module {missing!r} (_target_ {target}): Python looked in "
                f"{_looked_in()}; run from the folder that holds {missing.split('.')[0]}.py "
                "(or its package), or add that folder to PYTHONPATH") from None
        raise ConfigError(f"importing module {module!r} (_target_ {target}) failed: "
                          f"{exc}") from None
    except Exception as exc:  # noqa: BLE001 - the module's own error, in one line
        raise ConfigError(f"importing module {module!r} (_target_ {target}) failed: "
                          f"{type(exc).__name__}: {' '.join(str(exc).split())}") from None
    if not hasattr(found, name):
        raise ConfigError(f"module {module!r} ({getattr(found, '__file__', '?')}) has no "
                          f"{name!r} (_target_ {target})")
    raise ConfigError(f"_target_ {target}: {hydra_says}")
