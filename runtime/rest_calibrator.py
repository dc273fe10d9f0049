"""Start-up rest calibration, one sample at a time (Fusion-style: its own small module).

Buffers the first rest window; when it is full, ``rest_statistics`` (the same function the offline
model input uses) says whether the IMU was still, the gyro bias over the window, and the mean specific
force the attitude is levelled from. The buffered samples are then handed back so the model sees them
exactly as offline.
"""

from __future__ import annotations

import numpy as np

from imuedge.core.rest_calibration import RestCheck, rest_statistics, rest_window_frames, specific_force_bias_m_s2


class RestCalibrator:
    def __init__(self, window_s: float, rate_hz: float, enabled: bool):
        self.window_s = window_s
        self.window_frames = rest_window_frames(window_s, rate_hz) if enabled else 0
        self.rows = np.zeros((self.window_frames, 6))  # gyro rad/s (3), specific force m/s² (3)
        self.reset()

    def reset(self) -> None:
        self.collected = 0
        self.result: RestCheck | None = None

    @property
    def done(self) -> bool:
        return self.collected >= self.window_frames

    def add_held(self) -> bool:
        """A lost sample inside the window: the last one repeated (as the live path holds a gap), so the window
        keeps its time base and every sample period gets its row. True when the window is now complete."""
        k = self.collected
        last = self.rows[k - 1] if k > 0 else np.zeros(6)
        return self.add(last[:3].copy(), last[3:].copy())

    def add(self, gyr_rad_s: np.ndarray, acc_m_s2: np.ndarray) -> bool:
        """Buffer one sample; True when the window is complete and ``result`` is set."""
        k = self.collected
        self.rows[k, :3], self.rows[k, 3:] = gyr_rad_s, acc_m_s2
        self.collected += 1
        if not self.done:
            return False
        self.result = rest_statistics(self.rows[:, :3], self.rows[:, 3:], self.window_s)
        return True

    @property
    def gyro_bias_rad_s(self) -> np.ndarray:
        """The bias to remove: the rest mean if the IMU was still, else zero (no calibration beats a wrong one)."""
        if self.result is None or not self.result.at_rest:
            return np.zeros(3)
        return self.result.gyro_bias_rad_s

    @property
    def specific_force_bias_m_s2(self) -> np.ndarray:
        """The rest's specific-force error along gravity (zero when not at rest): Bias INS removes it, and so does
        the preintegration a residual DPI-LSTM corrects; the model's own input keeps the raw specific force."""
        if self.result is None or not self.result.at_rest:
            return np.zeros(3)
        return specific_force_bias_m_s2(self.result)
