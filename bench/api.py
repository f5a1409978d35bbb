"""The harness from Python (a notebook, a script): what `python -m bench` and
`python -m reports` do, returning tables instead of printing them.

    from bench import api
    df = api.run(method="para", dataset="lateral", trials=5)
    api.compare(df, "weak", "para")

`run` composes the same config as the command line from the same overrides and runs it
through the same code (bench.app.execute), so the numbers are the command line's. Each call
sets up Hydra for itself and puts back whatever Hydra state the caller had (none, or a
notebook's own `initialize`), so it can be called again and again in one process. Bad
arguments raise the command line's one-line errors: ConfigError or InputError (exit
status 2 there), with the same message.
"""
from __future__ import annotations

import contextlib
import copy
import io
import logging
import shutil
import tempfile
from pathlib import Path

import pandas as pd
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig
from hydra.core.singleton import Singleton
from hydra.errors import HydraException
from hydra.types import RunMode
from omegaconf import open_dict, read_write
from omegaconf.errors import OmegaConfBaseException

from bench import hydraconf
from bench.types import ConfigError, HarnessError

log = logging.getLogger(__name__)


def override(key: str, value) -> str:
    """`key=value` as the command line writes it: true/false, null, [a,b], text as is."""
    def text(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if v is None:
            return "null"
        if isinstance(v, (list, tuple)):
            return "[" + ",".join(text(x) for x in v) + "]"
        return str(v)
    return f"{key}={text(value)}"


@contextlib.contextmanager
def _own_hydra():
    """Hydra initialized for the harness's configs, and every Hydra singleton (the global
    Hydra, HydraConfig) put back as it was afterwards."""
    saved = {k: copy.copy(v) for k, v in Singleton._instances.items()}
    GlobalHydra.instance().clear()
    try:
        with initialize_config_module("bench.conf", version_base="1.3", job_name="bench"):
            yield
    finally:
        Singleton._instances.clear()
        Singleton._instances.update(saved)


def run(method: str | None = None, dataset: str | None = None, trials: int | None = None,
        *, write: bool = True, **overrides) -> pd.DataFrame:
    """Run one cell (or a suite: suite="nightly") as `python -m bench` does and return its
    results table, typed as the reports read it (reports.results.load_results).

    Overrides are the command line's keys, e.g. seed=3, save=True, or with dots
    **{"dataset.D": 3}. With write=False the run folder is a temporary one, removed once
    the table is read; otherwise it is the usual one (outputs/runs/..., or hydra.run.dir)
    and its path is in the table's `attrs["folder"]`.

    Raises ConfigError or InputError with the command line's one-line message."""
    from bench.app import execute  # the harness: imported when first used
    from reports.results import load_results

    args = [override(k, v) for k, v in (("method", method), ("dataset", dataset),
                                         ("trials", trials)) if v is not None]
    args += [override(k, v) for k, v in overrides.items()]
    tmp = None if write else Path(tempfile.mkdtemp(prefix="bench-api-"))
    if tmp is not None:
        args.append(override("hydra.run.dir", tmp / "run"))
    try:
        with _own_hydra():
            try:
                cfg = compose(config_name="config", overrides=args, return_hydra_config=True)
                # as Hydra's run_job: the config first, then the folder its interpolations name
                with read_write(cfg.hydra):
                    cfg.hydra.mode = RunMode.RUN
                HydraConfig.instance().set_config(cfg)
                with read_write(cfg.hydra):
                    cfg.hydra.runtime.output_dir = str(Path(cfg.hydra.run.dir).absolute())
                HydraConfig.instance().set_config(cfg)
                task = copy.deepcopy(cfg)  # what Hydra hands the command line's task
                with open_dict(task):
                    del task["hydra"]
            except (HydraException, OmegaConfBaseException) as exc:
                raise ConfigError(hydraconf.one_line(exc)) from None
            folder = Path(cfg.hydra.runtime.output_dir)
            printed = io.StringIO()
            with contextlib.redirect_stdout(printed):  # the summary the command line prints
                try:
                    code = execute(task)
                except HarnessError as exc:
                    raise type(exc)(" ".join(str(exc).split())) from None
            log.info("%s", printed.getvalue().rstrip())
        if code:
            log.warning("%s: the run's exit status is %d (see its regression.md)", folder, code)
        df = load_results(folder / "results.csv")
        df.attrs["folder"] = None if tmp is not None else str(folder)
        return df
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def compare(df: pd.DataFrame, a: str, b: str, metric: str = "shape_rms_mirror",
            min_effect: float | None = None, datasets: list[str] | None = None,
            df_b: pd.DataFrame | None = None) -> pd.DataFrame:
    """The paired comparison of methods `a` and `b` (`python -m reports compare`): a row
    per dataset with the mean paired difference, its bootstrap 95% interval and the
    verdict (better, worse, equivalent, inconclusive) against `min_effect` (default: the
    command line's); `df_b`: another table for b."""
    from reports.compare import MIN_EFFECT, compare as paired

    return paired(df, a, b, results_b=df_b, metric=metric, datasets=datasets,
                  min_effect=MIN_EFFECT if min_effect is None else min_effect)


def leaderboard(folder: str | Path, own_support: tuple[str, ...] = ()) -> pd.DataFrame:
    """The leaderboard of a run, sweep or merged folder (`python -m reports leaderboard`,
    without writing its files): a row per dataset and method, scored on the common support
    of the folder's saved reconstructions (InputError naming a missing one), or on each
    method's own for the datasets named in `own_support`, with its coverage and rank."""
    from reports.leaderboard.board import leaderboard as board, saved_reconstructions
    from reports.results import load_results

    folder = Path(folder)
    return board(load_results(folder), saved_reconstructions(
        folder if folder.is_dir() else folder.parent), tuple(own_support))


def map(folder: str | Path) -> pd.DataFrame:  # noqa: A001 - the command's name
    """The map of a map run's folder (`python -m reports map`, without writing its files):
    a row per grid point and method with its mean, the difference to the point's best
    method with its interval, and the verdict."""
    from reports.map.grid import map_table
    from reports.results import load_results

    return map_table(load_results(folder))
