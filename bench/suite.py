"""After a suite's cells ran: its report, its paper figures, its regression check.

A suite config (bench/conf/suite/*.yaml) has `name`, `trials`, `blocks` (cross products of
methods x datasets x swept values, see bench.app.suite_cells) and optionally
`paper` (kanatani2007 | christy1996: the paper's tables and figure), `baseline` (a file
name under reports/baselines/: compare with it and exit 1 on a regression),
`update_baseline` (write the baseline from this run instead), `accuracy_tol`, `speed_ratio`;
and `shards` / `shard` to split the cells over the jobs of a multirun
(`-m suite=nightly suite.shards=4 suite.shard=0,1,2,3`): job i runs every 4th cell from
cell i, and the multirun's end (bench.callbacks) finishes the suite on the combined table.
"""
from __future__ import annotations

import logging
from pathlib import Path

import pandas as pd
from omegaconf import DictConfig

log = logging.getLogger(__name__)

BASELINES = Path(__file__).resolve().parent.parent / "reports" / "baselines"


def baseline_path(name: str) -> Path:
    path = Path(name)
    return path if path.is_absolute() or path.parent != Path(".") else BASELINES / path


def finish_suite(suite: DictConfig, df: pd.DataFrame, out_dir: Path) -> int:
    """Write the report (and paper outputs); check the baseline. Returns the exit status."""
    from reports import regression
    from reports.papers import write_paper
    from reports.report import build

    if suite.get("paper"):
        for path in write_paper(suite.paper, df, out_dir).values():
            log.info("wrote %s", path)
        print((out_dir / f"{suite.paper}.md").read_text())
    print(f"report: {build(out_dir)['html']}")
    if not suite.get("baseline"):
        return 0
    path = baseline_path(suite.baseline)
    if suite.get("update_baseline"):
        path.parent.mkdir(parents=True, exist_ok=True)
        regression.write_baseline(df, path)
        print(f"baseline rewritten: {path}")
        return 0
    verdict = regression.check(df, regression.read_baseline(path),
                               accuracy_tol=suite.get("accuracy_tol", regression.ACCURACY_TOL),
                               speed_ratio=suite.get("speed_ratio", regression.SPEED_RATIO))
    text = verdict.markdown()
    (out_dir / "regression.md").write_text(text, encoding="utf-8")
    print(text)
    return 1 if verdict.regressed else 0
