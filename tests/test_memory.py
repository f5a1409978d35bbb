"""bench.memory: what the harness asks of glibc's allocator, and when it asks nothing."""
import ctypes

import pytest

from bench import memory


class FakeLibc:
    def __init__(self):
        self.calls = []

    def mallopt(self, param, value):
        self.calls.append((param, value))
        return 1


@pytest.fixture
def libc(monkeypatch):
    fake = FakeLibc()
    monkeypatch.setattr(ctypes, "CDLL", lambda name: fake)
    monkeypatch.delenv("BENCH_KEEP_MEMORY", raising=False)
    return fake


def test_large_arrays_come_from_a_heap_that_is_never_trimmed(libc):
    memory.keep_touched_memory()
    assert libc.calls == [(-3, 2**31 - 1), (-1, 2**31 - 1)]  # M_MMAP_THRESHOLD, M_TRIM_THRESHOLD


def test_the_environment_switches_it_off(libc, monkeypatch):
    monkeypatch.setenv("BENCH_KEEP_MEMORY", "0")
    memory.keep_touched_memory()
    assert libc.calls == []


@pytest.mark.parametrize("error", [OSError, TypeError])
def test_no_c_library_is_no_error(monkeypatch, error):
    def refuse(name):
        raise error("no such library")

    monkeypatch.setattr(ctypes, "CDLL", refuse)
    monkeypatch.delenv("BENCH_KEEP_MEMORY", raising=False)
    memory.keep_touched_memory()  # returns quietly


def test_a_libc_without_mallopt_is_no_error(monkeypatch):
    monkeypatch.setattr(ctypes, "CDLL", lambda name: object())
    monkeypatch.delenv("BENCH_KEEP_MEMORY", raising=False)
    memory.keep_touched_memory()
