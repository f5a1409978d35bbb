"""What `python -m bench` does with a composed config: one cell, or a suite of cells.

Exit status: 0 on success, 2 on bad input or configuration (one line naming what is
valid), 1 on an internal failure or a detected regression; a multirun also 3 when it is
incomplete (bench.callbacks).
"""
from __future__ import annotations

import dataclasses
import json
import logging
import pickle
import re
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from hydra import compose
from hydra._internal.config_loader_impl import ConfigLoaderImpl
from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from bench import reportproc
from bench.cache import SuiteCache
from bench.checks import import_target
from bench.kernel import MACHINE_FILE, cell_labels, label, machine, suite_cells
from bench.looks import Looks, looks_of
from bench.records import ResultsFile
from bench.runner import run_cell
from bench.shards import shard_work
from bench.types import ConfigError, HarnessError

if TYPE_CHECKING:
    import pandas as pd

log = logging.getLogger(__name__)


#: A value that Hydra's override grammar reads as one INT or FLOAT token (a subset of them:
#: no `+` sign, no `_`, no exponent, no leading zero).
NUMBER = re.compile(r"-?(0|[1-9][0-9]*)(\.[0-9]+)?")


def compose_method(name: str, hydra: list[str] = ()) -> DictConfig:
    """The config of method `name` (for methods that take another method as `init`), with
    the command line's `hydra` overrides (its search path)."""
    return compose(config_name="config", overrides=[*hydra, f"method={name}"]).method


class CellConfigs:
    """The config of each cell of a suite: what compose(config_name="config",
    overrides=base + cell) gives, derived from one compose of the root config and the group
    configs each loaded once (a compose costs about 0.1-0.3 s, a derived config under 1 ms).

    A cell's overrides are `method=M`, `dataset=D`, then values (`dataset.frames=null`,
    `trials=40`); they apply after the command line's (`base`), in order, as compose applies
    them, with Hydra's own code, so errors read the same. Where the derivation cannot follow
    compose (a group override besides method and dataset, a group config with a defaults
    list or a package of its own), that cell is composed.
    """

    def __init__(self, base: list[str]):
        self.base = list(base)
        loader = GlobalHydra.instance().config_loader()
        # the repository of the config search path, with the command line's hydra.searchpath
        parsed, self._repo = loader._parse_overrides_and_create_caching_repo("config",
                                                                             self.base)
        self._parser = OverridesParser.create()
        self._parsed = dict(zip(self.base, parsed))
        self._numbers = {}  # `key=` -> an override of it that the parser gave a number
        self._values = [o for o in parsed if not o.is_hydra_override()]
        self._plain: dict[tuple, bool] = {}  # (key, package) -> sets a value (_sets_value)
        self._groups: dict[str, dict | None] = {}
        self._templates: dict[tuple, bytes] = {}  # per (method, dataset) choice, pickled
        self._root = None  # the root config without method and dataset, as a container
        if not any(self._is_group(o) for o in parsed if not o.is_hydra_override()):
            root = compose(config_name="config", overrides=[
                o.input_line for o in parsed if o.is_hydra_override()] + ["~method", "~dataset"])
            self._root = OmegaConf.to_container(root, resolve=False)

    def _is_group(self, override) -> bool:
        return override.package is not None or self._repo.group_exists(override.key_or_group)

    def _override(self, text: str):
        """Override `text` as Hydra's parser gives it; `key=number`, once the parser gave a
        number for `key=`, made from that one (the parser costs a third of a config, and a
        grid has new numbers; its INT and FLOAT tokens are int() and float() of their text)."""
        if text not in self._parsed:
            head, _, value = text.partition("=")
            number = NUMBER.fullmatch(value)
            if number and head in self._numbers:
                self._parsed[text] = dataclasses.replace(
                    self._numbers[head], _value=float(value) if number[2] else int(value),
                    input_line=text)
            else:
                (self._parsed[text],) = self._parser.parse_overrides([text])
                if number:
                    self._numbers[head] = self._parsed[text]
        return self._parsed[text]

    def _sets_value(self, text: str) -> bool:
        """Whether override `text` only sets a value (no hydra key, no config group), looked
        up once per key: the repository's lookup of a group costs a tenth of a config."""
        o = self._override(text)
        key = (o.key_or_group, o.package)
        if key not in self._plain:
            self._plain[key] = not (o.is_hydra_override() or self._is_group(o))
        return self._plain[key]

    def _group(self, path: str) -> dict | None:
        """The group config `path` ('method/para') as a container; None when it is missing
        or uses what only compose handles (a defaults list, its own package)."""
        if path not in self._groups:
            found = self._repo.load_config(path)
            plain = (found is not None and found.header.get("package") is None
                     and "defaults" not in found.config)
            self._groups[path] = (OmegaConf.to_container(found.config, resolve=False)
                                  if plain else None)
        return self._groups[path]

    def __call__(self, overrides: list[str]) -> DictConfig:
        """The config of the cell with `overrides` (method=M, dataset=D, values...); a new
        object each call, which shares nothing with another cell's."""
        choices = [self._override(o) for o in overrides[:2]]
        groups = [self._group(f"{o.key_or_group}/{o.value()}") for o in choices]
        if (self._root is None or [o.key_or_group for o in choices] != ["method", "dataset"]
                or None in groups or not all(map(self._sets_value, overrides[2:]))):
            return compose(config_name="config", overrides=self.base + overrides)
        values = self._values + [self._override(o) for o in overrides[2:]]
        ConfigLoaderImpl.validate_sweep_overrides_legal(values, RunMode.RUN, from_shell=False)
        key = tuple(overrides[:2])
        if key not in self._templates:
            template = OmegaConf.create({**self._root, "method": groups[0],
                                         "dataset": groups[1]})
            OmegaConf.set_struct(template, True)
            # unpickling a config costs an eighth of a deep copy and a fifteenth of a create
            self._templates[key] = pickle.dumps(template, pickle.HIGHEST_PROTOCOL)
        cfg = pickle.loads(self._templates[key])
        ConfigLoaderImpl._apply_overrides_to_config(values, cfg)
        return cfg

    def method(self, name: str) -> DictConfig:
        """The config of method `name` (for methods that take another method as `init`),
        as compose_method gives it."""
        found = self._group(f"method/{name}")
        return (compose_method(name, searchpath(self.base)) if found is None
                else OmegaConf.create(found))


