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

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(),
                                reason="counts processes through /proc (Linux)")


def child_pids() -> set[int]:
    """Pids of this process's children, from /proc (zombies included)."""
    me, out = os.getpid(), set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == me:
                out.add(int(entry.name))
    return out


def is_running(pid: int) -> bool:
    """True while `pid` exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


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
def test_no_timeout_calls_in_process():
    value, seconds = guard.call(os.getpid, timeout=None)
    assert value == os.getpid()
    assert seconds >= 0


def test_no_timeout_exception_passes_through():
    with pytest.raises(ValueError, match="bad value"):
        guard.call(raise_value_error)


# --------------------------------------------------------------------------- with a limit
def test_result_comes_back_from_the_child(no_leftovers):
    value, seconds = guard.call(reconstruction, 5, timeout=30)
    want = reconstruction(5)
    np.testing.assert_array_equal(value.points, want.points)
    assert value.info == want.info
    assert 0 <= seconds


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
    with pytest.raises(HarnessError, match="SystemExit: 3"):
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
