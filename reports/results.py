"""Reading stored result tables: one results.csv, a run folder or a sweep folder.

Tables are read as text first (so that combining cells copies them unchanged), checked
(schema version, required columns, equal column sets), then typed: numbers as float64
(NaN where empty), the flags mirror_ok and converged as 1.0 / 0.0 / NaN.
"""
from __future__ import annotations

import logging
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd

from bench.kernel import IDENTITY
from bench.types import RESULT_COLUMNS, SCHEMA_VERSION, InputError

log = logging.getLogger(__name__)

RESULTS_FILE = "results.csv"
STATUSES = ("ok", "partial", "failed", "skipped")
#: Older results schemas that read as this one, with the columns they lack (read empty).
TIMINGS = ("completion_seconds", "prepare_seconds")  # schema 4
OUTSIDE = ("truth_px_outside", "outside_entries")  # schema 5 (metric version 2)
OLDER_SCHEMAS = {"4": OUTSIDE, "3": (*TIMINGS, *OUTSIDE),
                 "2": ("coverage", "frame_coverage", "completeness", "auc", *TIMINGS, *OUTSIDE)}
#: Trials with scores: partial ones are scored on the points the method reconstructed.
SCORED = ("ok", "partial")
NUMERIC = ("trial", "seed", "shape_rms", "shape_rms_mirror", "rot_err_deg", "fit_px",
           "reproj_px", "truth_px", "truth_px_outside", "outside_entries", "iterations",
           "seconds", "frames", "points", "points_total",
           "ml_ratio", "ref_seconds", "schema", "coverage", "frame_coverage", "completeness",
           "auc", *TIMINGS)
FLAGS = ("mirror_ok", "converged")
_FLAG_VALUES = {"true": 1.0, "1": 1.0, "1.0": 1.0, "false": 0.0, "0": 0.0, "0.0": 0.0,
                "": np.nan}


