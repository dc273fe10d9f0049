"""Frame-to-output latencies of a run in fixed memory: a histogram of 1-µs bins up to 100 ms (one overflow bin
above), so an hour at 500 Hz costs the same 0.8 MB as a minute (an array of every latency grew by 14 MB an hour).
Percentiles are read to the bin (1 µs); the maximum is kept exactly."""

from __future__ import annotations

import numpy as np

BIN_US = 1.0
TOP_US = 100_000  # latencies beyond 100 ms share the last bin (the maximum is still exact)


class LatencyHistogram:
    def __init__(self) -> None:
        self.counts = np.zeros(TOP_US + 1, dtype=np.int64)
        self.n = 0
        self.max_s = 0.0

    def add(self, latency_s: float) -> None:
        us = latency_s * 1e6
        self.counts[min(int(us), TOP_US) if us > 0 else 0] += 1
        self.n += 1
        if latency_s > self.max_s:
            self.max_s = latency_s

    def percentile_us(self, q: float) -> float:
        """The q-th percentile (0–100) to the bin: the centre of the bin where the cumulative count reaches it."""
        rank = max(1, int(np.ceil(q / 100.0 * self.n)))
        return (int(np.searchsorted(np.cumsum(self.counts), rank)) + 0.5) * BIN_US

    def summary(self) -> dict | None:
        if self.n == 0:
            return None
        return {"p50": self.percentile_us(50), "p99": self.percentile_us(99), "max": self.max_s * 1e6, "n": self.n}
