"""A static site of runs: an index, each run's pages, the nightly history.

    python -m reports publish FOLDER ... --out SITE [--history STORE]

SITE/index.html lists the runs (suite, date, commit, machine, methods, datasets, verdict)
and links each one's pages under SITE/runs/<run>/: its report.html (built there when the
run has none, e.g. a merged folder), with the leaderboard, its profile and its ranks where
the run has one (`report.html#leaderboard`), and its map.html for a map. With a history
store (`--history`, default outputs/history.sqlite, where the nightly records itself),
SITE/history.html is the nightly history, and the runs' reports link to it.

Every link is relative and every page self-contained (images embedded), so the site works
from file:// and from any static host. Publishing into an existing site adds the runs it
does not hold yet: a run already there (the same results.csv) keeps its pages, and the
index and the history page are written again. What the index lists is kept in SITE/site.json.
"""
from __future__ import annotations

import hashlib
import json
import logging
import re
import shutil
from datetime import datetime, timezone
from pathlib import Path

import pandas as pd
import yaml

from bench.kernel import MACHINE_FILE, file_name
from bench.types import InputError
from reports.compare import of_two_methods
from reports.nightly import history, regression
from reports.pages.html import STYLE, escape
from reports.pages.report import REPORT_FILE, build
from reports.results import RESULTS_FILE, load_results
from reports.travel.merge import MACHINES_FILE

log = logging.getLogger(__name__)

INDEX_FILE = "index.html"
SITE_FILE = "site.json"
MAP_FILE = "map.html"
RUNS = "runs"
SHOWN = 4  # method or dataset labels listed in the index before "and N more"
_STAMP = re.compile(r"(\d{4}-\d{2}-\d{2})_(\d{2})-(\d{2})-(\d{2})")
_HISTORY_LINK = re.compile(r'<a href="[^"]*">history of the runs</a>')


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def _listed(values) -> str:
    """Labels in order of first appearance, the first SHOWN of them and a count."""
    labels = list(dict.fromkeys(str(v) for v in values))
    shown = ", ".join(labels[:SHOWN])
    return shown + (f" and {len(labels) - SHOWN} more" if len(labels) > SHOWN else "")


