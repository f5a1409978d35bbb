"""How the harness's process holds on to memory (see keep_touched_memory)."""
from __future__ import annotations

import ctypes
import os

#: glibc's mallopt parameters and the largest value they take.
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
LARGEST = 2**31 - 1


def keep_touched_memory() -> None:
    """glibc: serve large arrays from the heap and never hand freed memory back to the
    system, so that a trial's measurement matrix reuses pages the process has touched (the
    previous trial's arrays, freed temporaries) instead of fresh ones. Fresh pages cost
    a fault each, and on a virtual machine whose memory the host backs lazily (and takes
    back when freed) their first touch dominates a cold call (docs/performance.md). The
    limits are glibc's largest (2 GB); larger arrays are mapped as before. Elsewhere, or
    with the environment variable BENCH_KEEP_MEMORY=0 (memory handed back as it is freed,
    e.g. on a shared machine): no-op."""
    if os.environ.get("BENCH_KEEP_MEMORY", "1") == "0":
        return
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError, TypeError):  # TypeError: Windows has no CDLL(None)
        return
    mallopt(M_MMAP_THRESHOLD, LARGEST)
    mallopt(M_TRIM_THRESHOLD, LARGEST)
