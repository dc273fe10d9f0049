"""Mahony's complementary filter, 6D (gyro + accelerometer), own implementation, one sample at a time.

R. Mahony, T. Hamel, J.-M. Pflimlin, "Nonlinear Complementary Filters on the Special Orthogonal
Group", IEEE TAC 53(5), 2008. The accelerometer's direction is compared with the estimated
"up" direction in the body frame; their cross product drives a proportional (kp, 1/s) and an
integral (ki, 1/s², a gyro-bias estimate) correction of the measured rate.

Gains: kp = 0.5 /s, ki = 0 — the defaults of the widely used reference implementation
(S. Madgwick's MahonyAHRS.c: twoKp = 2·0.5, twoKi = 0), fixed, not tuned on any recording here.
Written by hand because the filter is twelve lines and no well-kept package offers it on numpy with
aarch64 wheels; the same ``MahonyFilter.update`` runs offline (``attitude_filter.fused_attitude``, which the
baselines use too) and on the vehicle.
Plain Python floats: one sample costs about 2 µs, numpy's small-array calls would cost ten times that.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

DEFAULT_KP_PER_S = 0.5
DEFAULT_KI_PER_S2 = 0.0


@dataclass(frozen=True)
class MahonyParams:
    kp_per_s: float = DEFAULT_KP_PER_S
    ki_per_s2: float = DEFAULT_KI_PER_S2


class MahonyFilter:
    """State: the attitude q (w, x, y, z body → world) and the integral term (rad/s)."""

    def __init__(self, q0, params: MahonyParams = MahonyParams()):
        self.params = params
        self.reset(q0)

    def reset(self, q0) -> None:
        self.q = [float(v) for v in q0]
        self.integral_rad_s = [0.0, 0.0, 0.0]

    def update(self, gx: float, gy: float, gz: float, ax: float, ay: float, az: float, dt: float) -> list[float]:
        """Advance by one sample (rate rad/s, specific force m/s², dt s); returns the new q (the same list)."""
        w, x, y, z = self.q
        kp, ki = self.params.kp_per_s, self.params.ki_per_s2
        norm = math.sqrt(ax * ax + ay * ay + az * az)
        if norm > 0.0:
            ax, ay, az = ax / norm, ay / norm, az / norm
            # estimated world "up" in the body frame: third row of R(q)
            vx = 2.0 * (x * z - w * y)
            vy = 2.0 * (w * x + y * z)
            vz = w * w - x * x - y * y + z * z
            ex, ey, ez = ay * vz - az * vy, az * vx - ax * vz, ax * vy - ay * vx
            b = self.integral_rad_s
            b[0] += ki * ex * dt
            b[1] += ki * ey * dt
            b[2] += ki * ez * dt
            gx += kp * ex + b[0]
            gy += kp * ey + b[1]
            gz += kp * ez + b[2]
        # exact quaternion exponential of the corrected rate over dt
        hx, hy, hz = 0.5 * gx * dt, 0.5 * gy * dt, 0.5 * gz * dt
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
        q = self.q
        q[0], q[1], q[2], q[3] = w / qn, x / qn, y / qn, z / qn
        return q

