"""A magnetometer's readings on a recording's IMU time grid: each reading at the first IMU sample at or after its
time (the sample the runtime would take it with: IMU_MAG goes out before that sample's frames), NaN at the samples
with no reading — the recording format's "at its own rate". Readings before the first or after the last IMU
sample are outside the recording; two readings on one sample (a magnetometer faster than the IMU) keep the later
one, and the count of those is returned so the reader can say it."""

from __future__ import annotations

import numpy as np


def readings_on_grid(t_imu_s: np.ndarray, t_mag_s: np.ndarray, mag: np.ndarray) -> tuple[np.ndarray, int]:
    """((N, 3) readings on the IMU samples, NaN elsewhere; readings merged into a later one on the same sample)."""
    out = np.full((len(t_imu_s), 3), np.nan)
    index = np.searchsorted(t_imu_s, t_mag_s, side="left")
    inside = (index < len(t_imu_s)) & (t_mag_s >= t_imu_s[0])
    index, values = index[inside], np.asarray(mag, float)[inside]
    out[index] = values  # numpy keeps the last of repeated indices: the later reading
    return out, int(len(index) - len(np.unique(index)))
