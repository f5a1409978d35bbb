"""bench.guard.call: the per-trial time limit, results and exceptions across the process
boundary, and no process left behind."""
from __future__ import annotations

import multiprocessing
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bench import guard
from bench.types import ConfigError, HarnessError, InputError, Reconstruction
from helpers import TickClock, bench
from procs import child_pids, is_running

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(),
                                reason="counts processes through /proc (Linux)")


@pytest.fixture
def no_leftovers():
    before = child_pids()
    yield
    assert multiprocessing.active_children() == []
    assert child_pids() - before == set()


def reconstruction(n: int) -> Reconstruction:
    pts = np.arange(3.0 * n).reshape(n, 3)
    pts[1] = np.nan
    return Reconstruction(pts, info={"iterations": 3, "branch": "a"})


def hang():
    time.sleep(600)


def hang_with_grandchild(pidfile: str):
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
    Path(pidfile).write_text(str(proc.pid))
    time.sleep(600)


def leave_grandchild(pidfile: str) -> int:
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
    Path(pidfile).write_text(str(proc.pid))
    return 7


def raise_input_error():
    raise InputError("tracks: contains NaN at index (0, 1, 0)")


def raise_value_error():
    raise ValueError("bad value")


class Unpicklable(Exception):
    def __init__(self, message):
        super().__init__(message)
        self.callback = lambda: None  # a lambda cannot be pickled


def raise_unpicklable():
    raise Unpicklable("cannot travel")


def call_exit():
    sys.exit(3)


def die():
    os._exit(5)


def return_lambda():
    return lambda: None


def wait_dead(pid: int, seconds: float = 10.0) -> bool:
    end = time.monotonic() + seconds
    while is_running(pid) and time.monotonic() < end:
        time.sleep(0.05)
    return not is_running(pid)


# --------------------------------------------------------------------------- no limit
def test_no_timeout_calls_in_process(monkeypatch):
    clock = TickClock()
    monkeypatch.setattr(guard, "time", clock)
    value, seconds = guard.call(os.getpid, timeout=None)
    assert value == os.getpid()
    assert seconds == clock.TICK  # the two readings around the call, one tick apart
    value, seconds = guard.call(lambda: clock.spend(3) or "done")
    assert value == "done" and seconds == 4 * clock.TICK  # what the call spent is timed


def test_no_timeout_exception_passes_through():
    with pytest.raises(ValueError, match="bad value"):
        guard.call(raise_value_error)


def test_no_timeout_sys_exit_becomes_harness_error():
    with pytest.raises(HarnessError, match="^SystemExit: 3$"):
        guard.call(call_exit)


# --------------------------------------------------------------------------- with a limit
def test_result_comes_back_from_the_child(no_leftovers, monkeypatch):
    clock = TickClock()  # the forked child times the call on its copy of this clock
    monkeypatch.setattr(guard, "time", clock)
    value, seconds = guard.call(reconstruction, 5, timeout=30)
    want = reconstruction(5)
    np.testing.assert_array_equal(value.points, want.points)
    assert value.info == want.info
    assert seconds == clock.TICK  # the child's time of the call alone, sent back


def test_runs_in_another_process(no_leftovers):
    value, _ = guard.call(os.getpid, timeout=30)
    assert value != os.getpid()


@pytest.mark.parametrize("fn, kind, text", [
    (raise_input_error, InputError, r"^tracks: contains NaN at index \(0, 1, 0\)$"),
    (raise_value_error, ValueError, "^bad value$"),
])
def test_exception_type_and_message_preserved(no_leftovers, fn, kind, text):
    with pytest.raises(kind, match=text) as info:
        guard.call(fn, timeout=30)
    assert type(info.value) is kind


def test_unpicklable_exception_becomes_harness_error(no_leftovers):
    with pytest.raises(HarnessError, match="Unpicklable: cannot travel"):
        guard.call(raise_unpicklable, timeout=30)


def test_sys_exit_in_the_method_does_not_end_the_caller(no_leftovers):
    with pytest.raises(HarnessError, match="^SystemExit: 3$"):
        guard.call(call_exit, timeout=30)


def test_child_dying_without_result(no_leftovers):
    with pytest.raises(HarnessError, match=r"exit code 5\) without returning a result"):
        guard.call(die, timeout=30)


def test_unpicklable_result(no_leftovers):
    with pytest.raises(HarnessError, match="could not be sent back"):
        guard.call(return_lambda, timeout=30)


def test_hang_is_killed(no_leftovers):
    with pytest.raises(guard.TrialTimeout,
                       match=r"^reconstruct did not return within 0\.3 s$") as info:
        guard.call(hang, timeout=0.3)
    assert info.value.exit_code == 1
    assert isinstance(info.value, HarnessError)


def test_hang_kills_the_methods_own_children(no_leftovers, tmp_path):
    pidfile = tmp_path / "pid"
    with pytest.raises(guard.TrialTimeout):
        guard.call(hang_with_grandchild, str(pidfile), timeout=1.0)
    assert wait_dead(int(pidfile.read_text()))


