"""The runtime's own recording of what it read and what it sent, in the project format (.imurec.npz).

Arrays are preallocated in blocks and grown by doubling, so recording costs a few stores per sample.
Rows are model samples (held-filled ones included); ``sent`` says which went out on the wire.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from imuedge.core.recording import Recording
from imuedge.core.recording_file import write_recording

_FIELDS = {"sample_index": 1, "gyr_in_rad_s": 3, "acc_in_m_s2": 3, "rate_out_rad_s": 3, "quat_out": 4, "position_out_m": 3,
           "latency_s": 1, "sent": 1, "filled_or_catch_up": 1, "fallback": 1}
_UNITS = {"sample_index": "sample periods since the first sample (lost samples included)", "rate_out_rad_s": "rad/s",
          "quat_out": "wxyz body->world", "position_out_m": "m", "latency_s": "s", "sent": "bool", "filled_or_catch_up": "bool",
          "fallback": "bool", "gyr_in_rad_s": "rad/s", "acc_in_m_s2": "m/s^2"}


class RunRecorder:
    def __init__(self, period_s: float, capacity: int = 65536):
        self.period_s = period_s
        self.n = 0
        self._arrays = {k: np.full((capacity, w), np.nan) for k, w in _FIELDS.items()}

    def _grow(self) -> None:
        for k, a in self._arrays.items():
            bigger = np.full((2 * len(a), a.shape[1]), np.nan)
            bigger[: len(a)] = a
            self._arrays[k] = bigger

    def add(self, estimator, catching_up: bool) -> int:
        """Store the sample the estimator just processed (its public last input and its outputs); returns
        its row (the loop fills latency and sent later)."""
        if self.n == len(self._arrays["sent"]):
            self._grow()
        a, k = self._arrays, self.n
        a["sample_index"][k, 0] = estimator.state.sample_index
        a["gyr_in_rad_s"][k], a["acc_in_m_s2"][k] = estimator.last_gyr_rad_s, estimator.last_acc_m_s2
        a["rate_out_rad_s"][k] = estimator.rate_rad_s
        a["quat_out"][k] = estimator.quat
        if estimator.position_m is not None:
            a["position_out_m"][k] = estimator.position_m
        a["filled_or_catch_up"][k, 0] = catching_up
        a["fallback"][k, 0] = estimator.fallback
        a["sent"][k, 0] = 0.0
        self.n += 1
        return k

    def mark_sent(self, row: int, latency_s: float) -> None:
        self._arrays["sent"][row, 0] = 1.0
        self._arrays["latency_s"][row, 0] = latency_s

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: (a[: self.n, 0] if a.shape[1] == 1 else a[: self.n]) for k, a in self._arrays.items()}

    def write(self, path: str | Path, name: str, rate_hz: float, meta: dict) -> Path:
        a = self.arrays()
        extras = {k: v for k, v in a.items() if k not in ("gyr_in_rad_s", "acc_in_m_s2")}
        for k in ("sent", "filled_or_catch_up", "fallback"):
            extras[k] = extras[k].astype(bool)
        extras["latency_s"] = np.nan_to_num(extras["latency_s"], nan=-1.0)  # −1: not sent
        extras["position_out_m"] = np.nan_to_num(extras["position_out_m"], nan=0.0)
        recording = Recording(name=name, source="imuedge-runtime", rate_hz=rate_hz, t_s=np.arange(self.n) * self.period_s,
                              gyr_rad_s=a["gyr_in_rad_s"], acc_m_s2=a["acc_in_m_s2"], extras=extras,
                              meta={**meta, "extra_units": {k: _UNITS[k] for k in extras}})
        return write_recording(recording, path)
