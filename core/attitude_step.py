"""One sample of strapdown attitude and DVL position, in plain floats.

The vectorised numpy versions in ``rotations`` are right for whole recordings; for one sample at
500 Hz their per-call overhead (about 10 small-array calls, ~60 µs) was a third of the loop's time
(measured with cProfile). These do the same maths — q ⊗ exp(ω·Δt), R(q)·v — on Python floats, and
``tests/test_runtime_attitude.py`` checks them against the numpy versions.
"""

from __future__ import annotations

import math


def integrate_attitude(q: list[float], wx: float, wy: float, wz: float, dt_s: float) -> None:
    """q ← normalise(q ⊗ exp(ω·dt)) in place; q = [w, x, y, z]."""
    rx, ry, rz = wx * dt_s, wy * dt_s, wz * dt_s
    angle = math.sqrt(rx * rx + ry * ry + rz * rz)
    half = 0.5 * angle
    if angle > 1e-12:
        s = math.sin(half) / angle
        ew, ex, ey, ez = math.cos(half), rx * s, ry * s, rz * s
    else:  # series: exact to double precision for such small angles
        ew, ex, ey, ez = 1.0 - half * half / 2.0, 0.5 * rx, 0.5 * ry, 0.5 * rz
    w, x, y, z = q
    nw = w * ew - x * ex - y * ey - z * ez
    nx = w * ex + x * ew + y * ez - z * ey
    ny = w * ey - x * ez + y * ew + z * ex
    nz = w * ez + x * ey - y * ex + z * ew
    norm = math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    q[0], q[1], q[2], q[3] = nw / norm, nx / norm, ny / norm, nz / norm


def rotate(q: list[float], vx: float, vy: float, vz: float) -> tuple[float, float, float]:
    """R(q)·v for a unit quaternion q = [w, x, y, z]: v + w·t + u × t with t = 2·u × v."""
    w, x, y, z = q
    tx, ty, tz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx))