def searchpath(overrides: list[str]) -> list[str]:
    """The `hydra.searchpath` override among a command line's hydra overrides (at most one),
    which every compose in the job must be given to find the configs it adds."""
    return [o for o in overrides if o.split("=", 1)[0].lstrip("+~") == "hydra.searchpath"]


def unresolved(choices: set[tuple[str, str]], overrides: list[str]) -> dict:
    """Why each (group, name) of `choices`, e.g. ("method", "stretch"), cannot be built on
    the config search path with the `hydra.searchpath` of `overrides`: an unknown name (the
    valid ones and the folders searched), or a `_target_` that cannot be imported."""
    loader = GlobalHydra.instance().config_loader()
    _, repo = loader._parse_overrides_and_create_caching_repo("config", searchpath(overrides))
    where = ", ".join(s.full_path() for s in repo.get_sources()
                      if s.provider not in ("hydra", "schema"))
    found = {}
    for group, name in sorted(choices):
        options = repo.get_group_options(group)
        if name not in options:
            found[(group, name)] = (f"unknown {group} {name!r}; valid: {', '.join(options)} "
                                    f"(config search path: {where})")
            continue
        target = repo.load_config(f"{group}/{name}").config.get("_target_")
        try:
            if target is not None:
                import_target(target)
        except ConfigError as exc:
            found[(group, name)] = f"{group} {name}: {exc}"
    return found


def check_cells(cells: list, overrides: list[str], suite: str) -> None:
    """Every cell's method and dataset resolved before any cell runs (`overrides`: the
    command line's hydra overrides): ConfigError naming each cell that cannot run, and why."""
    def choices(cell):
        return [tuple(o.split("=", 1)) for o in cell[0][:2]]

    why = unresolved({c for cell in cells for c in choices(cell)}, overrides)
    failing: dict[str, list[str]] = {}
    for cell in cells:
        for c in choices(cell):
            if c in why:
                failing.setdefault(why[c], []).append(" on ".join(cell_labels(cell[0])))
    if failing:
        count = len({name for names in failing.values() for name in names})
        raise ConfigError(f"suite {suite}: {count} of {len(cells)} cells cannot run, so none "
                          "ran: " + "; ".join(f"{reason}: {', '.join(names)}"
                                             for reason, names in failing.items()))


def write_outputs(out_dir: Path, full: bool = True) -> pd.DataFrame:
    """summary.md (with full=True also the plots and report.html) from the run's
    results.csv; print the summary table."""
    from reports.pages.report import build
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
        from reports.nightly.history import record_run
        from reports.results import load_results

        record_run(cfg.history, load_results(out_dir / "results.csv"), folder=str(out_dir))
    return 0


