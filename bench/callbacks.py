"""Hydra callbacks of the harness: one table and one report for a whole multirun, and the
multirun's exit status.

Enable in the config with::

    hydra:
      callbacks:
        combine_report:
          _target_: bench.callbacks.CombineReport

Exit status of a multirun: 0 passed, 1 regressed (a suite's regression check), 2 bad input
or configuration (a shard setting is checked before any job starts), 3 incomplete: a shard
of a sharded suite did not finish or a cluster job died. An incomplete sweep still combines
and checks what finished, and says what is missing and how to resume it.
"""
from __future__ import annotations

import logging
import shlex
import sys
import time
from pathlib import Path
from typing import Any

from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.utils import JobReturn, JobStatus
from hydra.experimental.callback import Callback
from hydra.types import RunMode
from omegaconf import DictConfig

from bench.app import unresolved
from bench.kernel import cell_labels, suite_cells
from bench.shards import claimed, shard_groups, sweep_shards
from bench.types import ConfigError, HarnessError

log = logging.getLogger(__name__)

INCOMPLETE = 3
#: Written into a shard job's folder when the job finished all its cells: "K of N".
SHARD_DONE = "shard-done"
#: How often to ask the cluster whether the jobs still running have ended.
POLL_SECONDS = 2.0

# The config of the multirun running in this process (for launch_failure) and its start.
_running: tuple[DictConfig, float] | None = None


def check_sweep(config: DictConfig) -> None:
    """The methods and datasets a sweep's jobs choose, resolved before any job runs, with
    the command line's search path: ConfigError naming each that cannot be built and why."""
    choices = set()
    for override in OverridesParser.create().parse_overrides(list(config.hydra.overrides.task)):
        if override.key_or_group in ("method", "dataset") and not override.is_delete():
            try:
                names = (list(override.sweep_string_iterator()) if override.is_sweep_override()
                         else [override.get_value_element_as_str()])
            except Exception:  # noqa: BLE001 - a sweep form Hydra expands itself (glob)
                continue
            choices |= {(override.key_or_group, name) for name in names}
    why = unresolved(choices, list(config.hydra.overrides.hydra))
    if why:
        raise ConfigError(f"the sweep cannot run: {'; '.join(why.values())}")


def missing_shards(sweep_dir: Path, shards: int) -> list[int]:
    """The shards of 0..shards-1 whose job did not write SHARD_DONE below `sweep_dir`."""
    done = set()
    for marker in sweep_dir.glob(f"*/{SHARD_DONE}"):
        shard, _, total = marker.read_text().split()
        if int(total) == shards:
            done.add(int(shard))
    return sorted(set(range(shards)) - done)


def resume_command(config: DictConfig, shards: int | None) -> str:
    """The command line that reruns this multirun into its own folder, computing only what
    is missing (resume=true); with `shards`, over all the suite's shards."""
    drop = ("resume", "hydra.sweep.dir", "hydra.mode", "suite.shard")
    keep = [o for o in list(config.hydra.overrides.hydra) + list(config.hydra.overrides.task)
            if o.split("=", 1)[0].lstrip("+~") not in drop]
    if shards is not None:
        keep.append(f"suite.shard=range({shards})")
    words = ["python", "-m", "bench", "-m", *keep, "resume=true",
             f"hydra.sweep.dir={config.hydra.sweep.dir}"]
    return " ".join(shlex.quote(w) for w in words)


def incomplete_message(config: DictConfig, sharding: tuple[int, list[int]] | None,
                       missing: list[int], failed: list[str]) -> str:
    """What is missing (shards and their cells, failed jobs) and how to complete it."""
    lines = [f"failed {line}" for line in failed]
    shards = sharding[0] if sharding else None
    if missing:
        cells = suite_cells(config.suite)
        claims = claimed(Path(config.hydra.sweep.dir))
        lines.append(f"incomplete: shard{'s' if len(missing) > 1 else ''} "
                     f"{', '.join(map(str, missing))} of suite.shards={shards} did not finish")
        for shard in missing:
            groups = shard_groups(cells, shards, shard, claims)
            names = [" on ".join(cell_labels(o)) for group in groups for o, _, _ in group]
            lines.append(f"  shard {shard}: {', '.join(names)}" if names else
                         f"  shard {shard}: none of its cells (the other shards took them over)")
    else:
        lines.append("incomplete: some jobs of the sweep did not finish")
    lines.append(f"resume (computes only what is missing): {resume_command(config, shards)}")
    return "\n".join(lines)


