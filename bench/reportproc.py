"""The report of a single run, built by a second process started with the command.

Importing what the report needs (pandas, matplotlib) takes about 0.7 s, longer
than composing the config and running a cell's trials. `python -m bench` therefore starts
this module as a process first thing (`start`); it imports those libraries on the other
core while the run goes on, then waits for the run folder on its stdin and builds the
report there (reports.pages.report.build: the summary tables, plots and report.html). `build`
hands it the folder and says whether it succeeded; on failure, or when no process was
started, the caller builds the report itself (and meets any error in its usual form).

The process exits when its stdin closes without a folder (the run ended early) and dies
with the harness (Linux: the parent-death signal, as for bench.guard's children). It
loads the libraries with the cyclic garbage collector off and, the report written, exits
without the interpreter's teardown: both would only lengthen the run.
"""
from __future__ import annotations

import atexit
import gc
import os
import subprocess
import sys
from pathlib import Path

# Only what starting the process needs is imported here (logging, for instance, is not):
# every millisecond before the start delays the report, which is the run's critical path.

#: Command-line words after which a run builds no full report (a multirun's cells, a
#: suite, Hydra's informational commands).
NO_REPORT = ("-m", "--multirun", "-c", "--cfg", "-h", "--help", "--hydra-help", "-i",
             "--info", "-sc", "--shell-completion", "-p", "--package")
_process: subprocess.Popen | None = None


def wants_report(argv: list[str]) -> bool:
    """Whether `python -m bench ARGV` is a single run, which ends with a full report."""
    return not any(a in NO_REPORT or a.lstrip("+~").startswith(("suite=", "hydra.mode="))
                   for a in argv)


def start(argv: list[str]) -> None:
    """Start the report process when `argv` is a single run (see wants_report)."""
    global _process
    if _process is not None or not wants_report(argv):
        return
    try:
        # stderr is a pipe: the process writes to it (its warnings) once it has the run
        # folder, while build() reads it; anything before that stays far below its size
        _process = subprocess.Popen(
            [sys.executable, "-m", "bench.reportproc", str(os.getpid())],
            stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            text=True, errors="replace")
    except OSError as exc:  # no second process: the run builds its report itself
        _debug("no report process (%s)", exc)
        return
    atexit.register(_stop)


def build(out_dir: Path) -> bool:
    """Have the report process build the report in `out_dir`; True when it did. Its
    warnings, if any, are passed on to stderr."""
    global _process
    proc, _process = _process, None
    if proc is None:
        return False
    try:
        _, err = proc.communicate(f"{Path(out_dir).resolve()}\n")
    except OSError:  # it died before reading (a broken pipe)
        proc.kill()
        _, err = proc.communicate()
    if proc.returncode == 0:
        sys.stderr.write(err)
        return True
    _debug("report process failed (exit %s): %s", proc.returncode, err[-2000:])
    return False


def _stop() -> None:
    """At exit: a report process that was never used ends now."""
    global _process
    proc, _process = _process, None
    if proc is not None:
        proc.kill()
        proc.communicate()


def _debug(*args) -> None:
    import logging

    logging.getLogger(__name__).debug(*args)


def main(parent: int) -> int:
    # This process is on the run's critical path: while numpy, pandas and matplotlib load,
    # the cyclic garbage collector would walk all their objects several times and free
    # nothing. It runs again for the report, over the objects made after the imports.
    gc.disable()
    from bench.guard import die_with

    die_with(parent)
    # The plots draw on Agg; naming the backend spares loading pyplot to resolve it.
    os.environ["MPLBACKEND"] = "agg"
    # the slow imports, while the parent runs the trials
    from reports.pages.report import build as build_report
    import reports.pages.html  # noqa: F401 - imported inside build_report
    import reports.pages.plots  # noqa: F401
    gc.freeze()
    gc.enable()

    folder = sys.stdin.readline().strip()
    if not folder:  # the run ended without results
        return 0
    build_report(folder)
    return 0


if __name__ == "__main__":
    code = main(int(sys.argv[1]))
    # The files are written and closed: skip the interpreter's teardown (about 0.1 s of
    # freeing pandas and matplotlib), which the parent would wait for.
    import logging

    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