def _date(folder: Path) -> str:
    """The run's start as its folder name says (Hydra's default), else its results' time."""
    found = _STAMP.search(folder.name)
    if found:
        return f"{found.group(1)} {found.group(2)}:{found.group(3)}:{found.group(4)}"
    stamp = (folder / RESULTS_FILE).stat().st_mtime
    return datetime.fromtimestamp(stamp, timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")


def _machines(folder: Path) -> str:
    """The machines that made the run: its machine.json, its cells', or a merge's."""
    records = []
    merged = folder / MACHINES_FILE
    if merged.is_file():
        records = list(json.loads(merged.read_text(encoding="utf-8")).values())
    else:
        for path in sorted(folder.rglob(MACHINE_FILE)):
            records.append(json.loads(path.read_text(encoding="utf-8")))
    shown = dict.fromkeys(f"{r.get('node', '?')} ({r.get('cpus', '?')} CPUs, "
                          f"{r.get('cpu', '?')})" for r in records)
    return "; ".join(shown) or "-"


def _suite(folder: Path) -> str:
    """The suite's name from the run's config.yaml, or `-` for a run of cells."""
    config = folder / "config.yaml"
    if not config.is_file():
        return "-"
    suite = (yaml.safe_load(config.read_text(encoding="utf-8")) or {}).get("suite")
    return str(suite.get("name") or "-") if isinstance(suite, dict) else "-"


def _verdict(folder: Path, df: pd.DataFrame) -> str:
    """The regression check's headline, a map's size, the paired comparison's verdict of a
    run of two methods (overall where it has several datasets), else `-`."""
    table = regression.load_verdict(folder)
    if table is not None:
        return f"regression check: {regression.headline(table)}"
    if (folder / MAP_FILE).is_file():
        return f"map: {df['dataset'].nunique()} grid points"
    paired = of_two_methods(df)
    if paired is not None:
        return f"{paired['a']} vs {paired['b']}: {paired['table']['verdict'].iloc[-1]}"
    return "-"


def describe(folder: Path, df: pd.DataFrame) -> dict:
    """The index's row of a run folder."""
    commits = sorted({str(c)[:10] for c in df["commit"].dropna()} - {""})
    return {"suite": _suite(folder), "date": _date(folder), "commit": ", ".join(commits) or "-",
            "machine": _machines(folder), "methods": _listed(df["method"]),
            "datasets": _listed(df["dataset"]), "verdict": _verdict(folder, df),
            "trials": len(df)}


def _run_id(folder: Path, taken: dict[str, str], digest: str) -> str:
    """The run's folder name under SITE/runs, made unique against `taken` (id: digest)."""
    base = file_name(folder.resolve().name, "")
    return base if taken.get(base, digest) == digest else f"{base}-{digest[:8]}"


def _copy_pages(folder: Path, target: Path, has_history: bool) -> dict[str, str]:
    """The run's pages written under `target`; {label: path relative to the site}."""
    target.mkdir(parents=True)
    pages = {}
    link = (f'<a href="../../{history.PAGE_FILE}">history of the runs</a>' if has_history
            else "history of the runs (not published)")
    if (folder / REPORT_FILE).is_file():
        text = (folder / REPORT_FILE).read_text(encoding="utf-8")
        (target / REPORT_FILE).write_text(_HISTORY_LINK.sub(link, text), encoding="utf-8")
    elif not (folder / MAP_FILE).is_file():  # e.g. a merged folder: its report, built here
        build(folder, target, history=f"../../{history.PAGE_FILE}" if has_history else None)
    if (target / REPORT_FILE).is_file():
        pages["report"] = REPORT_FILE
        if 'id="leaderboard"' in (target / REPORT_FILE).read_text(encoding="utf-8"):
            pages["leaderboard"] = f"{REPORT_FILE}#leaderboard"
    if (folder / MAP_FILE).is_file():
        shutil.copyfile(folder / MAP_FILE, target / MAP_FILE)
        pages["map"] = MAP_FILE
    return {label: f"{RUNS}/{target.name}/{path}" for label, path in pages.items()}


def index_html(entries: list[dict], has_history: bool) -> str:
    """The index page: a row per run, newest first, with links to its pages."""
    columns = ("suite", "date", "commit", "machine", "methods", "datasets", "verdict")
    head = "".join(f"<th>{c}</th>" for c in (*columns, "pages"))
    rows = []
    for e in sorted(entries, key=lambda e: e["date"], reverse=True):
        links = " ".join(f'<a href="{escape(path)}">{escape(label)}</a>'
                         for label, path in e["pages"].items())
        cells = "".join(f"<td>{escape(e[c])}</td>" for c in columns)
        rows.append(f"<tr>{cells}<td>{links}</td></tr>")
    nightly = (f'<p><a href="{history.PAGE_FILE}">The nightly history</a>: the trend of '
               "every cell, and the commit range in which a number or a speed moved.</p>\n"
               if has_history else "")
    return ('<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>Benchmark '
            f"runs</title>\n{STYLE}<style>td {{ text-align: left; }}</style></head><body>\n"
            f"<h1>Benchmark runs</h1>\n{nightly}"
            f'<p class="note">{len(entries)} runs. Errors are in the object\'s RMS radii '
            "(shape_rms, shape_rms_mirror) or in pixels (fit_px, truth_px, reproj_px), as "
            "each page says; the verdict is the regression check's for a nightly, the size "
            "of a map, the paired comparison's for a run of two methods.</p>\n"
            f"<table><tr>{head}</tr>\n" + "\n".join(rows) + "\n</table>\n</body></html>\n")


def publish(folders: list[str | Path], out: str | Path,
            store: str | Path | None = None) -> dict:
    """Add the runs of `folders` to the site `out` (see the module docstring); returns
    {"index": path, "added": [run ids], "kept": [run ids already there]}."""
    out = Path(out)
    manifest = out / SITE_FILE
    if out.exists() and any(out.iterdir()) and not manifest.is_file():
        raise InputError(f"{out}: a folder that is not a site of this harness (no "
                         f"{SITE_FILE}); give a new or empty folder, or an earlier site")
    entries = json.loads(manifest.read_text(encoding="utf-8")) if manifest.is_file() else []
    taken = {e["id"]: e["digest"] for e in entries}
    has_history = store is not None and Path(store).is_file()
    found = []
    for folder in map(Path, folders):
        if not (folder / RESULTS_FILE).is_file():
            raise InputError(f"{folder}: no {RESULTS_FILE}; give run or sweep folders of the "
                             "harness (a sweep's combined table is in its folder)")
        found.append((folder, load_results(folder), _digest(folder / RESULTS_FILE)))
    added, kept = [], []
    out.mkdir(parents=True, exist_ok=True)
    for folder, df, digest in found:
        if digest in taken.values():
            kept.append(next(i for i, d in taken.items() if d == digest))
            continue
        run_id = _run_id(folder, taken, digest)
        pages = _copy_pages(folder, out / RUNS / run_id, has_history)
        entries.append({"id": run_id, "digest": digest, **describe(folder, df),
                        "pages": pages})
        taken[run_id] = digest
        added.append(run_id)
    if has_history:
        baseline = regression.BASELINES / "nightly.csv"
        history.write_page(store, out / history.PAGE_FILE,
                           regression.read_baseline(baseline) if baseline.is_file() else None)
    (out / INDEX_FILE).write_text(index_html(entries, (out / history.PAGE_FILE).is_file()),
                                  encoding="utf-8")
    manifest.write_text(json.dumps(entries, indent=1) + "\n", encoding="utf-8")
    return {"index": out / INDEX_FILE, "added": added, "kept": kept}
