"""What `python -m bench` does with a composed config: one cell, or a suite of cells.

Exit status: 0 on success, 2 on bad input or configuration (one line naming what is
valid), 1 on an internal failure or a detected regression; a multirun also 3 when it is
incomplete (bench.callbacks).
"""
from __future__ import annotations

import itertools
import logging
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from hydra import compose
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from bench import reportproc
from bench.records import ResultsFile
from bench.runner import run_cell
from bench.types import ConfigError, HarnessError

if TYPE_CHECKING:
    import pandas as pd

log = logging.getLogger(__name__)


def label(group: str, choice: str, overrides: list[str]) -> str:
    """`para[f=300]`: the config name plus the parameters overridden for that group."""
    prefix = group + "."
    params = [o.lstrip("+~")[len(prefix):] for o in overrides if o.lstrip("+~").startswith(prefix)]
    return f"{choice}[{','.join(params)}]" if params else choice


def compose_method(name: str) -> DictConfig:
    """The config of method `name` (for methods that take another method as `init`)."""
    return compose(config_name="config", overrides=[f"method={name}"]).method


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


def suite_cells(suite: DictConfig, recorded: bool | None = None) -> list[tuple[list[str], int, bool]]:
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


def shard_cells(cells: list, shards, shard) -> list:
    """The cells that job `shard` of a suite split over `shards` jobs runs: every
    shards-th cell from cell `shard` (all of them when `shard` is None).

    Raises ConfigError unless `shards` is an integer from 1 to len(cells) and `shard`
    None or an integer in [0, shards).
    """
    def whole(x) -> bool:
        return isinstance(x, int) and not isinstance(x, bool)

    if not whole(shards) or not 1 <= shards <= len(cells):
        raise ConfigError(f"suite.shards={shards!r} is not valid; valid: an integer from 1 "
                          f"to {len(cells)} (the suite's cells)")
    if shard is None:
        return cells
    if not whole(shard) or not 0 <= shard < shards:
        raise ConfigError(f"suite.shard={shard!r} is not valid; valid: an integer from 0 to "
                          f"{shards - 1} (suite.shards={shards})")
    return cells[shard::shards]


def cell_labels(overrides: list[str]) -> tuple[str, str]:
    """(method label, dataset label) of a suite cell's overrides (see suite_cells)."""
    return (label("method", overrides[0].split("=", 1)[1], overrides),
            label("dataset", overrides[1].split("=", 1)[1], overrides))


def write_outputs(out_dir: Path, full: bool = True) -> pd.DataFrame:
    """summary.md (with full=True also the plots and report.html) from the run's
    results.csv; print the summary table."""
    from reports.report import build
    from reports.results import load_results
    from reports.tables import write_summary

    df = load_results(out_dir / "results.csv")
    paths = build(out_dir) if full else write_summary(df, out_dir)
    print_summary(Path(paths["md"]), out_dir)
    return df


def print_summary(md: Path, out_dir: Path) -> None:
    print(md.read_text())
    print(f"results: {out_dir}")


def run_single(cfg: DictConfig, out_dir: Path) -> int:
    hc = HydraConfig.get()
    overrides = list(hc.overrides.task)
    m = label("method", hc.runtime.choices["method"], overrides)
    d = label("dataset", hc.runtime.choices["dataset"], overrides)
    run_cell(cfg, m, d, ResultsFile(out_dir / "results.csv"), out_dir, compose_method)
    # In a sweep the cells only summarize; bench.callbacks builds one report at the end.
    if hc.mode != RunMode.RUN:
        write_outputs(out_dir, full=False)
        return 0
    if reportproc.build(out_dir):  # the report process started with the command built it
        print_summary(out_dir / "summary.md", out_dir)
    else:
        write_outputs(out_dir)
    if cfg.get("record") and cfg.get("history"):
        from reports.history import record_run
        from reports.results import load_results

        record_run(cfg.history, load_results(out_dir / "results.csv"), folder=str(out_dir))
    return 0


def run_suite(cfg: DictConfig, out_dir: Path) -> int:
    """Every cell of the suite into one results.csv, then its report and regression check."""
    from bench.suite import allowed_missing, finish_suite, thresholds, write_not_run

    suite = cfg.suite
    thresholds(suite)
    allowed_missing(suite)
    results = ResultsFile(out_dir / "results.csv")
    # Command-line overrides apply to every cell, except the choices the cells make.
    base = [o for o in HydraConfig.get().overrides.task
            if o.split("=", 1)[0].lstrip("+~") not in ("suite", "method", "dataset")
            and not o.startswith("suite.")]
    shard = suite.get("shard")  # one job of a sharded suite: every shards-th cell
    cells = shard_cells(suite_cells(suite), suite.get("shards", 1), shard)
    not_run = {}  # cell labels -> why it did not run
    empty = _no_recorded_data(cfg.get("data_root"))
    if empty and any(recorded for _, _, recorded in cells):
        if all(recorded for _, _, recorded in suite_cells(suite)):
            raise ConfigError(empty)
        log.warning("the recorded cells do not run: %s", empty)
    for i, (overrides, trials, recorded) in enumerate(cells, 1):
        m, d = cell_labels(overrides)
        if recorded and empty:
            not_run[(m, d)] = empty
            continue
        cell_cfg = compose(config_name="config", overrides=base + overrides +
                           [f"trials={trials}"])
        log.info("[%d/%d] %s on %s", i, len(cells), m, d)
        try:
            run_cell(cell_cfg, m, d, results, out_dir, compose_method)
        except ConfigError as exc:
            if not recorded:
                raise
            not_run[(m, d)] = " ".join(str(exc).split())
            log.warning("%s on %s did not run: %s", m, d, not_run[(m, d)])
    ran = (out_dir / "results.csv").exists()
    if not ran and shard is None:
        raise ConfigError(f"no cell of suite {suite.get('name', '')} ran; the first said: "
                          f"{next(iter(not_run.values()), 'nothing')}")
    write_not_run(out_dir, not_run)
    if shard is not None:  # bench.callbacks finishes the suite on the combined table
        if ran:
            write_outputs(out_dir, full=False)
        return 0
    df = write_outputs(out_dir, full=False)
    return finish_suite(suite, df, out_dir, cfg.history if cfg.get("record") else None)


def _no_recorded_data(root) -> str | None:
    """Why no recorded cell can run when the data root is absent or empty, else None."""
    from datasets.fetch import data_root

    path = data_root(root)
    if path.is_dir() and any(not p.name.startswith(".") for p in path.iterdir()):
        return None
    return (f"no recorded data in the data root {path}; fetch it with `python -m datasets "
            "fetch all`, or point data_root=PATH or BENCH_DATA_ROOT at a copy")


def main(cfg: DictConfig) -> int:
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    config = out_dir / "config.yaml"
    previous = config.read_bytes() if config.exists() else None  # a run being resumed
    config.write_text(OmegaConf.to_yaml(cfg, resolve=True))
    try:
        return run_suite(cfg, out_dir) if cfg.get("suite") else run_single(cfg, out_dir)
    except HarnessError as exc:
        if previous is not None:
            config.write_bytes(previous)  # e.g. a refused resume: the folder stays that run's
        elif not (out_dir / "results.csv").exists():
            # nothing was computed: leave no half-made run folder behind
            config.unlink(missing_ok=True)
            try:
                out_dir.rmdir()
            except OSError:  # the folder holds other files: not ours to remove
                pass
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return exc.exit_code  # in a sweep, the other cells go on
