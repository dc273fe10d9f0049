"""Timing one call repeated: the one timing loop of the step benchmark, ``imuedge verify``'s scripts and the
graph comparisons (a stream of a recording through a step, timed per call, is ``stateful_step.stream_through``)."""

from __future__ import annotations

import time

import numpy as np


def time_calls(call, n: int, warmup: int = 50, idle_s: float = 0.0, spin: bool = False) -> np.ndarray:
    """Seconds per call; with ``idle_s`` the thread sleeps that long before each call, as the runtime does
    between frames (caches and the core go cold: on this VM a step after 2 ms idle costs 3–6× more), or with
    ``spin`` polls the clock that long instead (what ``realtime.busy_poll_us`` does before a frame is due)."""
    for _ in range(warmup):
        call()
    out = np.empty(n)
    for i in range(n):
        if idle_s and spin:
            until = time.perf_counter() + idle_s
            while time.perf_counter() < until:
                pass
        elif idle_s:
            time.sleep(idle_s)
        t = time.perf_counter()
        call()
        out[i] = time.perf_counter() - t
    return out
