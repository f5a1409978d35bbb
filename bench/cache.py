"""What the cells of a suite share, so that per-cell work is done once.

A suite runs the cells of one dataset config one after another, one cell per method
(bench.shards.data_groups). Those cells see the same seeded trials, so each trial's sequence
and, for the methods that need complete tracks, its affine completion are the same for
all of them: SuiteCache makes each once and hands every cell its own copy (a method may
write into what it is given). It holds the trial data of one dataset at a time, and
forgets them when a cell asks for another dataset's, so memory stays flat however large
the suite; the built method and dataset objects (bench.runner.build_once, one object for
equal configs) are kept for the whole suite.
"""
from __future__ import annotations

import copy
import hashlib
import time
from dataclasses import replace

import numpy as np

from bench.types import Sequence

#: A dataset config's kept sequences and completions hold at most this many bytes of tracks
#: (a larger one is made again for each cell rather than held twice while a method runs).
KEPT_BYTES = 64 << 20


class SuiteCache:
    """The objects a suite has built (`objects`, for bench.runner.build_once) and the trial
    data of the dataset that runs now (sequence, complete)."""

    def __init__(self) -> None:
        self.objects: dict = {}
        self._dataset = None  # the dataset whose trial data are kept
        self._sequences: dict = {}
        self._completions: dict = {}
        self._bytes = 0

    def sequence(self, dataset, seed: int, trial: int, make) -> Sequence:
        """A copy of trial `trial`'s sequence of `dataset` (a built object, the same for equal
        configs), made by `make()` the first time; asking for another dataset's forgets
        the trial data kept so far."""
        if dataset is not self._dataset:
            self._dataset = dataset
            self._sequences.clear()
            self._completions.clear()
            self._bytes = 0
        key = (seed, trial)
        if key not in self._sequences:
            sequence = make()
            if not self._keep(sequence.tracks):
                return sequence
            self._sequences[key] = sequence
        return copy.deepcopy(self._sequences[key])

    def complete(self, tracks: np.ndarray, make):
        """`make(tracks)` (a methods.completion.Completion) for these tracks, made once for
        equal tracks, and the seconds that making it took (the same for every caller: what
        the completion costs each method that needs it); each caller gets its own copy of
        the filled tracks."""
        key = (tracks.shape, hashlib.blake2b(np.ascontiguousarray(tracks).tobytes(),
                                             digest_size=16).digest())
        if key not in self._completions:
            done, seconds = timed_completion(make, tracks)
            if not self._keep(done.tracks):
                return done, seconds
            self._completions[key] = done, seconds
        done, seconds = self._completions[key]
        return replace(done, tracks=done.tracks.copy()), seconds

    def _keep(self, tracks: np.ndarray) -> bool:
        """Whether `tracks` fit in what is kept (KEPT_BYTES), counting them in when they do."""
        if self._bytes + tracks.nbytes > KEPT_BYTES:
            return False
        self._bytes += tracks.nbytes
        return True


def timed_completion(make, tracks: np.ndarray):
    """make(tracks) and its wall seconds."""
    t0 = time.perf_counter()
    done = make(tracks)
    return done, time.perf_counter() - t0
