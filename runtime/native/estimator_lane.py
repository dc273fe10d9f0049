"""The compiled estimator steps for a live sample (``estimator_lane.c``): the estimator binds the addresses of its
own arrays once (again when one is replaced: a reset, the rest calibration, the first position) and then makes
two C calls a sample instead of its Python steps; every branch — which samples come here, what a failed,
non-finite or late step means, the health — stays in ``runtime/estimator.py``, which is the reference."""

from __future__ import annotations

import ctypes

import numpy as np

LANE_MAX_OUTPUTS = 8  # LANE_MAX_OUTPUTS in estimator_lane.c
INTEGRATE, MAHONY, VQF = 0, 1, 2
NO_NAVIGATOR, DVL, DPI = 0, 1, 2
STEP_OK, STEP_FAILED, STEP_NON_FINITE = 0, -1, 1

_p = ctypes.c_void_p


class LaneStruct(ctypes.Structure):
    """``ie_lane``, field for field."""

    _fields_ = [("gyr", _p), ("acc", _p), ("bias", _p), ("model_in", _p), ("last_gyr", _p), ("last_acc", _p),
                ("rate", _p), ("quat", _p), ("values", _p), ("step", _p), ("frame", _p),
                ("outputs", _p * LANE_MAX_OUTPUTS), ("output_sizes", ctypes.c_int32 * LANE_MAX_OUTPUTS),
                ("n_outputs", ctypes.c_int32), ("corrects_gyro", ctypes.c_int32), ("attitude", ctypes.c_int32),
                ("navigator", ctypes.c_int32), ("mahony_integral", _p), ("mahony_kp", ctypes.c_double),
                ("mahony_ki", ctypes.c_double), ("vqf", _p), ("dvl_velocity", _p), ("position", _p), ("dq", _p), ("dv", _p),
                ("dp", _p), ("acc_bias", _p), ("preintegration_period_s", ctypes.c_double),
                ("step_ns", ctypes.c_int64), ("checked_ns", ctypes.c_int64), ("attitude_ns", ctypes.c_int64)]


def _address(buffer) -> int:
    return buffer.ctypes.data if isinstance(buffer, np.ndarray) else ctypes.addressof(buffer)


class EstimatorLane:
    def __init__(self, lib: ctypes.CDLL, step, outputs_row: np.ndarray, corrects_gyro: bool, attitude_kind: int,
                 mahony=None, navigator_kind: int = NO_NAVIGATOR):
        """``step``: the estimator's ``NativeStatefulStep`` (T = 1); ``outputs_row``: the live output's values;
        ``mahony``: the ``NativeMahonyAttitude`` where the attitude stage is Mahony (VQF's object is bound with the
        arrays: ``bind``)."""
        self.lane = LaneStruct()
        self._handle = ctypes.addressof(self.lane)  # the struct lives as long as this object
        self._step_call, self._finish_call = lib.ie_lane_step, lib.ie_lane_finish
        lane = self.lane
        lane.step, lane.frame, lane.values = step._handle, step.frames.ctypes.data, outputs_row.ctypes.data
        if len(step.outputs) > LANE_MAX_OUTPUTS:
            raise ValueError(f"{len(step.outputs)} model outputs: the lane takes at most {LANE_MAX_OUTPUTS}")
        for i, output in enumerate(step.outputs):
            if output.dtype != np.float32:
                raise ValueError(f"model output {i} is {output.dtype}: the lane reads float32 outputs")
            lane.outputs[i], lane.output_sizes[i] = output.ctypes.data, output.size
        lane.n_outputs, lane.corrects_gyro = len(step.outputs), int(corrects_gyro)
        lane.attitude, lane.navigator = attitude_kind, navigator_kind
        if mahony is not None:
            lane.mahony_integral = ctypes.addressof(mahony.integral_rad_s)
            lane.mahony_kp, lane.mahony_ki = mahony.kp_per_s, mahony.ki_per_s2
        self._bound: tuple = ()

    def bind(self, bound: tuple, gyr, acc, state, navigator, attitude) -> None:
        """Take the addresses of the arrays the calls use; ``bound``: the objects they came from (the estimator
        compares them each sample and binds again when one is replaced)."""
        lane = self.lane
        if lane.attitude == VQF:
            lane.vqf = attitude._backend._handle  # VQF is remade where the source's period is measured
        lane.gyr, lane.acc = gyr.ctypes.data, acc.ctypes.data
        lane.bias, lane.quat = state.gyro_bias_rad_s.ctypes.data, state.quat.ctypes.data
        lane.model_in, lane.last_gyr = state.model_in_rad_s.ctypes.data, state.last_gyr_rad_s.ctypes.data
        lane.last_acc, lane.rate = state.last_acc_m_s2.ctypes.data, state.rate_rad_s.ctypes.data
        position = getattr(navigator, "position_m", None)
        lane.position = position.ctypes.data if position is not None else None
        if lane.navigator == DVL:
            lane.dvl_velocity = navigator.velocity_body_m_s.ctypes.data
        elif lane.navigator == DPI:
            p = navigator.preintegrator
            lane.dq, lane.dv, lane.dp = _address(p.dq), _address(p.dv_m_s), _address(p.dp_m)
            self._acc_bias = (ctypes.c_double * 3)(*navigator.acc_bias_m_s2)  # kept: the struct points into it
            lane.acc_bias = ctypes.addressof(self._acc_bias)
            lane.preintegration_period_s = navigator.period_s
        self._bound = bound

    def is_bound_to(self, bound: tuple) -> bool:
        mine = self._bound
        if len(mine) != len(bound):
            return False
        for a, b in zip(mine, bound):
            if a is not b:
                return False
        return True

    def step(self, binding: int) -> int:
        return self._step_call(self._handle, binding)

    def finish(self, use_model: bool, dt_s: float) -> None:
        self._finish_call(self._handle, use_model, dt_s)
