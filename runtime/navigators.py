"""Position on the vehicle, one navigator per model kind, behind one small interface.

- ``DvlNavigator`` (gyro denoisers): dead reckoning p ← p + R(q)·v_DVL·Δt from the latest valid DVL
  velocity, once one has arrived, with the attitude at this sample (before it is advanced).
- ``DpiNavigator`` (DPI-LSTM): the model's increments composed every ``window_frames`` samples with the
  navigation equations (``DpiPose``), starting from the attitude at the first output.
``position_m`` is None until a position is known; ``reset`` starts over.
"""

from __future__ import annotations

import numpy as np

from imuedge.core.attitude_step import rotate
from imuedge.runtime.dpi_pose import DpiPose


class Navigator:
    def __init__(self, initial_position_m):
        self.initial_position_m = np.asarray(initial_position_m, float)
        self.reset()

    def reset(self) -> None:
        self.position_m: np.ndarray | None = None

    def on_dvl(self, vel_body_m_s: np.ndarray, valid: bool) -> None:
        """A DVL measurement (ignored by navigators that do not use it)."""

    def on_model_outputs(self, frame_outputs, quat_wxyz: np.ndarray, samples_done: int) -> None:
        """This sample's model outputs (ignored by navigators that do not use them)."""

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
    def __init__(self, initial_position_m, window_frames: int, period_s: float):
        self.window_frames, self.window_s = window_frames, window_frames * period_s
        super().__init__(initial_position_m)

    def reset(self) -> None:
        super().reset()
        self.pose: DpiPose | None = None

    def on_model_outputs(self, frame_outputs, quat_wxyz: np.ndarray, samples_done: int) -> None:
        """The output at the last frame of each window spans that window: compose it."""
        if self.pose is None:
            self.pose = DpiPose(quat_wxyz, position_m=self.initial_position_m)
        if (samples_done + 1) % self.window_frames == 0:
            dp, dv, dq = (np.asarray(o, float) for o in frame_outputs[:3])
            self.pose.compose(dq, dv, dp, self.window_s)
            self.position_m = self.pose.position_m
