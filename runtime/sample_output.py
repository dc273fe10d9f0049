"""What the estimator hands the loop for each sample it processed: the input it used and what it made of it.

``SampleOutput`` is one sample (overwritten in place); ``SampleOutputs`` is the batch one accepted sample
produced — one output for a live sample, several during a catch-up (the rest window, a held-filled gap), none
while calibrating. The objects are allocated once and reused, so the per-sample path allocates nothing; a
catch-up longer than any before grows the pool once.
"""

from __future__ import annotations

import numpy as np


class SampleOutput:
    __slots__ = ("sample_index", "gyr_in_rad_s", "acc_in_m_s2", "rate_rad_s", "quat_wxyz", "position_m",
                 "position_known", "fallback", "catching_up")

    def __init__(self):
        self.sample_index = 0  # periods since the first sample (lost ones included): the sample's time is index × period
        self.gyr_in_rad_s = np.zeros(3)  # the sample the model was given (before the rest bias is taken off)
        self.acc_in_m_s2 = np.zeros(3)
        self.rate_rad_s = np.zeros(3)  # corrected rate (the calibrated raw gyro on a fallback step and for DPI-LSTM)
        self.quat_wxyz = np.array([1.0, 0.0, 0.0, 0.0])  # attitude at this sample, body → world
        self.position_m = np.zeros(3)  # valid only where position_known
        self.position_known = False
        self.fallback = False  # the rate is the calibrated raw gyro, not the model's
        self.catching_up = False  # a held-filled or rest-window sample: recorded, never sent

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
