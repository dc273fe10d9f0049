"""The run's latency figures in fixed memory agree with exact percentiles to the 1-µs bin."""

import numpy as np

from imuedge.runtime.latency_histogram import LatencyHistogram


def test_percentiles_match_numpy_to_the_bin_and_memory_does_not_grow():
    rng = np.random.default_rng(3)
    latencies_s = np.concatenate([rng.lognormal(np.log(300e-6), 0.4, 200_000), [0.25, 0.0]])  # one beyond 100 ms
    hist = LatencyHistogram()
    size_before = hist.counts.nbytes
    for x in latencies_s:
        hist.add(float(x))
    s = hist.summary()
    assert s["n"] == len(latencies_s) and hist.counts.nbytes == size_before
    for q in (50, 99):
        assert abs(s[f"p{q}"] - np.percentile(latencies_s, q) * 1e6) <= 1.0
    assert s["max"] == 0.25e6
    assert LatencyHistogram().summary() is None
