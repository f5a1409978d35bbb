"""The performance benchmark: `python -m bench.perf [options]`.

For each size (M frames, N points) it draws a complete synthetic perspective scene (the
`approach` motion of datasets.synthetic, 1 px noise) and times every method two ways
against two references timed in the same run on the same centred measurement matrix W
(2M, N), with one BLAS thread as `python -m bench` runs the methods:

- pass: `W @ G` with G a random (N, 8) matrix, one read of W, the memory-bound floor;
- svd:  numpy.linalg.svd(W, full_matrices=False), the thin SVD a factorization needs
  (skipped above --svd-max entries of W, e.g. at 1000 x 20000, where it takes minutes).

Warm (a lower bound): `reconstruct` in this process, the median of --repeats timings after
a warm-up, each of enough calls to last 20 ms. Cold (what a user gets): through the
command line, `seconds` as results.csv reports it: at 11 x 50 the median trial of a
`python -m bench dataset=approach trials=--cold-trials` run, at the other sizes one
trial of the scene read from a file (`dataset=file dataset.path=... trials=1`); its
references are timed just before and after the run.

Peak memory is tracemalloc's peak during one more warm call, as a multiple of W's bytes
(2 M N 8). At the smallest size it also measures the runner's own per-trial overhead:
bench.runner.run_trial minus the method's `seconds`, and dataset.sequence; and the
harness's own cost per cell of a suite (deriving the cell's config, building the method
and dataset, its identity and resume check, the progress bar, the sync), as the wall of a
one-trial cell minus one trial. --main-job K times the wall of `python -m bench
method=symmetric dataset=approach` K times, each run followed by one of a process that only
imports hydra, numpy, pandas and matplotlib.pyplot (the floor of any such command).
--suite NAME runs `python -m bench suite=NAME` (with --suite-args, as --shards side-by-side
shards) and gives its overhead: the CPU seconds of all its processes (getrusage of the
waited children: the command, its shards, the report process) over the sum of its methods'
`seconds` and the harness's `prepare_seconds` (results.csv), beside the load average;
and the time of building its report again. Writes
perf.md (tables, machine, library versions) and perf.png (log-log warm time vs M x N) to
--out. With --check the exit status is 1 when a performance target is missed:

- orthographic, weak, para, symmetric within 10 passes at 1000 x 20000, warm and cold
  (one trial from a file), with peak memory within 2 W;
- affine_iterative within (iterations + 1) x 10 passes at 1000 x 20000 (warm);
- those four within 10 SVDs at 11 x 50, warm and cold (the median trial);
- the runner's overhead per trial below the method's own time at 11 x 50;
- the harness's own cost per cell of a suite at most 10 ms, its config's CPU at most 2 ms;
- the main job within 1.1 times the wall of the import-only process (medians of
  --main-job interleaved runs);
- a suite's CPU seconds within 1.3 times its methods' and preparation's seconds, and its
  report built within 5 s (at 58 cells; --suite).
"""
from __future__ import annotations

import argparse
import csv
import io
import logging
import math
import os
import platform
import resource
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from contextlib import redirect_stdout
from dataclasses import dataclass, field
from pathlib import Path

# One BLAS thread, as `python -m bench` runs the methods (set these to change it); before
# numpy is imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import scipy  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from bench.records import ResultsFile  # noqa: E402
from bench.runner import build, run_trial  # noqa: E402
from bench.types import Sequence  # noqa: E402
from datasets.seqfile import save_sequence  # noqa: E402
from datasets.synthetic import Approach  # noqa: E402
from methods.core import measurement_matrix  # noqa: E402

log = logging.getLogger(__name__)

