"""The strapdown steps of the estimator on the compiled path: the open-loop and Mahony attitude stages and DPI-LSTM's
window preintegration, the same maths as ``core/attitude_step.py``, ``core/mahony_filter.py`` and
``core/window_increments.py`` (which stay the reference) in one C call each, on ctypes arrays the estimator keeps
its attitude, increments and Mahony's integral term in."""

from __future__ import annotations

import ctypes

from imuedge.core.window_increments import WindowPreintegrator

Quaternion = ctypes.c_double * 4
Vector = ctypes.c_double * 3


class NativeIntegrateAttitude:
    """``IntegrateAttitude`` (q ← normalise(q ⊗ exp(ω·Δt))) on a ``Quaternion``."""

    def __init__(self, lib: ctypes.CDLL):
        self._integrate = lib.ie_integrate_attitude

    def reset(self, q0) -> None:
        pass

    def advance(self, q, gx, gy, gz, ax, ay, az, dt_s: float) -> None:
        self._integrate(q, gx, gy, gz, dt_s)


class NativeMahonyAttitude:
    """``MahonyAttitude`` (core/mahony_filter.py's update) on a ``Quaternion``, its integral term in a ``Vector``."""

    def __init__(self, lib: ctypes.CDLL, kp_per_s: float, ki_per_s2: float):
        self._update = lib.ie_mahony_update
        self.kp_per_s, self.ki_per_s2 = kp_per_s, ki_per_s2
        self.integral_rad_s = Vector()

    def reset(self, q0) -> None:
        self.integral_rad_s[:] = (0.0, 0.0, 0.0)

    def advance(self, q, gx, gy, gz, ax, ay, az, dt_s: float, mx=None, my=None, mz=None) -> None:
        self._update(q, self.integral_rad_s, self.kp_per_s, self.ki_per_s2, gx, gy, gz, ax, ay, az, dt_s)


class NativeWindowPreintegrator(WindowPreintegrator):
    """``WindowPreintegrator`` with its increments in ctypes arrays and ``add`` in C."""

    def __init__(self, lib: ctypes.CDLL) -> None:
        self._preintegrate = lib.ie_preintegrate
        self.dq, self.dv_m_s, self.dp_m = Quaternion(1.0, 0.0, 0.0, 0.0), Vector(), Vector()
        self.reset()

    def add(self, wx: float, wy: float, wz: float, ax: float, ay: float, az: float, dt_s: float) -> None:
        self._preintegrate(self.dq, self.dv_m_s, self.dp_m, wx, wy, wz, ax, ay, az, dt_s)
