"""Mahony's complementary filter, 6D (gyro + accelerometer), own implementation.

R. Mahony, T. Hamel, J.-M. Pflimlin, "Nonlinear Complementary Filters on the Special Orthogonal
Group", IEEE TAC 53(5), 2008. The accelerometer's direction is compared with the estimated
"up" direction in the body frame; their cross product drives a proportional (kp, 1/s) and an
integral (ki, 1/s², a gyro-bias estimate) correction of the measured rate.

Gains: kp = 0.5 /s, ki = 0 — the defaults of the widely used reference implementation
(S. Madgwick's MahonyAHRS.c: twoKp = 2·0.5, twoKi = 0), fixed, not tuned on any recording here. Written by hand because the filter is
twelve lines and no well-kept package offers a batch Mahony on numpy arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

DEFAULT_KP_PER_S = 0.5
DEFAULT_KI_PER_S2 = 0.0


@dataclass(frozen=True)
class MahonyParams:
    kp_per_s: float = DEFAULT_KP_PER_S
    ki_per_s2: float = DEFAULT_KI_PER_S2


def mahony_6d(gyr_rad_s: np.ndarray, acc_m_s2: np.ndarray, dt_s: np.ndarray, q0: np.ndarray,
              params: MahonyParams = MahonyParams()) -> np.ndarray:
    """Orientation estimates (N, 4), starting at ``q0``; dt_s is (N-1,) or a scalar."""
    n = gyr_rad_s.shape[0]
    dt = np.broadcast_to(np.asarray(dt_s, float), (n - 1,))
    out = np.empty((n, 4))
    w, x, y, z = (float(v) for v in q0)
    out[0] = (w, x, y, z)
    bx = by = bz = 0.0  # integral term (rad/s)
    kp, ki = params.kp_per_s, params.ki_per_s2
    gyr = gyr_rad_s.tolist()
    acc = acc_m_s2.tolist()
    for k in range(n - 1):
        gx, gy, gz = gyr[k]
        ax, ay, az = acc[k]
        norm = math.sqrt(ax * ax + ay * ay + az * az)
        if norm > 0.0:
            ax, ay, az = ax / norm, ay / norm, az / norm
            # estimated world "up" in the body frame: third row of R(q)
            vx = 2.0 * (x * z - w * y)
            vy = 2.0 * (w * x + y * z)
            vz = w * w - x * x - y * y + z * z
            ex, ey, ez = ay * vz - az * vy, az * vx - ax * vz, ax * vy - ay * vx
            bx += ki * ex * dt[k]
            by += ki * ey * dt[k]
            bz += ki * ez * dt[k]
            gx += kp * ex + bx
            gy += kp * ey + by
            gz += kp * ez + bz
        # exact quaternion exponential of the corrected rate over dt
        hx, hy, hz = 0.5 * gx * dt[k], 0.5 * gy * dt[k], 0.5 * gz * dt[k]
        half = math.sqrt(hx * hx + hy * hy + hz * hz)
        c = math.cos(half)
        s = math.sin(half) / half if half > 1e-12 else 1.0
        dw, dx, dy, dz = c, s * hx, s * hy, s * hz
        w, x, y, z = (
            w * dw - x * dx - y * dy - z * dz,
            w * dx + x * dw + y * dz - z * dy,
            w * dy - x * dz + y * dw + z * dx,
            w * dz + x * dy - y * dx + z * dw,
        )
        qn = math.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w / qn, x / qn, y / qn, z / qn
        out[k + 1] = (w, x, y, z)
    return out