METHODS = ("orthographic", "weak", "para", "symmetric", "affine_iterative", "colmap")
ITERATIVE = {"affine_iterative", "colmap"}
PLAIN = ("orthographic", "weak", "para", "symmetric")
MAIN_JOB = ("method=symmetric", "dataset=approach")
MAIN_JOB_RATIO = 1.1  # of the wall of a process that only imports what it needs
IMPORTS = "import hydra, numpy, pandas, matplotlib.pyplot"
CELL_LIMIT = 0.010  # seconds of the harness's own per cell of a suite
CONFIG_LIMIT = 0.002  # CPU seconds of deriving a suite cell's config (bench.app.CellConfigs)
SUITE_RATIO = 1.3  # a suite's CPU seconds over its methods' and preparation's seconds
REPORT_LIMIT = 5.0  # seconds to build a suite's report (of up to REPORT_CELLS cells)
REPORT_CELLS = 58
CONF = Path(__file__).parent / "conf" / "method"


def size_of(text: str) -> tuple[int, int]:
    """'MxN' -> (M, N)."""
    try:
        m, n = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size {text!r}: expected MxN, e.g. 100x2000") from None
    return m, n


def scene(frames: int, points: int, rng: np.random.Generator) -> Sequence:
    """The `approach` sequence (datasets.synthetic.Approach defaults) at this size."""
    return Approach(frames=frames, points=points).sequence(rng)


def calls_per_timing(fn, least: float) -> int:
    """How many fn() calls fill `least` seconds (after the call that measures it)."""
    t0 = time.perf_counter()
    fn()
    return max(1, int(least / max(time.perf_counter() - t0, 1e-9)))


def timed(fn, number: int) -> float:
    """Wall seconds per call of `number` fn() calls."""
    t0 = time.perf_counter()
    for _ in range(number):
        fn()
    return (time.perf_counter() - t0) / number


def median_seconds(fn, repeats: int, least: float = 0.02) -> tuple[float, object]:
    """Median wall seconds per fn() call over `repeats` timings after one warm-up call; each
    timing runs fn as many times as fill `least` seconds (as timeit's autorange does), since
    single sub-millisecond calls on a shared machine are too noisy to compare. Also the
    value of fn()."""
    value = fn()
    number = calls_per_timing(fn, least)
    return statistics.median(timed(fn, number) for _ in range(repeats)), value


def paired_seconds(fn, refs: dict, repeats: int, least: float = 0.02
                   ) -> tuple[float, dict, object]:
    """median_seconds of fn, and its median ratio to each reference in refs (name ->
    callable) with every timing of fn followed by one of each reference: the machine's
    drift (other tenants, clock changes) then cancels from the ratios."""
    value = fn()
    number = calls_per_timing(fn, least)
    ref_numbers = {k: calls_per_timing(r, least) for k, r in refs.items()}
    own, ratios = [], {k: [] for k in refs}
    for _ in range(repeats):
        t = timed(fn, number)
        own.append(t)
        for k, r in refs.items():
            ratios[k].append(t / timed(r, ref_numbers[k]))
    return (statistics.median(own), {k: statistics.median(v) for k, v in ratios.items()},
            value)


def peak_bytes(fn) -> int:
    """tracemalloc's peak of the allocations fn() makes (numpy reports its buffers)."""
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@dataclass
class Row:
    size: tuple[int, int]
    name: str
    seconds: float = math.nan
    peak: float = math.nan        # multiple of W's bytes
    ratio: dict = field(default_factory=dict)  # reference name -> paired time ratio
    iterations: int | None = None
    note: str = ""
    cold: float = math.nan        # `seconds` through the command line
    cold_ratio: dict = field(default_factory=dict)


@dataclass
class Result:
    rows: list[Row] = field(default_factory=list)
    overhead: dict = field(default_factory=dict)
    main_job: list[float] = field(default_factory=list)  # wall seconds per run
    imports: list[float] = field(default_factory=list)  # the import-only run after each
    cell: dict = field(default_factory=dict)  # the harness's own seconds per suite cell
    suites: list[dict] = field(default_factory=list)  # suite_run of each --suite
    load: tuple = (math.nan, math.nan)  # 1-minute load average before and after the suites

    def get(self, size, name) -> Row | None:
        return next((r for r in self.rows if r.size == size and r.name == name), None)


def method_of(name: str):
    node = OmegaConf.load(CONF / f"{name}.yaml")
    return build(node, f"method {name!r}")


