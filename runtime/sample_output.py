"""What the estimator hands the loop for each sample it processed: the input it used and what it made of it.

``SampleOutput`` is one sample (overwritten in place); ``SampleOutputs`` is the batch one accepted sample
produced — one output for a live sample, several during a catch-up (the rest window, a held-filled gap), none
while calibrating. The objects are allocated once and reused, so the per-sample path allocates nothing; a
catch-up longer than any before grows the pool once.
"""

from __future__ import annotations

import numpy as np

# The recorded values of one output, in the recording's column order after ``sample_index``
# (runtime/run_recorder.py): the arrays below are views of one row, so the recorder stores a sample in one copy.
VALUES = {"gyr_in_rad_s": 3, "acc_in_m_s2": 3, "rate_rad_s": 3, "quat_wxyz": 4, "position_m": 3}
VALUES_WIDTH = sum(VALUES.values())


class SampleOutput:
    __slots__ = ("sample_index", "values", "gyr_in_rad_s", "acc_in_m_s2", "rate_rad_s", "quat_wxyz", "position_m",
                 "position_known", "fallback", "catching_up", "mag_in_uT")

    def __init__(self):
        self.sample_index = 0  # periods since the first sample (lost ones included): the sample's time is index × period
        self.values = np.zeros(VALUES_WIDTH)
        views, start = {}, 0
        for name, width in VALUES.items():
            views[name], start = self.values[start:start + width], start + width
        self.gyr_in_rad_s = views["gyr_in_rad_s"]  # the sample the model was given (before the rest bias is taken off)
        self.acc_in_m_s2 = views["acc_in_m_s2"]
        self.rate_rad_s = views["rate_rad_s"]  # corrected rate (the calibrated raw gyro on a fallback step and for DPI-LSTM)
        self.quat_wxyz = views["quat_wxyz"]  # attitude at this sample, body → world
        self.quat_wxyz[0] = 1.0
        self.position_m = views["position_m"]  # valid only where position_known
        self.position_known = False
        self.fallback = False  # the rate is the calibrated raw gyro, not the model's
        self.catching_up = False  # a held-filled or rest-window sample: recorded, never sent
        self.mag_in_uT = np.full(3, np.nan)  # the magnetometer reading that came with the sample (µT); NaN: none

    @property
    def position_or_none(self) -> np.ndarray | None:
        return self.position_m if self.position_known else None


class SampleOutputs:
    """The outputs of one accepted sample: ``items[:count]``, in sample order."""

    def __init__(self):
        self.items = [SampleOutput()]
        self.count = 0

    def clear(self) -> None:
        self.count = 0

    def next_slot(self) -> SampleOutput:
        if self.count == len(self.items):
            self.items.append(SampleOutput())  # only when a catch-up is longer than any before it
        out = self.items[self.count]
        self.count += 1
        return out

    def __iter__(self):
        items = self.items
        for i in range(self.count):
            yield items[i]