def test_background_children_die_with_the_call(no_leftovers, tmp_path):
    pidfile = tmp_path / "pid"
    value, _ = guard.call(leave_grandchild, str(pidfile), timeout=30)
    assert value == 7
    assert wait_dead(int(pidfile.read_text()))


def test_many_calls_leave_nothing(no_leftovers):
    for k in range(5):
        assert guard.call(abs, -k, timeout=30)[0] == k


@pytest.mark.parametrize("bad", ["abc", 0, -1, float("inf"), float("nan"), True, [1]])
def test_bad_timeout_is_a_config_error(bad):
    with pytest.raises(ConfigError, match="timeout="):
        guard.call(abs, 1, timeout=bad)


def test_timeout_accepts_numbers_and_numeric_text():
    assert guard.check_timeout(None) is None
    assert guard.check_timeout(2) == 2.0
    assert guard.check_timeout("1.5") == 1.5


# --------------------------------------------------------------------------- through the CLI
BAD_METHODS = '''
import sys, time
import numpy as np
from bench.types import Method, Reconstruction


class Raises(Method):
    def reconstruct(self, sequence):
        raise RuntimeError("boom on purpose")


class AllNaN(Method):
    def reconstruct(self, sequence):
        return Reconstruction(np.full((sequence.points, 3), np.nan))


class InfPoints(Method):
    def reconstruct(self, sequence):
        points = np.zeros((sequence.points, 3))
        points[2, 1] = np.inf
        return Reconstruction(points)


class WrongShape(Method):
    def reconstruct(self, sequence):
        return Reconstruction(np.zeros((sequence.points + 1, 3)))


class WrongRotations(Method):
    def reconstruct(self, sequence):
        return Reconstruction(np.zeros((sequence.points, 3)), R=np.zeros((sequence.frames, 3)))


class NotAReconstruction(Method):
    def reconstruct(self, sequence):
        return {"points": 1}


class Exits(Method):
    def reconstruct(self, sequence):
        sys.exit(4)


class Hangs(Method):
    def reconstruct(self, sequence):
        time.sleep(600)
'''

#: method -> what its failed rows' error must say
FAILURES = {
    "Raises": "RuntimeError: boom on purpose",
    "AllNaN": "0 finite points",
    "InfPoints": "InputError: reconstruction points: contains inf at index (2, 1)",
    "WrongShape": "InputError: reconstruction points: expected shape (8, 3), found (9, 3)",
    "WrongRotations": "InputError: reconstruction R: expected shape (5, 3, 3), found (5, 3)",
    "NotAReconstruction": "reconstruct returned dict, expected a Reconstruction",
    "Exits": "SystemExit: 4",
    "Hangs": "TrialTimeout: reconstruct did not return within 1 s",
}


def bench_cli(tmp_path, *args):
    (tmp_path / "mods").mkdir(exist_ok=True)
    (tmp_path / "mods" / "badmethods.py").write_text(BAD_METHODS)
    env = dict(os.environ, PYTHONPATH=str(tmp_path / "mods"))
    head = [a for a in args if a == "-m"]  # Hydra wants -m before the overrides
    rest = [a for a in args if a != "-m"]
    return bench(tmp_path, *head, "method=weak", "dataset=approach", "dataset.frames=5",
                 "dataset.points=8", *rest, env=env, timeout=300)


@pytest.mark.slow
def test_failing_methods_give_failed_rows_and_the_sweep_goes_on(tmp_path):
    import pandas as pd

    targets = [f"badmethods.{name}" for name in FAILURES] + ["methods.weak.Weak"]
    sweep = tmp_path / "sweep"
    proc = bench_cli(tmp_path, "-m", f"method._target_={','.join(targets)}", "trials=2",
                     "timeout=1", f"hydra.sweep.dir={sweep}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    for num, target in enumerate(targets):
        (cell,) = sweep.glob(f"{num}_*")
        rows = pd.read_csv(cell / "results.csv", keep_default_na=False)
        summary = pd.read_csv(cell / "summary.csv")
        assert list(rows["trial"]) == [0, 1], target
        if target == "methods.weak.Weak":  # after all the failures, a good cell still runs
            assert (rows["status"] == "ok").all()
            assert summary.loc[0, "failed"] == 0 and summary.loc[0, "mean"] < 1
            continue
        want = FAILURES[target.split(".")[1]]
        assert (rows["status"] == "failed").all(), target
        assert all(want in e and "\n" not in e for e in rows["error"]), (target, rows["error"][0])
        assert (rows["shape_rms_mirror"] == "").all()
        assert summary.loc[0, "failed"] == 2 and summary.loc[0, "ok"] == 0
        assert summary.loc[0, "mean"] == float("inf")


@pytest.mark.slow
def test_hanging_single_run_exits_0_with_failed_rows(tmp_path):
    run = tmp_path / "run"
    proc = bench_cli(tmp_path, "method._target_=badmethods.Hangs", "trials=2", "timeout=0.5",
                     f"hydra.run.dir={run}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    text = (run / "results.csv").read_text()
    assert text.count("TrialTimeout: reconstruct did not return within 0.5 s") == 2
    assert "inf" in (run / "summary.md").read_text()
