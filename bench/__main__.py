"""python -m bench: the Hydra entry point (see README.md for the command line).

Hydra's own errors (an unknown config name, an override of a key that does not exist) are
turned into one line and exit status 2, like the harness's own input and config errors.
"""
from __future__ import annotations

import os
import sys

# Raise Hydra's errors to us instead of printing them and exiting 1.
os.environ.setdefault("HYDRA_FULL_ERROR", "1")
# One BLAS thread per process: the trials are many small problems, and parallelism comes
# from the launcher's processes (set these variables yourself to change it).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

from bench.memory import keep_touched_memory  # noqa: E402

keep_touched_memory()
if __name__ == "__main__":  # before the imports below: the report's own start on the other core
    from bench import reportproc

    reportproc.start(sys.argv[1:])

import hydra  # noqa: E402
from hydra.core.hydra_config import HydraConfig  # noqa: E402
from hydra.errors import HydraException  # noqa: E402
from hydra.types import RunMode  # noqa: E402
from omegaconf import DictConfig  # noqa: E402
from omegaconf.errors import OmegaConfBaseException  # noqa: E402

from bench.checks import check_own_packages  # noqa: E402
from bench.hydraconf import one_line  # noqa: E402


@hydra.main(version_base="1.3", config_path="conf", config_name="config")
def _task(cfg: DictConfig) -> int:
    from bench.app import main

    code = main(cfg)
    if code and HydraConfig.get().mode == RunMode.RUN:
        sys.exit(code)
    return code


def cli() -> None:
    check_own_packages()
    try:
        _task()
    except (HydraException, OmegaConfBaseException) as exc:
        print(f"error: {one_line(exc)}", file=sys.stderr)
        sys.exit(2)
    except BrokenPipeError:  # the reader of stdout went away (`| head`): stop without a traceback
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        sys.exit(1)
    except Exception as exc:
        from bench.callbacks import launch_failure

        code = launch_failure(exc)  # cluster jobs that died: an incomplete sweep, no traceback
        if code is None:
            raise
        sys.exit(code)


if __name__ == "__main__":
    cli()
