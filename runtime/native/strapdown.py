"""The strapdown steps of the estimator on the compiled path: the open-loop attitude stage and DPI-LSTM's window
preintegration, the same maths as ``core/attitude_step.py`` and ``core/window_increments.py`` (which stay the
reference) in one C call each, on ctypes arrays the estimator keeps its attitude and increments in."""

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


class NativeWindowPreintegrator(WindowPreintegrator):
    """``WindowPreintegrator`` with its increments in ctypes arrays and ``add`` in C."""

    def __init__(self, lib: ctypes.CDLL) -> None:
        self._preintegrate = lib.ie_preintegrate
        self.dq, self.dv_m_s, self.dp_m = Quaternion(1.0, 0.0, 0.0, 0.0), Vector(), Vector()
        self.reset()

    def add(self, wx: float, wy: float, wz: float, ax: float, ay: float, az: float, dt_s: float) -> None:
        self._preintegrate(self.dq, self.dv_m_s, self.dp_m, wx, wy, wz, ax, ay, az, dt_s)
