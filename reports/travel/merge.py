"""Results tables of several runs, sweeps, shards or machines combined into one.

    python -m reports merge A B ... --out C

Every row keeps what it is (its identity: the labels, bench.kernel.IDENTITY, `run_params`
and the trial) and the machine that made it (the `machine` column of C's results.csv, a
key of C's machines.json; read from each run folder's machine.json, empty where a run
predates it). Rows of one identity that agree are one row. Rows of one identity that
differ are refused, naming both sources, with one exception: rows that differ only in
their timing (the columns named *seconds) and come from two known machines are the same trial timed on each,
and both are kept, apart by machine. The saved reconstructions of every source come along
(C/reconstructions/; a file of the same name but other content goes under
C/sources/<n>/reconstructions/, as a sweep's cells keep theirs apart).

C is an ordinary results folder: the leaderboard, the map, the comparison and the
regression check read it as any other (its extra `machine` column is theirs to ignore).
"""
from __future__ import annotations

import filecmp
import hashlib
import json
import logging
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from bench.kernel import IDENTITY, MACHINE_FILE
from bench.types import InputError
from reports.results import RESULTS_FILE, cell_tables, find_tables, read_table, typed

log = logging.getLogger(__name__)

#: What names a row's time measurements (bench.records.TIMINGS: seconds, ref_seconds, ...;
#: the keys of `info` too): the same trial on another machine (or at another moment)
#: differs there and nowhere else.
TIMING = "seconds"
#: The key of a row: two rows with the same key are results of the same trial.
KEY = ("method", "dataset", *IDENTITY, "run_params", "trial")
MACHINE = "machine"
MACHINES_FILE = "machines.json"


@dataclass
class Merged:
    """What a merge wrote and saw."""

    folder: Path
    rows: int
    sources: int
    duplicates: int = 0  # rows of one identity that agreed, kept once
    apart: list[str] = field(default_factory=list)  # trials kept apart by machine


def machine_key(record: dict | None) -> str:
    """A short key of a machine record (12 hex digits), "" for an unknown machine."""
    if not record:
        return ""
    return hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()[:12]


def _machine_of(table: Path, root: Path) -> dict | None:
    """The machine record of the run whose results.csv is `table`: the nearest
    machine.json from the table's folder up to `root`."""
    folder = table.parent
    while True:
        path = folder / MACHINE_FILE
        if path.is_file():
            try:
                return json.loads(path.read_text(encoding="utf-8"))
            except (OSError, json.JSONDecodeError) as exc:
                raise InputError(f"{path}: not a machine record ({exc})") from None
        if folder == root or folder == folder.parent:
            return None
        folder = folder.parent


def _source_tables(source: Path, machines: dict[str, dict]) -> list[pd.DataFrame]:
    """The text tables of one source, each with its `machine` key and a `_source` (the
    file, for messages); records of machines go into `machines`."""
    root = source if source.is_dir() else source.parent
    known = _known_machines(root)
    out = []
    for path in _tables(source, root):
        raw = read_table(path)
        if MACHINE not in raw.columns:  # an ordinary run: one machine for the table
            record = _machine_of(path, root)
            key = machine_key(record)
            if record:
                machines[key] = record
            raw = raw.assign(**{MACHINE: key})
        else:  # an earlier merge: the machines of its rows
            machines.update({k: v for k, v in _known_machines(path.parent).items()
                             if k in set(raw[MACHINE])})
        out.append(raw.assign(_source=str(path)))
    machines.update({k: v for k, v in known.items() if k not in machines})
    return out


def _tables(source: Path, root: Path) -> list[Path]:
    """The results tables of a source (results.find_tables), but a sweep's cells rather
    than their combined table: the cells know their machines (a cluster's may differ)."""
    paths = find_tables(source)
    if (paths == [root / RESULTS_FILE] and not (root / MACHINE_FILE).is_file()
            and not (root / MACHINES_FILE).is_file()
            and any(p.parent != root for p in root.rglob(RESULTS_FILE))):
        return cell_tables(root)
    return paths


def _known_machines(folder: Path) -> dict[str, dict]:
    path = folder / MACHINES_FILE
    return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}


def _without_timing(info: str) -> str:
    """A row's info (JSON text) without its time measurements (keys ending in seconds)."""
    try:
        parsed = json.loads(info or "{}")
    except json.JSONDecodeError:
        return info
    return json.dumps({k: v for k, v in parsed.items() if not k.endswith(TIMING)},
                      sort_keys=True)


def _stack(tables: list[pd.DataFrame]) -> pd.DataFrame:
    """The tables stacked; they must hold the same set of columns."""
    first = tables[0]
    for table in tables[1:]:
        extra = sorted(set(table.columns) - set(first.columns))
        lacking = sorted(set(first.columns) - set(table.columns))
        if extra or lacking:
            raise InputError(f"{table['_source'].iloc[0]}: columns differ from "
                             f"{first['_source'].iloc[0]} (only in this one: "
                             f"{', '.join(extra) or '-'}; only in the first: "
                             f"{', '.join(lacking) or '-'}); tables of different layouts are "
                             "not merged")
    return pd.concat([t[list(first.columns)] for t in tables], ignore_index=True)


