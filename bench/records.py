"""Result records and the results.csv they are appended to (DESIGN.md "Results").

One row per (method, dataset, trial), long form, one schema (bench.types.SCHEMA_VERSION).
Rows are appended as trials finish, each as one write(2) of a whole line: once it returns
the row is the kernel's, so a killed run keeps every row it finished and no partial one
(`sync` at the end of a cell also puts them on disk, against a power loss).
"""
from __future__ import annotations

import csv
import functools
import io
import json
import math
import os
import re
import subprocess
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

from bench.types import RESULT_COLUMNS, SCHEMA_VERSION, ConfigError, InputError

EXTRA_COLUMNS = ("points_total", "ml_ratio", "completion_px", "ref_seconds", "method_params",
                 "dataset_params", "info", "version", "commit", "schema")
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
    """The commit of the source tree the harness runs from, or '' when unknown."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent,
                             capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return ""
    return out.stdout.strip() if out.returncode == 0 else ""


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
    iterations: int | None = None
    converged: bool | None = None
    seconds: float | None = None
    frames: int | None = None
    points: int | None = None
    points_total: int | None = None
    ml_ratio: float | None = None
    completion_px: float | None = None
    ref_seconds: float | None = None
    method_params: dict = field(default_factory=dict)
    dataset_params: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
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


_UNSAFE = re.compile(r"[^A-Za-z0-9._,=+@\[\]-]")


def file_name(label: str, suffix: str) -> str:
    """`label` + `suffix` as one file name inside its folder: every character outside
    letters, digits and ._,=+@[]- (path separators above all) becomes '_'."""
    name = _UNSAFE.sub("_", label)
    if name.strip(".") == "":
        raise InputError(f"{label!r} cannot be a file name")
    return name + suffix


def scalar_info(info: dict) -> dict:
    """The scalar entries of a method's info (lists and arrays stay out of the CSV)."""
    return {k: v for k, v in info.items() if isinstance(v, (bool, int, float, str))}


def one_line(exc: BaseException) -> str:
    """`Type: message` on one line."""
    text = " ".join(str(exc).split()) or "(no message)"
    return f"{type(exc).__name__}: {text}"


class ResultsFile:
    """results.csv of one run: header once, then whole rows appended and synced."""

    def __init__(self, path: Path):
        self.path = Path(path)

    def done(self) -> set[tuple[str, str, int]]:
        """(method, dataset, trial) of the rows already written, for resume=true.

        A trailing partial line (a run killed inside a write) is cut off first."""
        if not self.path.exists():
            return set()
        data = self.path.read_bytes()
        end = data.rfind(b"\n") + 1
        if end < len(data):
            with open(self.path, "r+b") as fh:
                fh.truncate(end)
        rows = csv.DictReader(io.StringIO(data[:end].decode()))
        if rows.fieldnames and tuple(rows.fieldnames) != COLUMNS:
            raise ConfigError(f"{self.path}: its columns are not those of schema "
                              f"{SCHEMA_VERSION}; resume needs a results.csv of this version")
        return {(r["method"], r["dataset"], int(r["trial"])) for r in rows}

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

    def sync(self) -> None:
        """Flush the file to disk (once per cell: an fsync per row costs more than a trial)."""
        if self.path.exists():
            fd = os.open(self.path, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