def _natural(path: Path) -> list:
    """Sort key that puts sweep cell 2 before cell 10."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", path.as_posix())]


def find_tables(path: str | Path) -> list[Path]:
    """The results.csv files that `path` stands for.

    A file is itself; a folder with a results.csv is a run (or an already combined
    sweep); any other folder is a sweep: every results.csv below it.
    """
    path = Path(path)
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise InputError(f"{path}: no such file or folder; give a results.csv, a run folder "
                         "or a sweep folder")
    if (path / RESULTS_FILE).is_file():
        return [path / RESULTS_FILE]
    return cell_tables(path)


def cell_tables(sweep_dir: str | Path) -> list[Path]:
    """Every results.csv below `sweep_dir` (not its own), in natural order."""
    sweep_dir = Path(sweep_dir)
    found = sorted((p for p in sweep_dir.rglob(RESULTS_FILE) if p.parent != sweep_dir),
                   key=lambda p: _natural(p.relative_to(sweep_dir)))
    if not found:
        raise InputError(f"{sweep_dir}: no {RESULTS_FILE} below it; give a run or sweep "
                         "folder of the harness")
    return found


def read_table(path: Path) -> pd.DataFrame:
    """One results.csv as text (all columns str, empty cells ""), schema checked."""
    try:
        raw = pd.read_csv(path, dtype=str, keep_default_na=False)
    except (OSError, UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise InputError(f"{path}: cannot read a results table ({exc})") from None
    if "schema" not in raw.columns:
        raise InputError(f"{path}: no 'schema' column, so not a results table of this "
                         f"harness (schema {SCHEMA_VERSION} expected)")
    versions = set(raw["schema"].str.strip())
    stale = sorted(versions - {str(SCHEMA_VERSION)} - set(OLDER_SCHEMAS))
    if stale:
        raise InputError(f"{path}: results schema {', '.join(map(repr, stale))}; this version "
                         f"reads schema {SCHEMA_VERSION} (and {', '.join(OLDER_SCHEMAS)}) only: "
                         "rerun the benchmark or use the harness version that wrote it")
    for version in versions & set(OLDER_SCHEMAS):  # e.g. a rerun of an older commit
        raw = raw.assign(**{c: "" for c in OLDER_SCHEMAS[version] if c not in raw.columns})
    missing = [c for c in RESULT_COLUMNS if c not in raw.columns]
    if missing:
        raise InputError(f"{path}: missing result columns {', '.join(missing)}")
    return raw


def concat_tables(paths: list[Path]) -> pd.DataFrame:
    """The text tables of `paths` stacked; they must have the same set of columns."""
    tables = [read_table(p) for p in paths]
    first = tables[0].columns
    for path, table in zip(paths[1:], tables[1:]):
        extra = [c for c in table.columns if c not in first]
        lacking = [c for c in first if c not in table.columns]
        if extra or lacking:
            raise InputError(f"{path}: columns differ from {paths[0]} (only in this one: "
                             f"{', '.join(extra) or '-'}; only in the first: "
                             f"{', '.join(lacking) or '-'}); tables of different layouts "
                             "are not merged")
    return pd.concat([t[first] for t in tables], ignore_index=True)


def typed(raw: pd.DataFrame, where: str = "results") -> pd.DataFrame:
    """A text results table with numbers as float64 and flags as 1.0 / 0.0 / NaN."""
    # whole columns and their distinct values: a map's table has 50,000 rows, and
    # pandas' text methods (strip, lower) loop in Python over every one of them
    df = raw.copy()
    bad_status = sorted(set(pd.unique(df["status"])) - set(STATUSES))
    if bad_status:
        raise InputError(f"{where}: unknown status {', '.join(map(repr, bad_status))}; "
                         f"valid: {', '.join(STATUSES)}")
    for col in NUMERIC:
        if col in df.columns:
            text = df[col]
            values = pd.to_numeric(text, errors="coerce")  # spaces read; blanks: NaN
            unread = text[values.isna() & (text != "")]
            bad = next((v for v in unread if _lost(v)), None)
            if bad is not None:
                raise InputError(f"{where}: column {col}: {bad!r} is not a number")
            df[col] = values.astype(np.float64)
    for col in FLAGS:
        flags = {v: v.strip().lower() for v in pd.unique(df[col])}
        unknown = sorted(set(flags.values()) - set(_FLAG_VALUES))
        if unknown:
            raise InputError(f"{where}: column {col}: {unknown[0]!r} is not true/false")
        df[col] = df[col].map({v: _FLAG_VALUES[f] for v, f in flags.items()}).astype(
            np.float64)
    return df


def _lost(text: str) -> bool:
    """Whether a text that pandas read as NaN held a value: it is neither blank nor NaN."""
    try:
        return not math.isnan(float(text)) if text.strip() else False
    except ValueError:
        return True


def load_raw(path: str | Path) -> pd.DataFrame:
    """The results table(s) that `path` stands for, as text (see find_tables)."""
    return concat_tables(find_tables(path))


def split_identities(raw: pd.DataFrame, where: str = "results") -> pd.DataFrame:
    """The text table with rows of one (dataset, method) label but different identities
    (bench.kernel.IDENTITY: config digest, code version) shown apart: the method label gets
    `(config <digest>)` and/or `(code <commit>)`, and a warning says so. Tables without
    identity columns are returned as they are."""
    cols = [c for c in IDENTITY if c in raw.columns]
    if not cols:
        return raw
    # the counts of all labels at once: a selection per label costs about a millisecond,
    # seconds for the thousands of labels of a map, where none is usually mixed
    labels = raw.groupby(["dataset", "method"], sort=False)
    counts = labels[cols].nunique()
    mixed = counts[(counts > 1).any(axis=1)]
    if mixed.empty:
        return raw
    out, at = raw.copy(), labels.indices
    for (dataset, method), count in mixed.iterrows():
        rows = raw.iloc[at[(dataset, method)]]
        kinds = [c for c in cols if count[c] > 1]
        code = any(c != "config_digest" for c in kinds)
        for _, part in rows.groupby(kinds, sort=False):
            first = part.iloc[0]
            tags = [f"config {first['config_digest'][:8]}"] if "config_digest" in kinds else []
            if code:
                tags.append(f"code {first.get('commit', '')[:10] or first.get('version')}")
            out.loc[part.index, "method"] = f"{method} ({', '.join(tags)})"
        log.warning("%s: %s on %s holds rows made with %d different %s; they are shown apart, "
                    "each label tagged with its own", where, method, dataset,
                    rows.groupby(kinds).ngroups, "code versions" if code else "configs")
    return out


def load_results(path: str | Path) -> pd.DataFrame:
    """Load a results.csv, a run folder or a sweep folder (all results.csv combined).

    Refuses (InputError) a table of another schema version, one that lacks result
    columns, and tables of different column sets. Rows of one label made with different
    configs or code are told apart (split_identities). Returns the typed table.
    """
    df = typed(split_identities(load_raw(path), str(path)), where=str(path))
    log.debug("loaded %d result rows from %s", len(df), path)
    return df


#: The error metrics (all lower-is-better) that statistics and comparisons accept.
METRICS = ("shape_rms", "shape_rms_mirror", "rot_err_deg", "fit_px", "reproj_px", "truth_px")


def metric_for(rows: pd.DataFrame) -> str:
    """shape_rms_mirror; when no scored row has a 3-D score (no 3-D truth), truth_px where
    some row has one (image truth), else fit_px."""
    ok = rows[rows["status"].isin(SCORED)]
    if len(ok) and ok["shape_rms_mirror"].isna().all():
        return "truth_px" if ok["truth_px"].notna().any() else "fit_px"
    return "shape_rms_mirror"


def cost(rows: pd.DataFrame) -> pd.Series:
    """What each trial cost its method, in seconds: `seconds` plus, for a method given
    completed tracks (missing=complete), `completion_seconds`, the time of making the
    completion (charged in full to every method that needs it, also where a suite made it
    once for several)."""
    return rows["seconds"] + rows["completion_seconds"].fillna(0.0)


def errors(rows: pd.DataFrame, metric: str) -> np.ndarray:
    """Errors (n,) of the non-skipped rows: `metric` of scored rows (ok, partial) and +inf
    for failed rows.

    Skipped rows are not trials of the method; a scored row whose metric is empty (the
    score does not apply) is left out too.
    """
    ok = rows.loc[rows["status"].isin(SCORED), metric].to_numpy(dtype=np.float64)
    failed = int((rows["status"] == "failed").sum())
    return np.concatenate([ok[~np.isnan(ok)], np.full(failed, np.inf)])