def finish_sweep(config: DictConfig, failed: list[str]) -> int:
    """Combine what the sweep's jobs wrote, finish a suite on it, and return the exit
    status; `failed` holds one line per cluster job that died."""
    sweep_dir = Path(config.hydra.sweep.dir)
    sharding = sweep_shards(config)
    missing = missing_shards(sweep_dir, sharding[0]) if sharding else []
    code = 0
    if any(sweep_dir.glob("*/results.csv")):
        from reports.pages.report import combine  # pandas and matplotlib: only when needed

        report = combine(sweep_dir, report=not (config.get("suite") or {}).get("map"))
        if config.get("suite") is not None:  # a sharded suite: its report and regression check
            from bench.suite import finish_suite
            from reports.results import load_results

            code = finish_suite(config.suite, load_results(sweep_dir), sweep_dir)
        # the command's answer for the user, like Hydra's own launch lines
        log.info("combined %s: %s", "report" if report.suffix == ".html" else "results", report)
    elif not (missing or failed):
        # every cell failed before its first trial (each said why): exit as bad input
        print(f"error: no cell of the sweep {sweep_dir} produced results", file=sys.stderr)
        return 2
    if missing or failed:
        print(incomplete_message(config, sharding, missing, failed), file=sys.stderr)
        return INCOMPLETE
    return code


def _job_shard(config: DictConfig) -> int | None:
    suite = config.get("suite")
    return suite.get("shard") if suite is not None else None


def _shard_marker(config: DictConfig) -> Path | None:
    """The SHARD_DONE file of a sharded suite's multirun job, else None."""
    if config.hydra.mode != RunMode.MULTIRUN or _job_shard(config) is None:
        return None
    return Path(config.hydra.runtime.output_dir) / SHARD_DONE


class CombineReport(Callback):
    """Checks the sweep's methods and datasets and a sharded suite's shards before any job
    starts (check_sweep, sweep_shards); marks each shard job that finished; at the end of
    the multirun, finish_sweep. The exit statuses pass Hydra's callback guard (which turns
    exceptions into warnings) as SystemExit."""

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        global _running
        try:
            check_sweep(config)
            sweep_shards(config)
        except ConfigError as exc:
            print(f"error: {exc}", file=sys.stderr)
            raise SystemExit(exc.exit_code) from None
        _running = (config, time.time())

    def on_job_start(self, config: DictConfig, **kwargs: Any) -> None:
        marker = _shard_marker(config)
        if marker is not None:  # a resumed sweep: the folder may hold an earlier run's mark
            marker.unlink(missing_ok=True)

    def on_job_end(self, config: DictConfig, job_return: JobReturn, **kwargs: Any) -> None:
        marker = _shard_marker(config)
        if (marker is not None and job_return.status == JobStatus.COMPLETED
                and job_return.return_value == 0):
            marker.write_text(f"{_job_shard(config)} of {config.suite.shards}\n")

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        global _running
        _running = None
        try:
            code = finish_sweep(config, [])
        except HarnessError as exc:
            print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
            code = exc.exit_code
        except Exception:  # Hydra would turn it into a warning and exit 0
            log.exception("finishing the sweep failed")
            code = 1
        if code:
            raise SystemExit(code)


def launch_failure(exc: BaseException) -> int | None:
    """After the launcher of this process's multirun raised because cluster jobs died
    (submitit's UncompletedJobError): wait for the sweep's other jobs to end, report each
    dead job in one line (job id, state, shard), finish the sweep; return its exit status.
    None when `exc` is anything else (the caller re-raises it)."""
    global _running
    if _running is None or type(exc).__name__ != "UncompletedJobError":
        return None
    config, started = _running
    _running = None
    failed = []
    if str(config.hydra.launcher.get("_target_", "")).endswith("SlurmLauncher"):
        failed = [f"job {job_id}: {state} ({overrides})" for job_id, state, overrides in
                  dead_jobs(Path(config.hydra.launcher.submitit_folder).parent, started)]
    return finish_sweep(config, failed or [" ".join(str(exc).split())])


def dead_jobs(folder: Path, since: float) -> list[tuple[str, str, str]]:
    """(job id, cluster state, the job's overrides) of the submitit jobs under `folder`
    submitted after `since` that ended without a result; waits for all to end."""
    import submitit
    from submitit.core.utils import DelayedSubmission

    submitted = sorted((p for p in folder.glob("*/*_submitted.pkl")
                        if p.stat().st_mtime >= since),
                       key=lambda p: [int(n) for n in p.parent.name.split("_")])  # 7_2 < 7_10
    jobs = {p.parent.name: submitit.SlurmJob(folder / p.parent.name, p.parent.name)
            for p in submitted}
    while not all(job.done(force_check=True) for job in jobs.values()):
        time.sleep(POLL_SECONDS)
    dead = []
    for path in submitted:
        job = jobs[path.parent.name]
        if job.paths.result_pickle.exists():
            continue
        overrides = DelayedSubmission.load(path).args[0]
        dead.append((job.job_id, job.state, " ".join(o for o in overrides
                                                     if o.startswith("suite.shard="))
                     or " ".join(overrides)))
    return dead
