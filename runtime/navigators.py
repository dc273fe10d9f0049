"""Position on the vehicle, one navigator per model kind, behind one small interface.

- ``DvlNavigator`` (gyro denoisers): dead reckoning p ← p + R(q)·v_DVL·Δt from the latest valid DVL
  velocity, once one has arrived, with the attitude at this sample (before it is advanced).
- ``DpiNavigator`` (DPI-LSTM): the model's increments composed every ``window_frames`` samples with the
  navigation equations (``DpiPose``), starting from the attitude at the first output. It preintegrates the
  model's input over each window itself (``WindowPreintegrator``): a residual model's corrections are applied
  to that, and a window whose last sample has no model output (a fallback step) is composed from the plain
  preintegration (Bias INS for that window) rather than dropped.
``position_m`` is None until a position is known; ``reset`` starts over.
"""

from __future__ import annotations

import numpy as np

from imuedge.core.attitude_step import rotate
from imuedge.core.dpi_pose import DpiPose
from imuedge.core.window_increments import WindowPreintegrator, apply_corrections


class Navigator:
    def __init__(self, initial_position_m):
        self.initial_position_m = np.asarray(initial_position_m, float)
        self.reset()

    def reset(self) -> None:
        self.position_m: np.ndarray | None = None

    def on_dvl(self, vel_body_m_s: np.ndarray, valid: bool) -> None:
        """A DVL measurement (ignored by navigators that do not use it)."""

    def set_specific_force_bias(self, bias_m_s2: np.ndarray) -> None:
        """The start-up rest's specific-force error (ignored by navigators that do not preintegrate)."""

    def set_period(self, period_s: float) -> None:
        """The source's measured sample period (navigators that integrate with a fixed one take it)."""

    def on_model_outputs(self, frame_outputs, quat_wxyz: np.ndarray, gyr_in_rad_s: np.ndarray,
                         acc_m_s2: np.ndarray) -> None:
        """This sample's model outputs (None: a fallback step) and model input (ignored by navigators that do
        not use them)."""

    def advance(self, quat_floats: list[float], dt_s: float) -> None:
        """Move on by ``dt_s`` with the attitude at this sample."""


class DvlNavigator(Navigator):
    def reset(self) -> None:
        super().reset()
        self.velocity_body_m_s = np.zeros(3)

    def on_dvl(self, vel_body_m_s: np.ndarray, valid: bool) -> None:
        if not valid:
            return
        self.velocity_body_m_s[:] = vel_body_m_s
        if self.position_m is None:
            self.position_m = self.initial_position_m.copy()

    def advance(self, quat_floats: list[float], dt_s: float) -> None:
        p = self.position_m
        if p is None:
            return
        v = self.velocity_body_m_s
        dx, dy, dz = rotate(quat_floats, float(v[0]), float(v[1]), float(v[2]))
        p[0] += dx * dt_s
        p[1] += dy * dt_s
        p[2] += dz * dt_s


class DpiNavigator(Navigator):
    def __init__(self, initial_position_m, window_frames: int, period_s: float, residual: bool = False,
                 preintegrator: WindowPreintegrator | None = None):
        """``preintegrator``: the compiled path's (runtime/native/strapdown.py), else the plain-float one."""
        self.window_frames, self.period_s, self.window_s = window_frames, period_s, window_frames * period_s
        self.residual = residual
        self.preintegrator = preintegrator or WindowPreintegrator()
        super().__init__(initial_position_m)

    def set_period(self, period_s: float) -> None:
        self.period_s, self.window_s = period_s, self.window_frames * period_s

    def reset(self) -> None:
        super().reset()
        self.pose: DpiPose | None = None
        self.samples_in_model = 0  # samples the model has been given since the start (windows end every window_frames)
        self.preintegrator.reset()
        self.acc_bias_m_s2 = (0.0, 0.0, 0.0)

    def set_specific_force_bias(self, bias_m_s2: np.ndarray) -> None:
        self.acc_bias_m_s2 = tuple(float(b) for b in bias_m_s2)

    def on_model_outputs(self, frame_outputs, quat_wxyz: np.ndarray, gyr_in_rad_s: np.ndarray,
                         acc_m_s2: np.ndarray) -> None:
        """The output at the last sample of each window spans that window: compose it."""
        if self.pose is None:
            self.pose = DpiPose(quat_wxyz, position_m=self.initial_position_m)
        g, a, b = gyr_in_rad_s, acc_m_s2, self.acc_bias_m_s2
        self.preintegrator.add(float(g[0]), float(g[1]), float(g[2]), float(a[0]) - b[0], float(a[1]) - b[1],
                               float(a[2]) - b[2], self.period_s)
        self.samples_in_model += 1
        if self.samples_in_model % self.window_frames == 0:
            self.pose.compose(*self._window_increments(frame_outputs), self.window_s)
            self.position_m = self.pose.position_m
            self.preintegrator.reset()

    def _window_increments(self, frame_outputs):
        """(ΔR, Δv, Δp) of the window that ends at this sample."""
        plain = self.preintegrator
        if frame_outputs is None:
            return plain.dq, plain.dv_m_s, plain.dp_m
        if self.residual:
            return apply_corrections(plain.dq, plain.dv_m_s, plain.dp_m, *(np.asarray(o, float) for o in frame_outputs[:3]))
        dp, dv, dq = frame_outputs[:3]
        return dq, dv, dp
