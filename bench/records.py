"""Result records and the results.csv they are appended to (docs/results.md).

One row per (method, dataset, trial), long form, one schema (bench.types.SCHEMA_VERSION).
Rows are appended as trials finish, each as one write(2) of a whole line: once it returns
the row is the kernel's, so a killed run keeps every row it finished and no partial one
(`sync` at the end of a cell also puts them on disk, against a power loss).

Every row says what made it (its identity): `config_digest`, a digest of everything in the
cell's config that changes numbers (the method's and the dataset's parameters, the seed,
and `run_params`: the method's and dataset's classes, missing, ml_bound, timeout and, for a
dataset that is not generated, a digest of its data), plus the code version (`version`,
`commit`). Left out because they do not change a row: trials, save, progress, resume,
out_root and where the data lives (the dataset keys in NOT_IDENTITY). resume=true counts a
row as done only when its identity is this run's (ResultsFile.done).
"""
from __future__ import annotations

import csv
import functools
import hashlib
import io
import json
import math
import os
import time
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

from bench.kernel import IDENTITY, file_name, git_output
from bench.types import RESULT_COLUMNS, SCHEMA_VERSION, ConfigError, InputError

EXTRA_COLUMNS = ("points_total", "ml_ratio", "completion_px", "ref_seconds",
                 "completion_seconds", "prepare_seconds", "method_params", "dataset_params",
                 "info", "config_digest", "run_params", "version", "commit", "schema")
#: The columns that hold wall times, which differ between runs of the same config.
TIMINGS = ("seconds", "ref_seconds", "completion_seconds", "prepare_seconds")
#: Dataset parameters that say where the data is or how much memory it may take, not what it
#: is (its digest in run_params covers that): they do not enter the config digest.
NOT_IDENTITY = frozenset({"root", "max_bytes"})
COLUMNS = RESULT_COLUMNS + EXTRA_COLUMNS
_HEADER = (",".join(COLUMNS) + "\n").encode()  # what csv.DictWriter.writeheader writes
_json = json.JSONEncoder(sort_keys=True, default=str).encode  # json.dumps makes one per call


@functools.cache
def package_version() -> str:
    try:
        return metadata.version("affine-bench")
    except metadata.PackageNotFoundError:
        return "unknown"


@functools.cache
def git_commit() -> str:
    """The commit of the source tree the harness runs from, or '' when unknown.

    A tree whose code differs from that commit (tracked files of the packages and
    pyproject.toml; untracked files are not seen) gets `+dirty.` and a digest of the
    difference appended: the same edits give the same version, other edits another."""
    head = git_output("rev-parse", "HEAD")
    if head is None:
        return ""
    commit = head.decode().strip()
    diff = git_output("diff", "HEAD", "--no-ext-diff", "--binary", "--", ":/bench",
                      ":/methods", ":/datasets", ":/reports", ":/pyproject.toml")
    if diff:
        commit += "+dirty." + hashlib.sha256(diff).hexdigest()[:12]
    return commit


def sequence_digest(sequence) -> str:
    """A digest of a sequence's data (name, tracks, camera, truth): the identity of input
    that the config does not determine (a file, recorded data)."""
    h = hashlib.sha256(str(sequence.name).encode())
    truth = sequence.truth
    for a in (sequence.tracks, sequence.K, sequence.principal_point,
              *((truth.points, truth.R, truth.t, truth.images) if truth is not None else ())):
        h.update(b"-" if a is None else repr(a.shape).encode() + a.tobytes())
    return h.hexdigest()[:16]


def identity(method_params: dict, dataset_params: dict, seed: int, run_params: dict) -> dict:
    """The identity fields of a cell's records: run_params and its config_digest."""
    dataset = {k: v for k, v in dataset_params.items() if k not in NOT_IDENTITY}
    text = _json({"method": method_params, "dataset": dataset, "seed": seed, "run": run_params})
    return {"run_params": run_params,
            "config_digest": hashlib.sha256(text.encode()).hexdigest()[:16]}


@dataclass
class Record:
    """One trial's result; metric fields are None where they do not apply."""

    method: str
    dataset: str
    trial: int
    seed: int
    status: str = "ok"          # ok | partial | failed | skipped
    error: str = ""
    shape_rms: float | None = None
    shape_rms_mirror: float | None = None
    mirror_ok: bool | None = None
    rot_err_deg: float | None = None
    fit_px: float | None = None
    reproj_px: float | None = None
    truth_px: float | None = None
    truth_px_outside: float | None = None
    outside_entries: int | None = None
    iterations: int | None = None
    converged: bool | None = None
    seconds: float | None = None
    frames: int | None = None
    points: int | None = None
    coverage: float | None = None
    frame_coverage: float | None = None
    completeness: float | None = None
    auc: float | None = None
    points_total: int | None = None
    ml_ratio: float | None = None
    completion_px: float | None = None
    ref_seconds: float | None = None
    completion_seconds: float | None = None
    prepare_seconds: float | None = None
    method_params: dict = field(default_factory=dict)
    dataset_params: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    config_digest: str = ""
    run_params: dict = field(default_factory=dict)
    version: str = field(default_factory=package_version)
    commit: str = field(default_factory=git_commit)
    schema: int = SCHEMA_VERSION

    def row(self) -> dict:
        """The CSV row: NaN and None are empty, dicts are JSON text."""
        out = {}
        for k, v in vars(self).items():  # not asdict: it deep-copies the dicts on every row
            if isinstance(v, dict):
                v = _json(v) if v else "{}"  # what the encoder gives, for free
            elif v is None or (isinstance(v, float) and math.isnan(v)):
                v = ""
            elif isinstance(v, float):
                v = repr(v)
            out[k] = v
        return out


