"""Hydra callbacks of the harness.

Enable in the config with::

    hydra:
      callbacks:
        combine_report:
          _target_: bench.callbacks.CombineReport
"""
from __future__ import annotations

import logging
import sys
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

log = logging.getLogger(__name__)


class CombineReport(Callback):
    """At the end of a multirun, combine the cells' results.csv into one table and one
    report at the sweep folder (reports.report.combine) and print the report's path."""

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        sweep_dir = Path(config.hydra.sweep.dir)
        if not any(sweep_dir.glob("*/results.csv")):
            # every cell failed before its first trial (each said why): exit as bad input.
            # SystemExit passes Hydra's callback guard, which turns exceptions into warnings.
            print(f"error: no cell of the sweep {sweep_dir} produced results", file=sys.stderr)
            raise SystemExit(2)
        from reports.report import combine  # pandas and matplotlib: only when needed

        report = combine(sweep_dir)
        if config.get("suite") is not None:  # a sharded suite: its report and regression check
            from bench.suite import finish_suite
            from reports.results import load_results

            code = finish_suite(config.suite, load_results(sweep_dir), sweep_dir)
            if code:
                raise SystemExit(code)
        # the command's answer for the user, like Hydra's own launch lines
        log.info("combined report: %s", report)
