"""Calling a method's reconstruct, optionally with a time limit (config key `timeout`).

Without a limit the call runs in this process. With one it runs in a child process (fork
on Linux, spawn elsewhere) that starts its own process group, sends its result back
through a pipe and is killed, with everything it started, when the limit passes; the
parent always reaps it, so no process is left behind. On Linux the child also dies with
the harness when that is killed outright (SIGKILL).
"""
from __future__ import annotations

import ctypes
import math
import multiprocessing
import os
import pickle
import signal
import sys
import time

from bench.types import ConfigError, HarnessError


class TrialTimeout(HarnessError):
    """A reconstruct call did not return within the time limit."""

    exit_code = 1


def check_timeout(value) -> float | None:
    """`timeout` as seconds (None: no limit); raise ConfigError unless a positive number."""
    if value is None:
        return None
    try:
        seconds = float(value)
    except (TypeError, ValueError):
        seconds = math.nan
    if isinstance(value, bool) or not (seconds > 0 and math.isfinite(seconds)):
        raise ConfigError(f"timeout={value!r}; it must be a positive number of seconds or "
                          "null (no limit)")
    return seconds


def call(fn, *args, timeout: float | None = None):
    """(fn(*args), wall seconds of the call alone).

    With a timeout (seconds) fn runs in a child process; TrialTimeout is raised when it
    does not return in time. An exception raised by fn is raised here with its type and
    message (as a HarnessError with its text when it cannot be pickled); SystemExit becomes
    a HarnessError; KeyboardInterrupt passes through."""
    timeout = check_timeout(timeout)
    if timeout is None:
        t0 = time.perf_counter()
        try:
            value = fn(*args)
        except SystemExit as exc:  # a method's sys.exit must not end the whole run
            raise HarnessError(_raised(exc)[1]) from None
        return value, time.perf_counter() - t0
    ctx = multiprocessing.get_context("fork" if sys.platform.startswith("linux") else "spawn")
    receive, send = ctx.Pipe(duplex=False)
    child = ctx.Process(target=_child, args=(send, os.getpid(), fn, args), daemon=True)
    child.start()
    send.close()  # the child holds the only writing end: its death reads as EOF here
    _own_group(child.pid)
    try:
        if not receive.poll(timeout):
            raise TrialTimeout(f"reconstruct did not return within {timeout:g} s")
        try:
            kind, payload, seconds = receive.recv()
        except EOFError:  # it died (a crash, os._exit, a signal) before sending
            child.join(1.0)
            raise HarnessError(f"reconstruct's process ended (exit code {child.exitcode}) "
                               "without returning a result") from None
        except Exception as exc:  # noqa: BLE001 - e.g. a result of a class unknown here
            raise HarnessError(f"reconstruct's result could not be received "
                               f"({type(exc).__name__}: {' '.join(str(exc).split())})") from None
    finally:
        _kill(child)
        receive.close()
    if kind == "raised":
        raise payload
    if kind == "raised_text":
        raise HarnessError(payload)
    return payload, seconds


def _own_group(pid: int) -> None:
    """Make the child the leader of its own process group (the child does the same, so
    whichever runs first wins the race)."""
    if hasattr(os, "setpgid"):
        try:
            os.setpgid(pid, pid)
        except OSError:  # it already did so itself, or has ended
            pass


def _kill(child) -> None:
    """Kill the child's process group (the child and whatever it started), then reap it."""
    if hasattr(os, "killpg"):
        try:
            os.killpg(child.pid, signal.SIGKILL)
        except OSError:  # no such group: it has ended, or never made its own (spawn)
            pass
    if child.exitcode is None:
        child.kill()
    child.join()
    child.close()


def _child(send, parent: int, fn, args) -> None:
    if hasattr(os, "setpgid"):
        try:
            os.setpgid(0, 0)
        except OSError:
            pass
    die_with(parent)
    try:
        t0 = time.perf_counter()
        value = fn(*args)
        message = ("returned", value, time.perf_counter() - t0)
    except BaseException as exc:  # noqa: BLE001 - every failure goes back to the parent
        message = _raised(exc)
    try:
        send.send(message)
    except Exception as exc:  # noqa: BLE001 - e.g. a result that cannot be pickled
        send.send(("raised_text", f"reconstruct's result could not be sent back "
                                  f"({type(exc).__name__}: {exc})", None))
    finally:
        send.close()


def _prctl():
    """libc's prctl (Linux), looked up here and not in a forked child (which must not load
    libraries: another thread may hold the loader's lock), or None."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None


_PRCTL = _prctl()


def die_with(parent: int) -> None:
    """Linux: have the kernel kill this child when the harness dies, even by SIGKILL (when
    no `finally` runs). Elsewhere such an orphan ends only when its call returns. Safe
    between fork and exec (a subprocess's preexec_fn)."""
    if _PRCTL is None:
        return
    _PRCTL(1, signal.SIGKILL)  # 1: PR_SET_PDEATHSIG
    if os.getppid() != parent:  # the parent died before the request took effect
        os._exit(1)


def _raised(exc: BaseException) -> tuple:
    """The message for an exception: itself when it survives pickling, else its text."""
    if isinstance(exc, Exception):  # SystemExit and the like must not end the parent
        try:
            copy = pickle.loads(pickle.dumps(exc))
            if type(copy) is type(exc) and str(copy) == str(exc):
                return ("raised", exc, None)
        except Exception:  # noqa: BLE001 - any pickling failure falls back to the text
            pass
    text = " ".join(str(exc).split()) or "(no message)"
    return ("raised_text", f"{type(exc).__name__}: {text}", None)