def combine(tables: list[pd.DataFrame]) -> tuple[pd.DataFrame, int, list[str]]:
    """(the merged text table, rows dropped as agreeing duplicates, trials kept apart by
    machine) of the stacked `tables` (each with `machine` and `_source`).

    Raises InputError, naming both sources, for two rows of one identity (KEY) that differ
    in anything but their timing, or only in their timing on the same (or an unknown)
    machine."""
    df = _stack(tables)
    values = [c for c in df.columns if c not in (*KEY, MACHINE, "_source")]
    plain = df.assign(info=df["info"].map(_without_timing)) if "info" in df else df
    untimed = [c for c in values if not c.endswith(TIMING)]
    # exact duplicates (the same row from two sources, or twice from one) are one row
    exact = df.duplicated(subset=[*KEY, *values, MACHINE], keep="first")
    df, plain = df[~exact], plain[~exact]
    apart = []
    clash = df.duplicated(subset=list(KEY), keep=False)
    for _, group in df[clash].groupby(list(KEY), sort=False):
        first = group.iloc[0]
        for i in range(1, len(group)):
            other = group.iloc[i]
            p_first, p_other = plain.loc[first.name], plain.loc[other.name]
            changed = [c for c in untimed if p_first[c] != p_other[c]]
            where = (f"{first['method']} on {first['dataset']}, trial {first['trial']} "
                     f"(config {first['config_digest'][:8]})")
            if changed:
                c = changed[0]
                raise InputError(
                    f"{first['_source']} and {other['_source']} both hold {where} with "
                    f"different {', '.join(changed)} ({c}: {first[c]!r} vs {other[c]!r}); "
                    "rows of one identity must agree: merge one of them")
            if not first[MACHINE] or not other[MACHINE] or first[MACHINE] == other[MACHINE]:
                same = "an unknown machine" if not (first[MACHINE] and other[MACHINE]) \
                    else "the same machine"
                raise InputError(
                    f"{first['_source']} and {other['_source']} both hold {where}, timed "
                    f"twice on {same}; rows of one identity must agree: merge one of them")
            apart.append(f"{where}: timed on machines {first[MACHINE]} "
                         f"({first['_source']}) and {other[MACHINE]} ({other['_source']})")
    return df.reset_index(drop=True), int(exact.sum()), apart


def _copy_reconstructions(sources: list[Path], out: Path) -> int:
    """Copy every source's reconstructions/*.npz into out/reconstructions (clashes of name
    with other content into out/sources/<n>/reconstructions); the number copied."""
    copied = 0
    for n, source in enumerate(sources):
        root = source if source.is_dir() else source.parent
        for path in sorted(root.rglob("reconstructions/*.npz")):
            target = out / "reconstructions" / path.name
            if target.exists():
                if filecmp.cmp(path, target, shallow=False):
                    continue
                target = out / "sources" / str(n) / "reconstructions" / path.name
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(path, target)
            copied += 1
    return copied


def merge(sources: list[str | Path], out: str | Path) -> Merged:
    """Merge the results of `sources` (results.csv files, run, sweep or merged folders)
    into the new folder `out`: results.csv, machines.json and the reconstructions.
    Everything is written into a temporary folder first, so a refusal leaves nothing."""
    sources, out = [Path(s) for s in sources], Path(out)
    if len(sources) < 2:
        raise InputError("merge: give two or more results (runs, sweeps, shards or merged "
                         "folders)")
    if out.exists() and any(out.iterdir()):
        raise InputError(f"{out}: already exists and is not empty; give a new folder to "
                         "--out")
    machines: dict[str, dict] = {}
    tables = [t for s in sources for t in _source_tables(s, machines)]
    merged, duplicates, apart = combine(tables)
    merged = merged.drop(columns="_source")
    typed(merged.drop(columns=MACHINE), where=str(out))  # refuse garbage before writing
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out.parent, prefix=f".{out.name}.") as tmp:
        work = Path(tmp)
        merged.to_csv(work / RESULTS_FILE, index=False)
        used = set(merged[MACHINE]) - {""}
        (work / MACHINES_FILE).write_text(json.dumps(
            {k: machines[k] for k in sorted(used)}, indent=1, sort_keys=True) + "\n")
        copied = _copy_reconstructions(sources, work)
        if out.exists():
            out.rmdir()
        work.rename(out)
        work.mkdir()  # for TemporaryDirectory's clean-up
    log.info("merged %d rows of %d sources into %s (%d reconstructions)", len(merged),
             len(sources), out, copied)
    return Merged(out, len(merged), len(sources), duplicates, apart)
