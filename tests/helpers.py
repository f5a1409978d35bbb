"""What many tests share: `python -m bench` in a subprocess, a results table without its
timings, the fuzz wrapper, and a clock for bench's timings that the machine's load cannot
move."""
from __future__ import annotations

import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pandas as pd

from bench.records import TIMINGS
from bench.types import InputError

#: The columns of results.csv that are timings (they differ from run to run).
TIMING = list(TIMINGS)


def bench(cwd: Path, *args: str, timeout: float = 600, **kw) -> subprocess.CompletedProcess:
    """`python -m bench ARGS progress=false out_root=CWD/out` run in `cwd` (keywords go to
    subprocess.run, e.g. env)."""
    return subprocess.run([sys.executable, "-m", "bench", *args, "progress=false",
                           f"out_root={Path(cwd) / 'out'}"], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout, **kw)


def table(path: Path) -> pd.DataFrame:
    """A results.csv as text, its timings dropped, its rows in (method, dataset, trial)
    order: equal tables are equal bit for bit."""
    df = pd.read_csv(path, dtype=str, keep_default_na=False).drop(columns=TIMING)
    return df.sort_values(["method", "dataset", "trial"],
                          key=lambda s: s.astype(int) if s.name == "trial" else s,
                          kind="stable").reset_index(drop=True)


def fuzz(call, valid: bool, allowed: tuple = (InputError,)):
    """Run a loader on a fuzzed input: it returns, or refuses with one of `allowed` and a
    one-line message, never anything else; an input drawn `valid` must load (so a loader
    that refuses everything fails). What it loaded, or None."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # numpy's overflow warnings on absurd values
        try:
            return call()
        except allowed as exc:
            assert not valid, f"a valid input was refused: {exc}"
            assert str(exc) and "\n" not in str(exc), repr(str(exc))
    return None


class TickClock:
    """A stand-in for the `time` module of bench's timings: perf_counter moves one TICK per
    reading (and `spend(n)` ticks more), whatever the machine's load; the rest is `time`'s."""

    TICK = 2.0 ** -10  # a power of two: differences of readings are exact

    def __init__(self):
        self.ticks = 0

    def perf_counter(self) -> float:
        self.ticks += 1
        return self.ticks * self.TICK

    def spend(self, ticks: int) -> None:
        self.ticks += ticks

    def __getattr__(self, name):
        return getattr(time, name)


#: sitecustomize for a `python -m bench` whose timings are decided by the test: bench's
#: clock (bench.guard, bench.runner) is a TickClock, so that a trial lasts one tick and its
#: reference computation one tick per call; `bench.guard.time.spend(n)` inside a method
#: makes its trial last n ticks more.
FAKE_CLOCK = """
import bench.guard
import bench.runner
from helpers import TickClock

bench.guard.time = bench.runner.time = TickClock()
"""


def fake_clock(folder: Path, env: dict | None = None, *more: str) -> dict:
    """`env` (default: this process's) with FAKE_CLOCK, and then the sources `more`, as the
    sitecustomize of `folder`, put first on PYTHONPATH (with this folder, for helpers)."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "sitecustomize.py").write_text("\n\n".join((FAKE_CLOCK, *more)))
    env = dict(os.environ if env is None else env)
    env["PYTHONPATH"] = os.pathsep.join(
        p for p in (str(folder), str(Path(__file__).parent), env.get("PYTHONPATH")) if p)
    return env