def scalar_info(info: dict) -> dict:
    """The scalar entries of a method's info (lists and arrays stay out of the CSV)."""
    return {k: v for k, v in info.items() if isinstance(v, (bool, int, float, str))}


def one_line(exc: BaseException) -> str:
    """`Type: message` on one line."""
    text = " ".join(str(exc).split()) or "(no message)"
    return f"{type(exc).__name__}: {text}"


FRESH = "start a fresh folder (another hydra.run.dir, or none for a new dated one)"


def differences(stored: dict, current: dict) -> str:
    """What differs between two rows' identities (CSV text rows), e.g.
    `seed 0 (this run: 7)`, `dataset.D 5 (this run: 3)`, `the code version ...`."""
    out = [] if str(stored["seed"]) == str(current["seed"]) else [
        f"seed {stored['seed']} (this run: {current['seed']})"]
    for column, prefix in (("method_params", "method."), ("dataset_params", "dataset."),
                           ("run_params", "")):
        a, b = json.loads(stored[column] or "{}"), json.loads(current[column] or "{}")
        for key in sorted(set(a) | set(b)):
            if a.get(key) != b.get(key) and not (prefix == "dataset." and key in NOT_IDENTITY):
                what = "the input data" if key == "data" else prefix + key
                out.append(f"{what} {_shown(a, key)} (this run: {_shown(b, key)})")
    code = [stored[k] != current[k] for k in ("version", "commit")]
    if any(code):
        out.append(f"the code version {stored['version']} {stored['commit'] or '-'} (this run: "
                   f"{current['version']} {current['commit'] or '-'})")
    if not out:
        out.append(f"config digest {stored['config_digest']} (this run: "
                   f"{current['config_digest']})")
    return ", ".join(out)


def _shown(params: dict, key: str) -> str:
    return _json(params[key]) if key in params else "unset"


class ResultsFile:
    """results.csv of one run: header once, then whole rows appended and synced; with
    `sync_seconds` (a suite's), synced at most once in that many seconds (sync)."""

    def __init__(self, path: Path, sync_seconds: float = 0.0):
        self.path = Path(path)
        # (method, dataset) -> {identity: (a row of it, its trials)}: the file read once
        self._cells: dict | None = None
        self.sync_seconds = sync_seconds
        self._synced = -math.inf  # time.monotonic() of the last fsync

    def _index(self) -> dict:
        """The file's trials per cell and identity, read on the first call and kept up to
        date by append (so a suite of thousands of cells reads its file once, not once per
        cell). A trailing partial line (a run killed inside a write) is cut off first."""
        if self._cells is not None:
            return self._cells
        self._cells = {}
        if not self.path.exists():
            return self._cells
        data = self.path.read_bytes()
        end = data.rfind(b"\n") + 1
        if end < len(data):
            with open(self.path, "r+b") as fh:
                fh.truncate(end)
        rows = csv.DictReader(io.StringIO(data[:end].decode()))
        if rows.fieldnames and tuple(rows.fieldnames) != COLUMNS:
            self._cells = None
            raise ConfigError(f"{self.path}: its columns are not those of results schema "
                              f"{SCHEMA_VERSION}, so this run cannot add to it; {FRESH}")
        for r in rows:
            self._add(r)
        return self._cells

    def _add(self, row: dict) -> None:
        cell = self._cells.setdefault((row["method"], row["dataset"]), {})
        cell.setdefault(tuple(row[k] for k in IDENTITY), (row, set()))[1].add(int(row["trial"]))

    def done(self, like: Record, resume: bool = True) -> set[int]:
        """The trials of like's cell (method, dataset) already written with like's identity
        (IDENTITY): what resume=true need not compute again.

        Raises ConfigError, naming what differs, when the cell has rows of another identity:
        they are not this run's, and counting them would pass them off as its result; and,
        with resume=False, when the cell has rows at all (a second run appended to them
        would count its trials twice)."""
        cell = self._index().get((like.method, like.dataset), {})
        if not cell:
            return set()
        if not resume:
            raise ConfigError(f"{self.path}: already holds rows of {like.method} on "
                              f"{like.dataset}; add resume=true to continue that run (the "
                              f"same config and code), or {FRESH}")
        want = like.row()
        key = tuple(want[k] for k in IDENTITY)
        for other, (r, _) in cell.items():
            if other != key:
                raise ConfigError(f"{self.path}: resume=true, but its rows of {like.method} on "
                                  f"{like.dataset} were made with {differences(r, want)}; "
                                  f"resume continues only the same config and code: {FRESH}, or "
                                  "resume with that run's settings")
        return set(cell[key][1])

    def append(self, record: Record) -> None:
        row, buf = record.row(), io.StringIO()
        if tuple(row) == COLUMNS:  # the usual case: a csv.writer costs half a DictWriter
            csv.writer(buf, lineterminator="\n").writerow(row.values())
        else:  # e.g. an attribute added to the record: DictWriter rejects it as before
            csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n").writerow(row)
        line = buf.getvalue().encode()
        fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        try:
            if os.fstat(fd).st_size == 0:  # a new or empty file: the header, in the same write
                line = _HEADER + line
            os.write(fd, line)
        finally:
            os.close(fd)
        if self._cells is not None:
            self._add(row)

    def sync(self, force: bool = False) -> None:
        """Flush the file to disk (once per cell: an fsync per row costs more than a trial),
        unless it was flushed less than sync_seconds ago and not `force` (a suite's cells:
        an fsync on a busy disk costs milliseconds, as much as the rest of a small cell's
        harness; a process that ends leaves its rows to the system either way, and resume
        recomputes what a crash of the machine lost)."""
        now = time.monotonic()
        if not force and now - self._synced < self.sync_seconds:
            return
        self._synced = now
        if self.path.exists():
            fd = os.open(self.path, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