def references(size, seq: Sequence, repeats, svd_max, rng) -> tuple[list[Row], dict]:
    """The pass (W @ G, G (N, 8)) and thin-SVD rows for the centred W (2M, N) of seq, and
    the references as callables (name -> fn)."""
    W, _ = measurement_matrix(seq.tracks)
    G = rng.standard_normal((W.shape[1], 8))
    refs = {"pass": lambda: W @ G}
    rows = [Row(size, "pass", median_seconds(refs["pass"], repeats)[0])]
    if W.size <= svd_max:
        refs["svd"] = lambda: np.linalg.svd(W, full_matrices=False)
        rows.append(Row(size, "svd", median_seconds(refs["svd"], max(1, min(repeats, 3)))[0]))
    else:
        rows.append(Row(size, "svd", note=f"skipped: W has {W.size} > --svd-max entries"))
    for row in rows:
        row.ratio = {r.name: row.seconds / r.seconds for r in rows if math.isfinite(r.seconds)}
    return rows, refs


def run_bench(args: list[str], folder: Path) -> list[dict]:
    """The rows of results.csv (as text) of `python -m bench ARGS` run into `folder`, in a
    child process with this one's environment (one BLAS thread)."""
    r = subprocess.run([sys.executable, "-m", "bench", *args, "progress=false",
                        f"hydra.run.dir={folder}"], capture_output=True, text=True)
    if r.returncode:
        lines = r.stderr.strip().splitlines() or [f"exit status {r.returncode}"]
        raise RuntimeError(lines[-1])
    with open(folder / "results.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def cold_seconds(name: str, size, data: Path | None, trials: int, refs: dict,
                 repeats: int, folder: Path) -> tuple[float, dict]:
    """`seconds` of method `name` through the command line: one trial of the sequence file
    `data`, or (data None) the median ok trial of a `trials`-trial run of `approach` at
    `size`; and its ratio to each reference, timed before and after the run (the mean of the two
    medians)."""
    before = {k: median_seconds(r, repeats)[0] for k, r in refs.items()}
    dataset = (["dataset=file", f"dataset.path={data}", "trials=1"] if data is not None else
               ["dataset=approach", f"dataset.frames={size[0]}", f"dataset.points={size[1]}",
                f"trials={trials}"])
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        rows = run_bench([f"method={name}", *dataset], Path(tmp) / "run")
    ok = [float(r["seconds"]) for r in rows if r["status"] == "ok"]
    if not ok:
        raise RuntimeError(f"no trial ok; {rows[0]['status']}: {rows[0]['error']}")
    seconds = statistics.median(ok)
    ratio = {k: seconds / ((before[k] + median_seconds(r, repeats)[0]) / 2)
             for k, r in refs.items()}
    return seconds, ratio


def wall(command: list[str]) -> float:
    """Wall seconds of a child process running `command` (which must succeed)."""
    t0 = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True)
    return time.perf_counter() - t0


def main_job(runs: int, folder: Path) -> tuple[list[float], list[float]]:
    """Wall seconds of each of `runs` runs of `python -m bench method=symmetric
    dataset=approach` (the default config's trials; outputs into a temporary folder), and
    of the process that only imports IMPORTS run right after each (interleaved: the
    machine's drift hits both alike)."""
    walls, imports = [], []
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        for i in range(runs):
            t0 = time.perf_counter()
            run_bench(list(MAIN_JOB), Path(tmp) / str(i))
            walls.append(time.perf_counter() - t0)
            imports.append(wall([sys.executable, "-c", IMPORTS]))
    return walls, imports


