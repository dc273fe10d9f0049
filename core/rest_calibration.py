"""Start-up rest calibration: the gyro bias is the mean rate over the first seconds at rest.

A vehicle at its dock (and every BROAD trial) starts at rest; a recording that does not (TUM-VI)
gets no rest calibration rather than a wrong one — ``RestCheck.at_rest`` says which.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imuedge.core.constants import STANDARD_GRAVITY_M_S2
from imuedge.core.recording import Recording

REST_WINDOW_S = 2.0
# Stillness thresholds: BROAD's rests show a gyro std of about 0.002 rad/s and a specific-force
# norm std of about 0.07 m/s²; a hand-held TUM-VI start shows 0.09–0.2 rad/s.
MAX_GYRO_STD_RAD_S = 0.01
MAX_ACC_NORM_STD_M_S2 = 0.2


@dataclass(frozen=True)
class RestCheck:
    at_rest: bool
    gyro_bias_rad_s: np.ndarray  # (3,) mean rate over the window
    acc_mean_m_s2: np.ndarray  # (3,) mean specific force over the window
    gyro_std_rad_s: float
    acc_norm_std_m_s2: float
    window_s: float


def specific_force_bias_m_s2(rest: RestCheck) -> np.ndarray:
    """Accelerometer bias estimate from a rest: at rest only the error of the specific-force
    *norm* is observable without a reference, so the mean is scaled back onto |g|."""
    norm = np.linalg.norm(rest.acc_mean_m_s2)
    return rest.acc_mean_m_s2 * (1.0 - STANDARD_GRAVITY_M_S2 / norm)


def rest_window_frames(window_s: float, rate_hz: float) -> int:
    """Samples in the start-up window: the first round(window · rate) (the runtime counts the same)."""
    return max(2, int(round(window_s * rate_hz)))


def rest_statistics(gyr_rad_s: np.ndarray, acc_m_s2: np.ndarray, window_s: float) -> RestCheck:
    """Statistics of the given start-up samples and whether the IMU was still over them."""
    gyro_std = float(np.max(np.std(gyr_rad_s, axis=0)))
    acc_norm_std = float(np.std(np.linalg.norm(acc_m_s2, axis=1)))
    return RestCheck(
        at_rest=gyro_std <= MAX_GYRO_STD_RAD_S and acc_norm_std <= MAX_ACC_NORM_STD_M_S2,
        gyro_bias_rad_s=gyr_rad_s.mean(axis=0),
        acc_mean_m_s2=acc_m_s2.mean(axis=0),
        gyro_std_rad_s=gyro_std,
        acc_norm_std_m_s2=acc_norm_std,
        window_s=window_s,
    )


def check_rest(recording: Recording, window_s: float = REST_WINDOW_S) -> RestCheck:
    """Statistics of the first ``window_s`` seconds and whether the IMU was still over them."""
    n = rest_window_frames(window_s, recording.rate_hz)
    return rest_statistics(recording.gyr_rad_s[:n], recording.acc_m_s2[:n], window_s)
