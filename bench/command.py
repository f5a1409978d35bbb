"""method=command: a method that is an outside program, run once per trial.

`command` is a command line with the placeholders {input} and {output}. Per trial the
harness writes the sequence a method is given as a sequence file (NPZ: `tracks`, and `K`
or `principal_point` when known, and `name`; the truth stays in the harness) to {input}
in a temporary folder, runs the program from the current folder in a session and process
group of its own (stdin and stdout closed to it, stderr kept), and reads {output} (a path
in the same temporary folder): an NPZ with `points3d` (N, 3) and optionally `R`
(M, 3, 3), `t` (M, 3) and `images` (M, N, 2, its model's images), NaN where not
reconstructed.

Exit status 0 with a valid output is a result; 2 is the program refusing the input
(InputError, as the harness's own exit status 2); anything else, a missing or malformed
output, or running past the run's `timeout` is a failure whose message carries the last
line of the program's stderr or names what is wrong with the output. At the time limit,
and after every run, the program's process group is killed, so whatever it started goes
with it; on Linux the program also dies with the harness. Its `seconds` are the program's
wall time, from its start to its exit: writing {input} and reading {output} are not
counted.

It lives in bench/, not methods/: it is harness machinery (the sequence-file format of
datasets/, the processes of bench/guard.py), and methods import only the kernel.
"""
from __future__ import annotations

import copy
import functools
import os
import shlex
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np

from bench import guard
from bench.types import (ConfigError, HarnessError, InputError, Method, Reconstruction,
                         Sequence, check_array)
from datasets.seqfile import budget, read_npz, save_sequence

PLACEHOLDERS = ("{input}", "{output}")
OUTPUT_KEYS = ("points3d", "R", "t", "images")
CAMERA_NEEDS = ("none", "principal_point", "intrinsics")
MESSAGE_CHARS = 300  # of the stderr line carried into a row's `error`


class ProgramError(HarnessError):
    """The outside program failed: an exit status other than 0 and 2, or no usable output."""


@dataclass
class Command(Method):
    """An outside program as a method (see the module docstring). Its needs and what the
    conformance kit expects of it are parameters here, since the program cannot declare
    them: `camera`, `accepts_missing`, `exact_model`, `expected_failures`; `perspective`:
    whether its (R, t) with the sequence's K form a full perspective camera."""

    command: str
    camera: str = "none"
    accepts_missing: bool = False
    perspective: bool = False
    exact_model: str = "perspective"
    expected_failures: dict = field(default_factory=dict)
    runs_program: ClassVar[bool] = True

    def reconstruct(self, sequence: Sequence, timeout: float | None = None) -> Reconstruction:
        self._validate()
        with tempfile.TemporaryDirectory(prefix="bench-command-") as folder:
            given = copy.copy(sequence)  # not Sequence(...): a bad value must reach the program
            given.truth = None
            paths = [os.path.join(folder, name) for name in ("sequence.npz", "result.npz")]
            save_sequence(given, paths[0])
            seconds = run_program(self.argv(*paths), folder, timeout)
            if not os.path.isfile(paths[1]):
                raise ProgramError(f"exited 0 but wrote no {PLACEHOLDERS[1]} file")
            return self._result(paths[1], sequence, seconds)

    def argv(self, input_path: str, output_path: str) -> list[str]:
        """The command line split as a POSIX shell would, the placeholders replaced by the
        shell-quoted paths (so `sh -c "prog {input} > {output}"` works too)."""
        line = self.command.replace(PLACEHOLDERS[0], shlex.quote(input_path))
        return shlex.split(line.replace(PLACEHOLDERS[1], shlex.quote(output_path)))

    def _validate(self) -> None:
        if not isinstance(self.command, str) or not all(p in self.command for p in PLACEHOLDERS):
            raise ConfigError(f"command: `command` must be a command line holding {{input}} "
                              f"and {{output}}, got {self.command!r}")
        try:
            shlex.split(self.command)
        except ValueError as exc:
            raise ConfigError(f"command: `command` {self.command!r} does not split as a "
                              f"shell command line ({exc})") from None
        if self.camera not in CAMERA_NEEDS:
            raise ConfigError(f"command: `camera` must be one of {', '.join(CAMERA_NEEDS)}, "
                              f"got {self.camera!r}")
        for key in ("accepts_missing", "perspective"):
            if not isinstance(getattr(self, key), bool):
                raise ConfigError(f"command: `{key}` must be true or false, got "
                                  f"{getattr(self, key)!r}")

    def _result(self, path: str, sequence: Sequence, seconds: float) -> Reconstruction:
        """The program's output as a Reconstruction; ProgramError naming what is wrong."""
        name = os.path.basename(path)
        M, N = sequence.frames, sequence.points
        try:
            arrays = read_npz(path, budget(), OUTPUT_KEYS, ())
            if "points3d" not in arrays:
                raise InputError(f"no `points3d` (found keys: {', '.join(arrays) or 'none'})")
            shapes = {"points3d": (N, 3), "R": (M, 3, 3), "t": (M, 3), "images": (M, N, 2)}
            got = {k: check_array(k, v, shapes[k], allow_nan=True) for k, v in arrays.items()}
        except InputError as exc:  # read_npz's messages start with the path
            raise ProgramError(f"its output {name}: {str(exc).removeprefix(path + ': ')}") \
                from None
        return Reconstruction(got["points3d"], got.get("R"), got.get("t"), got.get("images"),
                              self.perspective, info={"seconds": seconds})


def run_program(argv: list[str], folder: str, timeout: float | None) -> float:
    """Run argv from the current folder in a session of its own, wait at most `timeout`
    seconds, kill its process group, and return its wall seconds; raise on a failure."""
    stderr_path = Path(folder, "stderr.txt")
    with open(stderr_path, "wb") as stderr:
        t0 = time.perf_counter()
        try:
            proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                    stderr=stderr, start_new_session=True,
                                    preexec_fn=functools.partial(guard.die_with, os.getpid()))
        except OSError as exc:
            raise ProgramError(f"cannot start {argv[0]!r}: {exc.strerror}") from None
        try:
            status = proc.wait(timeout)
            seconds = time.perf_counter() - t0
        except subprocess.TimeoutExpired:
            raise guard.TrialTimeout(f"the program did not finish within {timeout:g} s; it "
                                     "was killed with its process group") from None
        finally:  # also on Ctrl-C: nothing it started outlives the trial
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except OSError:  # the group has ended
                pass
            proc.wait()
    if status == 0:
        return seconds
    last = last_line(stderr_path)
    if status == 2:
        raise InputError(f"the program refused the input (exit status 2): {last}")
    how = f"killed by signal {-status}" if status < 0 else f"exit status {status}"
    raise ProgramError(f"{how}: {last}")


def last_line(path: Path) -> str:
    """The last non-blank line of a text file (its end only), shortened."""
    with open(path, "rb") as fh:
        fh.seek(max(0, fh.seek(0, os.SEEK_END) - 64 * 1024))
        lines = [ln.strip() for ln in fh.read().decode(errors="replace").splitlines()]
    text = next((ln for ln in reversed(lines) if ln), "(nothing on stderr)")
    return text if len(text) <= MESSAGE_CHARS else text[:MESSAGE_CHARS] + "..."
