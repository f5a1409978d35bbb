"""What the command line (bench/__main__.py) and the Python API (bench/api.py) share about
Hydra: the resolver of the run folder's name and Hydra's errors as one line."""
from __future__ import annotations

import re

from hydra.errors import MissingConfigException
from omegaconf import OmegaConf

# The run folder's name: the suite's, or the method's and the dataset's.
OmegaConf.register_new_resolver(
    "run_name", lambda method, dataset, suite=None: f"{suite}" if suite else f"{method}_{dataset}",
    replace=True)


def one_line(exc: BaseException) -> str:
    """A Hydra or OmegaConf error as the one line the command line prints after `error: `
    (an unknown config name lists the valid ones)."""
    if isinstance(exc, MissingConfigException) and exc.missing_cfg_file:
        group, _, name = exc.missing_cfg_file.rpartition("/")
        if exc.options:
            return f"unknown {group or 'config'} {name!r}; valid: {', '.join(exc.options)}"
    text = " ".join(str(exc).split())
    return re.sub(r"\s*Set the environment variable HYDRA_FULL_ERROR=1.*$", "", text)