def cell_overhead(repeats: int, folder: Path, trials: int = 5) -> dict:
    """The harness's own seconds per cell of a suite, in this process: the wall of a
    one-trial cell (its config derived by bench.app.CellConfigs, then bench.runner.run_cell:
    building the method and dataset, the identity, the resume check, the progress bar, the
    sync, into one results file synced at most once a second, as a suite's) minus one
    trial, where a trial is the wall of a `trials`-trial cell less that of a one-trial
    cell over trials - 1; `orthographic` on `approach` (11 x 50), each cell with
    its own noise level, so that, as in a grid of datasets, each builds its dataset (the
    method is built once, as a suite does). Medians of `repeats` pairs, in wall seconds and
    in this process's CPU seconds (which a loaded machine's other processes do not
    stretch); and, for comparison, the CPU seconds of one Hydra compose of such a cell's
    config (what a suite paid per cell before it derived them)."""
    from hydra import compose, initialize_config_module

    import bench.__main__  # noqa: F401 - the run_name resolver of the config
    from bench.app import CellConfigs
    from bench.cache import SuiteCache
    from bench.runner import run_cell

    derived = []  # CPU seconds of each cell's config alone

    def cell(n: int, i: int) -> tuple[float, float]:
        t0, c0 = time.perf_counter(), time.process_time()
        cfg = configs(["method=orthographic", "dataset=approach", f"trials={n}",
                       f"dataset.noise={1 + (n * repeats + i) / 1000}", "progress=false"])
        derived.append(time.process_time() - c0)
        run_cell(cfg, "orthographic", f"approach {n} {i}", results, folder, configs.method,
                 cache)
        return time.perf_counter() - t0, time.process_time() - c0

    with initialize_config_module("bench.conf", version_base="1.3"):
        configs, cache = CellConfigs([]), SuiteCache()
        results = ResultsFile(folder / "cells.csv", sync_seconds=1.0)  # as a suite's
        cell(1, -1)  # the first cell imports the method and dataset modules
        one, many, composed = [], [], []
        for i in range(repeats):
            one.append(cell(1, i))
            many.append(cell(trials, i))
            c0 = time.process_time()
            compose(config_name="config", overrides=["method=orthographic", "dataset=approach",
                                                     "trials=1", "dataset.noise=0.5"])
            composed.append(time.process_time() - c0)
    results.path.unlink()
    out = {}
    for k, what in enumerate(("", "cpu ")):
        a = statistics.median(t[k] for t in one)
        trial = max(statistics.median(t[k] for t in many) - a, 0.0) / (trials - 1)
        out.update({f"{what}cell": a - trial, f"{what}trial": trial,
                    f"{what}one-trial cell": a})
    out["cpu compose"] = statistics.median(composed)
    out["cpu config"] = statistics.median(derived[1:])  # after the first, which loads
    return out


def suite_command(name: str, run: Path, shards: int, extra: list[str]) -> list[str]:
    """`python -m bench suite=NAME` into `run`, in one process, or (shards > 1) as the
    multirun of that many shards on local processes side by side (docs/map.md)."""
    head = [sys.executable, "-m", "bench"]
    if shards == 1:
        return [*head, f"suite={name}", "progress=false", f"hydra.run.dir={run}", *extra]
    return [*head, "-m", f"suite={name}", f"suite.shards={shards}",
            f"suite.shard=range({shards})", "hydra/launcher=joblib",
            f"hydra.launcher.n_jobs={shards}", "progress=false", f"hydra.sweep.dir={run}",
            *extra]


