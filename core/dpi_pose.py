"""Compose DPI-LSTM's window increments into a pose with the navigation equations (numpy, no torch).

R_k = R_s ΔR,  v_k = v_s + g Δt + R_s Δv,  p_k = p_s + v_s Δt + ½ g Δt² + R_s Δp   (world z up, g = −9.80665 ẑ)
(Forster et al. 2017): the one composition, per window on the vehicle (``runtime/navigators.py``) and over a
whole recording offline (``train/preintegration.compose_increments``, what ``imuedge eval`` scores)."""

from __future__ import annotations

import numpy as np

from imuedge.core.constants import GRAVITY_WORLD_M_S2
from imuedge.core.rotations import quat_multiply, quat_rotate


class DpiPose:
    def __init__(self, quat_wxyz: np.ndarray, velocity_m_s=None, position_m=None):
        self.quat = np.asarray(quat_wxyz, float).copy()
        self.velocity_m_s = np.zeros(3) if velocity_m_s is None else np.asarray(velocity_m_s, float).copy()
        self.position_m = np.zeros(3) if position_m is None else np.asarray(position_m, float).copy()

    def compose(self, dq_wxyz, dv_m_s, dp_m, dt_s: float) -> None:
        dq = np.asarray(dq_wxyz, float)
        dq = dq / np.linalg.norm(dq)
        rotated_dv, rotated_dp = quat_rotate(self.quat, np.asarray(dv_m_s, float)), quat_rotate(self.quat, np.asarray(dp_m, float))
        self.position_m += self.velocity_m_s * dt_s + 0.5 * GRAVITY_WORLD_M_S2 * dt_s**2 + rotated_dp
        self.velocity_m_s += GRAVITY_WORLD_M_S2 * dt_s + rotated_dv
        self.quat = quat_multiply(self.quat, dq)
        self.quat /= np.linalg.norm(self.quat)
