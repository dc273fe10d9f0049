"""Window increments for DPI-LSTM: the plain IMU preintegration of a window and the residual
correction a residual DPI-LSTM adds to it (numpy and plain floats; no torch).

A residual model does not regress the increments (ΔR, Δv, Δp over W frames) from scratch: it outputs
a small correction to the IMU's own preintegration of the same frames,

    ΔR = ΔR_imu ⊗ Exp(δθ),   Δv = Δv_imu + δv,   Δp = Δp_imu + δp,

so a model whose correction is zero (as an untrained one is) *is* plain preintegration (Bias INS on
the rest-calibrated input). Training and ``imuedge eval`` preintegrate whole recordings with
``imuedge.train.evaluation.preintegration.imu_increments``; the vehicle does it a sample at a time with
``WindowPreintegrator`` (the same ZOH maths: the attitude at the start of each sample interval rotates
that sample's specific force, then the gyro advances it), and ``apply_corrections`` is shared.
"""

from __future__ import annotations

import numpy as np

from imuedge.core.attitude_step import integrate_attitude, rotate
from imuedge.core.rotations import quat_multiply, so3_exp

ABSOLUTE_OUTPUTS = {"delta_p_m": 3, "delta_v_m_s": 3, "delta_quat_wxyz": 4}
RESIDUAL_OUTPUTS = {"delta_p_correction_m": 3, "delta_v_correction_m_s": 3, "delta_rotvec_correction_rad": 3}


def apply_corrections(dq, dv_m_s, dp_m, dp_correction_m, dv_correction_m_s, rotvec_correction_rad):
    """Corrected increments (dq (…, 4), dv (…, 3), dp (…, 3)) from plain ones and a residual model's outputs."""
    dq = quat_multiply(np.asarray(dq, float), so3_exp(np.asarray(rotvec_correction_rad, float)))
    dq = dq / np.linalg.norm(dq, axis=-1, keepdims=True)
    return dq, np.asarray(dv_m_s, float) + dv_correction_m_s, np.asarray(dp_m, float) + dp_correction_m


class WindowPreintegrator:
    """Preintegrates the samples since ``reset``: dq (list wxyz), dv_m_s, dp_m (lists, body frame at the start)."""

    def __init__(self) -> None:
        self.dq = [1.0, 0.0, 0.0, 0.0]
        self.dv_m_s = [0.0, 0.0, 0.0]
        self.dp_m = [0.0, 0.0, 0.0]
        self.reset()

    def reset(self) -> None:
        self.dq[:] = (1.0, 0.0, 0.0, 0.0)
        self.dv_m_s[:] = (0.0, 0.0, 0.0)
        self.dp_m[:] = (0.0, 0.0, 0.0)

    def add(self, wx: float, wy: float, wz: float, ax: float, ay: float, az: float, dt_s: float) -> None:
        """One sample held over ``dt_s``: rate rad/s, specific force m/s², body frame."""
        fx, fy, fz = rotate(self.dq, ax, ay, az)
        v, p, half_dt2 = self.dv_m_s, self.dp_m, 0.5 * dt_s * dt_s
        p[0] += v[0] * dt_s + fx * half_dt2
        p[1] += v[1] * dt_s + fy * half_dt2
        p[2] += v[2] * dt_s + fz * half_dt2
        v[0] += fx * dt_s
        v[1] += fy * dt_s
        v[2] += fz * dt_s
        integrate_attitude(self.dq, wx, wy, wz, dt_s)