def run_suite(cfg: DictConfig, out_dir: Path) -> int:
    """Every cell of the suite into one results.csv, then its report and regression check."""
    from bench.suite import allowed_missing, finish_suite, thresholds, write_not_run

    suite = cfg.suite
    if suite.get("advise"):  # not cells: a reference, then every method scored against it
        from bench.advise import run_advice

        return run_advice(cfg, out_dir)
    thresholds(suite)
    allowed_missing(suite)
    looks = looks_of(suite)
    results = ResultsFile(out_dir / "results.csv", sync_seconds=1.0)
    # Command-line overrides apply to every cell, except the choices the cells make; the
    # search path too, for the configs it adds.
    hc = HydraConfig.get()
    base = [o for o in hc.overrides.task
            if o.split("=", 1)[0].lstrip("+~") not in ("suite", "method", "dataset")
            and not o.startswith("suite.")] + searchpath(list(hc.overrides.hydra))
    shard = suite.get("shard")  # one job of a sharded suite: its share of the datasets
    work = shard_work(suite)
    check_cells(work.cells, base, suite.get("name", ""))
    not_run = {}  # cell labels -> why it did not run
    empty = _no_recorded_data(cfg.get("data_root"))
    if empty and any(recorded for _, _, recorded in work.cells):
        if all(recorded for _, _, recorded in suite_cells(suite)):
            raise ConfigError(empty)
        log.warning("the recorded cells do not run: %s", empty)
    configs, cache = CellConfigs(base), SuiteCache()

    def run(i: int, cell: tuple, trials: int, more: bool = False) -> list:
        """Cell number i to `trials` trials (more: after those of an earlier look); its
        new records."""
        overrides, _, recorded = cell
        m, d = cell_labels(overrides)
        if recorded and empty:
            not_run[(m, d)] = empty
            return []
        taken = work.taken_from(cell)
        log.info("[%d/%d] %s on %s%s%s", i, work.own, m, d,
                 f" (to {trials} trials)" if more else "",
                 "" if taken is None else f" (taken over from shard {taken})")
        try:
            return run_cell(configs(overrides + [f"trials={trials}"]
                                    + (["resume=true"] if more else [])),
                            m, d, results, out_dir, configs.method, cache)
        except ConfigError as exc:
            if not recorded:
                raise
            not_run[(m, d)] = " ".join(str(exc).split())
            log.warning("%s on %s did not run: %s", m, d, not_run[(m, d)])
            return []

    try:
        if looks is None:
            for i, cell in enumerate((c for group in work.groups for c in group), 1):
                run(i, cell, cell[1])
        else:
            Looks(looks, results.path if cfg.resume else None).run_groups(
                work.groups, run, lambda cell: cell_labels(cell[0]))
    finally:
        results.sync(force=True)
    ran = (out_dir / "results.csv").exists()
    if not ran and shard is None:
        raise ConfigError(f"no cell of suite {suite.get('name', '')} ran; the first said: "
                          f"{next(iter(not_run.values()), 'nothing')}")
    write_not_run(out_dir, not_run)
    summary = not suite.get("map")  # a map's summary is its map.csv, not a row per cell
    if shard is not None:  # bench.callbacks finishes the suite on the combined table
        if ran and summary:
            write_outputs(out_dir, full=False)
        elif ran:
            print(f"results: {out_dir}")
        return 0
    if summary:
        df = write_outputs(out_dir, full=False)
    else:
        from reports.results import load_results

        df = load_results(out_dir / "results.csv")
    return finish_suite(suite, df, out_dir, cfg.history if cfg.get("record") else None)


def _no_recorded_data(root) -> str | None:
    """Why no recorded cell can run when the data root is absent or empty, else None."""
    from datasets.fetch import data_root

    path = data_root(root)
    if path.is_dir() and any(not p.name.startswith(".") for p in path.iterdir()):
        return None
    return (f"no recorded data in the data root {path}; fetch it with `python -m datasets "
            "fetch all`, or point data_root=PATH or BENCH_DATA_ROOT at a copy")


def execute(cfg: DictConfig) -> int:
    """Run the composed config (a cell or a suite) into Hydra's output folder; the exit
    status. Raises HarnessError (bad input or configuration) with nothing half-made left
    behind: a new run folder is removed, a resumed one keeps its own config."""
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    config = out_dir / "config.yaml"
    previous = config.read_bytes() if config.exists() else None  # a run being resumed
    config.write_text(OmegaConf.to_yaml(cfg, resolve=True))
    made = out_dir / MACHINE_FILE
    new_machine = not made.exists()  # a resumed run keeps the machine it started on
    if new_machine:
        made.write_text(json.dumps(machine(), sort_keys=True) + "\n")
    try:
        return run_suite(cfg, out_dir) if cfg.get("suite") else run_single(cfg, out_dir)
    except HarnessError:
        if previous is not None:
            config.write_bytes(previous)  # e.g. a refused resume: the folder stays that run's
        elif not (out_dir / "results.csv").exists():
            # nothing was computed: leave no half-made run folder behind
            config.unlink(missing_ok=True)
            if new_machine:
                made.unlink(missing_ok=True)
            try:
                out_dir.rmdir()
            except OSError:  # the folder holds other files: not ours to remove
                pass
        raise


def main(cfg: DictConfig) -> int:
    """execute, with a HarnessError as one line on stderr and its exit status."""
    try:
        return execute(cfg)
    except HarnessError as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return exc.exit_code  # in a sweep, the other cells go on