def children_cpu() -> float:
    """User and system CPU seconds of this process's children that have ended and been
    waited for, and of theirs (getrusage counts a waited child's own waited children)."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def reference_ms(seconds: float = 0.5) -> float:
    """The median time of bench.runner's reference call (a small factorization) over
    `seconds`, in ms: the machine's speed at the time, beside a suite's wall (this
    machine's speed drifts by more than half between quiet spells)."""
    from bench.runner import _reference

    times, end = [], time.perf_counter() + seconds
    while time.perf_counter() < end:
        t0 = time.perf_counter()
        _reference()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def suite_run(name: str, folder: Path, shards: int = 1, extra: list[str] = ()) -> dict:
    """`python -m bench suite=NAME` (suite_command) into `folder`: its wall; the CPU seconds
    of all its processes (the command, its shards, the report process); its cells; the sum
    of its methods' `seconds` and of the harness's `prepare_seconds`; its exit status; and
    the seconds of building its report again in this process (the map's map.csv and
    map.html, or reports.report.build: tables, plots, report.html)."""
    from reports.map.grid import MAP_FILE, build_map
    from reports.pages.report import build as build_report
    from reports.results import load_results

    run = folder / f"suite-{name}"
    speed = reference_ms()
    cpu, t0 = children_cpu(), time.perf_counter()
    r = subprocess.run(suite_command(name, run, shards, list(extra)), capture_output=True,
                       text=True)
    seconds, cpu = time.perf_counter() - t0, children_cpu() - cpu
    speed = (speed, reference_ms())
    if r.returncode not in (0, 1):  # 1: a regression, still a timed run
        lines = r.stderr.strip().splitlines() or [f"exit status {r.returncode}"]
        raise RuntimeError(f"suite={name}: {lines[-1]}")
    df = load_results(run)
    t0 = time.perf_counter()
    if (run / MAP_FILE).is_file():
        build_map(run)
    else:
        build_report(run)
    report = time.perf_counter() - t0
    return {"suite": " ".join([name, *extra]), "shards": shards, "wall": seconds, "cpu": cpu,
            "methods": float(df["seconds"].sum()), "prepare": float(df["prepare_seconds"].sum()),
            "cells": int(df.groupby(["method", "dataset"]).ngroups), "trials": len(df),
            "status": r.returncode, "report": report, "speed": speed}


def measure_size(size, names, repeats, svd_max, colmap_max, rng, cold_trials=0,
                 folder: Path | None = None) -> list[Row]:
    """The rows of one size; with a folder also the cold figures (one trial from a file
    written there, or with cold_trials the median trial of a run of that many)."""
    M, N = size
    seq = scene(M, N, rng)
    w_bytes = 2 * M * N * 8
    rows, refs = references(size, seq, repeats, svd_max, rng)
    data = None
    if folder is not None and not cold_trials:
        data = folder / f"cold-{M}x{N}.npz"
        save_sequence(seq, data)
    for name in names:
        row = Row(size, name)
        rows.append(row)
        if name == "colmap" and M * N > colmap_max[0] * colmap_max[1]:
            row.note = f"skipped: larger than --colmap-max {colmap_max[0]}x{colmap_max[1]}"
            continue
        try:
            method = method_of(name)
            reps = 1 if name == "colmap" else repeats
            row.seconds, row.ratio, rec = paired_seconds(lambda: method.reconstruct(seq),
                                                         refs, reps)
            row.iterations = rec.info.get("iterations")
            del rec
            row.peak = peak_bytes(lambda: method.reconstruct(seq)) / w_bytes
        except Exception as exc:  # noqa: BLE001 - a method that fails is a reported value
            row.note = f"failed: {type(exc).__name__}: {' '.join(str(exc).split())}"[:160]
        if folder is not None and name != "colmap" and not row.note:
            try:
                row.cold, row.cold_ratio = cold_seconds(name, size, data, cold_trials, refs,
                                                        repeats, folder)
            except Exception as exc:  # noqa: BLE001 - reported like a warm failure
                row.note = f"cold failed: {' '.join(str(exc).split())}"[:160]
        log.info("%dx%d %s: %.4g s, cold %.4g s %s", M, N, name, row.seconds, row.cold,
                 row.note)
    if data is not None:
        data.unlink()
    return rows


def runner_overhead(names, repeats, rng, folder: Path) -> dict:
    """The runner's own seconds per trial at 11 x 50, per method: dataset.sequence (the
    `approach` dataset) + run_trial minus the method's `seconds` (checks, scoring, the
    record) + ResultsFile.append (one CSV row, synced); and the three parts."""
    dataset = Approach(frames=11, points=50)
    gen, seq = median_seconds(lambda: dataset.sequence(rng), repeats)
    results = ResultsFile(folder / "perf-records.csv")
    out = {"dataset.sequence": gen}
    template = dict(method="m", dataset="approach", trial=0, seed=0)
    for name in names:
        if name in ITERATIVE:
            continue
        try:
            method = method_of(name)
        except Exception:  # noqa: BLE001 - reported in the timing table already
            continue
        trial, record = [], []
        for _ in range(repeats + 1):
            t0 = time.perf_counter()
            rec, _ = run_trial(method, seq, template, "block")
            t1 = time.perf_counter()
            results.append(rec)
            record.append(time.perf_counter() - t1)
            trial.append(t1 - t0 - (rec.seconds or 0.0))
        out[f"{name}: run_trial - seconds"] = statistics.median(trial[1:])
        out[f"{name}: append"] = statistics.median(record[1:])
        out[name] = gen + out[f"{name}: run_trial - seconds"] + out[f"{name}: append"]
    results.path.unlink(missing_ok=True)
    return out


def targets(res: Result, small, large) -> list[tuple[str, float, float, bool]]:
    """(target, measured, limit, met) for the performance targets (module docstring) that
    this run measured."""
    out = []

    def add(what, value, limit):
        if value is not None and math.isfinite(value):
            out.append((what, value, limit, value <= limit))

    if large is not None:
        at = f"at {large[0]}x{large[1]}"
        for name in (*PLAIN, "affine_iterative"):
            row = res.get(large, name)
            if row is None:
                continue
            factor = 10.0 * ((row.iterations or 0) + 1 if name == "affine_iterative" else 1)
            add(f"{name} time / pass {at}", row.ratio.get("pass"), factor)
            if name != "affine_iterative":
                add(f"{name} cold time / pass {at} (one trial from a file)",
                    row.cold_ratio.get("pass"), 10.0)
                add(f"{name} peak memory / W {at}", row.peak, 2.0)
    if small is not None:
        at = f"at {small[0]}x{small[1]}"
        for name in PLAIN:
            row = res.get(small, name)
            if row is None:
                continue
            add(f"{name} time / svd {at}", row.ratio.get("svd"), 10.0)
            add(f"{name} cold median trial / svd {at}", row.cold_ratio.get("svd"), 10.0)
            if name in res.overhead and row.seconds > 0:
                add(f"runner overhead / {name} time {at}", res.overhead[name] / row.seconds,
                    1.0)
    if res.cell:
        add("harness seconds per suite cell", res.cell["cell"], CELL_LIMIT)
        add("harness CPU seconds per suite cell", res.cell["cpu cell"], CELL_LIMIT)
        add("CPU seconds of a suite cell's config", res.cell["cpu config"], CONFIG_LIMIT)
    if res.main_job:
        add(f"main job wall / import-only wall (medians of {len(res.main_job)})",
            statistics.median(res.main_job) / statistics.median(res.imports), MAIN_JOB_RATIO)
    for run in res.suites:
        add(f"suite={run['suite']} ({run['shards']} process(es)): CPU / (methods + "
            "preparation)", overhead(run), SUITE_RATIO)
        if run["cells"] <= REPORT_CELLS:
            add(f"suite={run['suite']} report seconds ({run['cells']} cells)", run["report"],
                REPORT_LIMIT)
    return out


def overhead(run: dict) -> float:
    """A suite_run's CPU seconds over its methods' and preparation's seconds."""
    return run["cpu"] / (run["methods"] + run["prepare"])


def machine() -> list[str]:
    buf = io.StringIO()
    with redirect_stdout(buf):
        np.show_config()
    blas = [ln.strip() for ln in buf.getvalue().splitlines()
            if any(k in ln for k in ("name:", "version:", "openblas configuration"))]
    return [f"- platform: {platform.platform()}, Python {platform.python_version()}",
            f"- CPUs: {os.cpu_count()}; processor: {platform.processor() or platform.machine()}",
            f"- numpy {np.__version__}, scipy {scipy.__version__}; OPENBLAS_NUM_THREADS="
            f"{os.environ.get('OPENBLAS_NUM_THREADS')}",
            f"- BLAS/LAPACK (numpy.show_config): {'; '.join(blas[:6])}"]


def fmt(v: float, digits: int = 3) -> str:
    return "" if v is None or not math.isfinite(v) else f"{v:.{digits}g}"


def markdown(res: Result, sizes, small, large, command: str, cold_trials: int) -> str:
    lines = ["# Performance", "", f"Command: `{command}`", "", *machine(), ""]
    if sizes:
        lines += [
            "Warm (a lower bound): medians per call after a warm-up (each timing of enough "
            "calls to last 20 ms); a method's ratios are medians of paired timings, each of "
            "its timings followed by one of each reference of the same size, so that the "
            "machine's drift cancels; peak is tracemalloc's peak during one call over W's "
            "bytes (2 M N 8). Cold (what a user gets): `seconds` from results.csv of "
            "`python -m bench`, at 11x50 the median trial of "
            f"`dataset=approach trials={cold_trials}`, at the other sizes one trial of the "
            "scene read from a file (`dataset=file dataset.path=... trials=1`); its ratios "
            "are to the references timed just before and after that run.", "",
            "| size (M x N) | what | seconds | / pass | / svd | cold seconds | cold / pass | "
            "cold / svd | peak / W | iterations | note |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
    for size in sizes:
        for r in (x for x in res.rows if x.size == size):
            lines.append(f"| {size[0]}x{size[1]} | {r.name} | {fmt(r.seconds, 4)} | "
                         f"{fmt(r.ratio.get('pass'))} | {fmt(r.ratio.get('svd'))} | "
                         f"{fmt(r.cold, 4)} | {fmt(r.cold_ratio.get('pass'))} | "
                         f"{fmt(r.cold_ratio.get('svd'))} | "
                         f"{fmt(r.peak)} | {'' if r.iterations is None else r.iterations} | "
                         f"{r.note} |")
    if res.overhead:
        lines += ["", f"Runner overhead per trial at {small[0]}x{small[1]} (seconds; a method's "
                  "total is dataset.sequence + run_trial - seconds + append): " +
                  ", ".join(f"{k} {v:.3g}" for k, v in res.overhead.items())]
    if res.cell:
        lines += ["", "Harness per suite cell (seconds; orthographic on approach, medians): " +
                  ", ".join(f"{k} {v:.3g}" for k, v in res.cell.items())]
    if res.main_job:
        lines += ["", f"Main job `python -m bench {' '.join(MAIN_JOB)}` (20 trials, the "
                  "summary tables, plots and report.html): wall seconds of "
                  f"{len(res.main_job)} runs, median {statistics.median(res.main_job):.3g}: " +
                  ", ".join(f"{v:.3g}" for v in res.main_job),
                  "", f"Each followed by `python -c \"{IMPORTS}\"`: median "
                  f"{statistics.median(res.imports):.3g}: " +
                  ", ".join(f"{v:.3g}" for v in res.imports)]
    if res.suites:
        lines += ["", "A suite's overhead: the CPU seconds of all its processes (the command, "
                  "its shards, the report process) over the sum of its methods' `seconds` and "
                  "the harness's `prepare_seconds` (results.csv); load average "
                  f"{res.load[0]:.2f} at the start, {res.load[1]:.2f} at the end; the "
                  "machine's speed as the median time of bench.runner's reference call "
                  "just before and after the suite.", "",
                  "| suite | processes | cells | trials | wall s | CPU s | methods s | "
                  "preparation s | CPU / (methods + preparation) | report again s | "
                  "reference call ms (before, after) | exit |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        lines += [f"| {r['suite']} | {r['shards']} | {r['cells']} | {r['trials']} | "
                  f"{r['wall']:.3g} | {r['cpu']:.3g} | {r['methods']:.3g} | "
                  f"{r['prepare']:.3g} | {overhead(r):.3g} | {r['report']:.3g} | "
                  f"{r['speed'][0]:.3g}, {r['speed'][1]:.3g} | {r['status']} |"
                  for r in res.suites]
    found = targets(res, small, large)
    if found:
        lines += ["", "| target | measured | limit | met |", "|---|---|---|---|"]
        lines += [f"| {t} | {fmt(v)} | {fmt(lim)} | {'yes' if ok else 'NO'} |"
                  for t, v, lim, ok in found]
    return "\n".join(lines) + "\n"


def plot(res: Result, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    for name in dict.fromkeys(r.name for r in res.rows):
        pts = sorted((r.size[0] * r.size[1], r.seconds) for r in res.rows
                     if r.name == name and math.isfinite(r.seconds))
        if pts:
            style = {"pass": "k--", "svd": "k:"}.get(name, "-")
            ax.loglog(*zip(*pts), style, marker="o", label=name)
    ax.set_xlabel("M x N (frames x points)")
    ax.set_ylabel("seconds")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def sizes_of(text: str) -> list[tuple[int, int]]:
    """'11x50,100x2000' -> [(11, 50), (100, 2000)]; 'none' -> []."""
    return [] if text.lower() == "none" else [size_of(v) for v in text.split(",")]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.perf", description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=sizes_of, default=[(11, 50), (100, 2000), (1000, 20000)],
                    help="comma-separated MxN, or none (e.g. with --main-job alone)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--methods", type=lambda t: t.split(","), default=list(METHODS),
                    help=f"comma-separated, from {', '.join(METHODS)}")
    ap.add_argument("--colmap-max", type=size_of, default=(11, 50),
                    help="largest size (by M x N) at which COLMAP runs (at 100x2000 its "
                    "mapper takes minutes)")
    ap.add_argument("--svd-max", type=int, default=4_000_000,
                    help="most entries of W for the SVD reference")
    ap.add_argument("--cold-trials", type=int, default=200,
                    help="trials of the command-line run at 11x50")
    ap.add_argument("--no-cold", action="store_true", help="warm figures only")
    ap.add_argument("--main-job", type=int, default=0, metavar="K",
                    help=f"also time `python -m bench {' '.join(MAIN_JOB)}` K times")
    ap.add_argument("--suite", type=lambda t: t.split(","), default=[], metavar="NAMES",
                    help="also run `python -m bench suite=NAME` for each (comma-separated)")
    ap.add_argument("--suite-args", type=shlex.split, default=[], metavar="OVERRIDES",
                    help="overrides for every --suite run, e.g. 'suite.grid=medium'")
    ap.add_argument("--shards", type=int, default=1,
                    help="run each --suite as this many shards side by side (joblib)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("perf"))
    ap.add_argument("--check", action="store_true", help="exit 1 when a target is missed")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    bad = [m for m in args.methods if m not in METHODS]
    if bad or min(args.repeats, args.cold_trials, args.shards) < 1 or args.main_job < 0:
        log.error("bench.perf: --methods %s: valid are %s; --repeats, --cold-trials and "
                  "--shards must be >= 1, --main-job >= 0", bad, ", ".join(METHODS))
        return 2
    rng = np.random.default_rng(args.seed)
    sizes = sorted(args.sizes, key=lambda s: s[0] * s[1])
    args.out.mkdir(parents=True, exist_ok=True)
    res = Result()
    for size in sizes:
        many = args.cold_trials if size == (11, 50) else 0  # the target's size only
        res.rows += measure_size(size, args.methods, args.repeats, args.svd_max,
                                 args.colmap_max, rng, many, None if args.no_cold else args.out)
    small = sizes[0] if sizes else None
    large = (1000, 20000) if (1000, 20000) in sizes else None
    if small == (11, 50):
        res.overhead = runner_overhead(args.methods, args.repeats, rng, args.out)
        res.cell = cell_overhead(args.repeats, args.out)
    if args.main_job:
        res.main_job, res.imports = main_job(args.main_job, args.out)
    if args.suite:
        before = os.getloadavg()[0]
        res.suites = [suite_run(name, args.out, args.shards, args.suite_args)
                      for name in args.suite]
        res.load = (before, os.getloadavg()[0])
    command = "python -m bench.perf " + " ".join(argv if argv is not None else sys.argv[1:])
    (args.out / "perf.md").write_text(markdown(res, sizes, small, large, command,
                                               args.cold_trials))
    written = [args.out / "perf.md"]
    if res.rows:
        plot(res, args.out / "perf.png")
        written.append(args.out / "perf.png")
    log.info("wrote %s", " and ".join(map(str, written)))
    missed = [t for t in targets(res, small, large) if not t[3]]
    for t, v, lim, _ in missed:
        log.warning("target missed: %s = %.3g > %.3g", t, v, lim)
    return 1 if args.check and missed else 0


if __name__ == "__main__":
    sys.exit(main())
