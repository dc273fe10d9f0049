"""Per IMU sample: model step with carried state → corrected rate → attitude → position.

The steps, in order (``on_sample``):
1. start-up rest calibration (if the model was trained with it): buffer the first rest window, take
   the gyro bias where the IMU was still, level the attitude from the mean specific force, then run
   the buffered samples through the model so its state is exactly what the offline model has;
2. lost samples: up to ``max_fill_frames`` are held-filled (the last sample repeated, counted) so the
   conv buffers keep their time base; a longer gap resets the model state (counted);
3. the model step; if it raises or misses its deadline, the rest-calibrated raw gyro is used for
   this sample and the health says "fallback";
4. attitude q ← q ⊗ exp(ω·Δt) (the output carries the attitude at this sample, as the offline
   integration does), DVL dead reckoning p ← p + R(q)·v_DVL·Δt, or DPI-LSTM's pose every W samples.
"""

from __future__ import annotations

import time

import numpy as np

from imuedge.errors import ModelError
from imuedge.runtime.dpi_pose import DpiPose
from imuedge.runtime.model_directory import ModelDirectory
from imuedge.runtime.model_stepper import ModelStepper
from imuedge.runtime.rest_calibration import rest_statistics, rest_window_frames
from imuedge.runtime.attitude_step import integrate_attitude, rotate
from imuedge.runtime.rotations import level_from_accelerometer
from imuedge.runtime.runtime_config import EstimatorConfig

_FAILURES_BEFORE_RESET = 10


class Estimator:
    def __init__(self, directory: ModelDirectory, cfg: EstimatorConfig, health):
        self.health, self.cfg = health, cfg
        m = directory.manifest
        self.period_s = 1.0 / directory.sample_rate_hz
        self.deadline_s = cfg.deadline_s if cfg.deadline_s is not None else 0.8 * self.period_s
        self.is_dpi = m["model_kind"] == "dpi_lstm"
        self.window_frames = self._increment_window_frames(m) if self.is_dpi else None
        self.stepper = ModelStepper(directory, cfg.precision)
        rf = m["receptive_field_frames"]
        limit = rf if rf else int(round(cfg.reset_after_gap_s / self.period_s))
        self.max_fill_frames = cfg.max_fill_frames if cfg.max_fill_frames is not None else limit
        calibrate = {"model": bool(m["input_conventions"]["rest_calibration"]), "on": True, "off": False}[cfg.rest_calibration]
        window_s = float(m["input_conventions"]["rest_window_s"])
        self.rest_window_s = window_s
        self.calibration_frames = rest_window_frames(window_s, directory.sample_rate_hz) if calibrate else 0
        self._calibration = np.zeros((self.calibration_frames, 6))
        self.calibrated = self.calibration_frames == 0
        self.gyro_bias_rad_s = np.zeros(3)
        self.rest_applied = False
        self.quat = None if cfg.initial_quat_wxyz is None else np.asarray(cfg.initial_quat_wxyz, float)
        self.position_m = None
        self.dvl_velocity_m_s = np.zeros(3)
        self.dvl_seen = False
        self.dpi_pose = None
        self.samples = 0  # samples handed to the model (filled ones included)
        self.sample_index = -1  # sample periods since the first sample, lost ones included
        self._failures = 0
        self.rate_rad_s = np.zeros(3)
        self._quat_floats = [1.0, 0.0, 0.0, 0.0]
        self.fallback = False
        self._model_in = np.zeros(3)
        self._last_gyr, self._last_acc = np.zeros(3), np.zeros(3)  # the sample in hand (held-fill repeats it)
        self.record = None  # set by the loop: called with (estimator, sample index, sent) after each sample

    @staticmethod
    def _increment_window_frames(manifest) -> int:
        """Frames each DPI-LSTM increment spans (the manifest's; composing with another span would be wrong)."""
        frames = manifest.get("increment_window_frames")
        if not frames:
            raise ModelError("manifest.json of a DPI-LSTM model has no increment_window_frames; re-export it with "
                             "`imuedge export` (this runtime composes increments over exactly that many frames)")
        return int(frames)

    # --- the pipeline ---------------------------------------------------------------------
    def on_sample(self, gyr_rad_s: np.ndarray, acc_m_s2: np.ndarray, steps: int) -> bool:
        """Process one accepted sample; True when an output for it is ready (False while calibrating)."""
        if not self.calibrated:
            return self._collect_calibration(gyr_rad_s, acc_m_s2)
        if steps > 1:
            self._bridge_gap(steps - 1)
        self._process(gyr_rad_s, acc_m_s2)
        return True

    def _collect_calibration(self, gyr, acc) -> bool:
        self.health.mode = "calibrating"
        k = self.samples
        self._calibration[k, :3], self._calibration[k, 3:] = gyr, acc
        self.samples += 1
        if self.samples < self.calibration_frames:
            return False
        rest = rest_statistics(self._calibration[:, :3], self._calibration[:, 3:], self.rest_window_s)
        self.rest_applied = rest.at_rest
        self.gyro_bias_rad_s = rest.gyro_bias_rad_s if rest.at_rest else np.zeros(3)
        if self.quat is None:
            self.quat = level_from_accelerometer(rest.acc_mean_m_s2)
        self.calibrated, self.samples = True, 0
        self._process_block(self._calibration)  # catch up: the model sees the rest window as offline
        return False

    def _bridge_gap(self, lost: int) -> None:
        if lost <= self.max_fill_frames:
            self.health.event("samples_filled", lost)
            self._process_block(np.tile(np.concatenate([self._last_gyr, self._last_acc]), (lost, 1)))
            return
        self.health.fault("state_reset", detail=f"gap of {lost} samples > {self.max_fill_frames}")
        self.stepper.reset()
        self.sample_index += lost
        self._advance_navigation(self.rate_rad_s, lost * self.period_s)  # best available over the gap

    def _process(self, gyr, acc, catching_up: bool = False) -> None:
        self._begin(gyr, acc)
        outputs = self._step(self._model_in, acc)
        self._finish(None if outputs is None else [o[0, 0] for o in outputs], catching_up)

    def _process_block(self, rows: np.ndarray) -> None:
        """Samples that are not live (the rest window, held-filled gaps): chunked steps where the model
        directory has them (T = 10 makes a 1,500-sample catch-up ~8× faster), the same state throughout."""
        chunk = self.stepper.chunk_frames
        whole = len(rows) - len(rows) % chunk if chunk > 1 else 0
        for start in range(0, whole, chunk):
            block = rows[start:start + chunk].astype(np.float32)
            block[:, :3] -= self.gyro_bias_rad_s
            try:
                outputs = self.stepper.step_chunk(block)
            except Exception as exc:  # noqa: BLE001 — counted; these samples go through the T = 1 path instead
                self.health.fault("step_failed", detail=f"chunked step: {exc!r}")
                for row in rows[start:start + chunk]:
                    self._process(row[:3], row[3:], catching_up=True)
                continue
            for i, row in enumerate(rows[start:start + chunk]):
                self._begin(row[:3], row[3:])
                self._finish([o[0, i] for o in outputs], catching_up=True)
        for row in rows[whole:]:
            self._process(row[:3], row[3:], catching_up=True)

    def _begin(self, gyr, acc) -> None:
        if self.quat is None:
            self.quat = level_from_accelerometer(acc)
        self._model_in[:] = gyr
        self._model_in -= self.gyro_bias_rad_s
        self._last_gyr[:] = gyr
        self._last_acc[:] = acc
        self.sample_index += 1

    def _finish(self, frame_outputs, catching_up: bool) -> None:
        """``frame_outputs``: this sample's row of each model output, or None (fallback)."""
        if self.is_dpi:
            self.rate_rad_s[:] = self._model_in  # DPI-LSTM gives pose, not a rate: attitude from the calibrated gyro
            if frame_outputs is not None:
                self._on_dpi_outputs(frame_outputs)
        elif frame_outputs is not None:
            self.rate_rad_s[:] = frame_outputs[0]
        else:
            self.rate_rad_s[:] = self._model_in
        self.samples += 1
        if self.record is not None:
            self.record(self, catching_up)
        self._advance_navigation(self.rate_rad_s, self.period_s)

    def _step(self, gyr, acc):
        started = time.perf_counter()
        try:
            outputs = self.stepper.step(gyr, acc)
        except Exception as exc:  # noqa: BLE001 — any failure of the step falls back, counted and logged
            self._failures += 1
            self.fallback = True
            self.health.fault("step_failed", detail=repr(exc))
            self.health.event("fallback_steps")
            if self._failures >= _FAILURES_BEFORE_RESET:
                self.stepper.reset()
                self.health.fault("state_reset", detail="repeated step failures")
                self._failures = 0
            return None
        self._failures = 0
        if time.perf_counter() - started > self.deadline_s:
            self.fallback = True
            self.health.fault("deadline_miss")
            self.health.event("fallback_steps")
            return None
        self.fallback = False
        return outputs

    def _on_dpi_outputs(self, outputs) -> None:
        if self.dpi_pose is None:
            self.dpi_pose = DpiPose(self.quat, position_m=self.cfg.initial_position_m)
        if (self.samples + 1) % self.window_frames == 0 and self.samples + 1 >= self.window_frames:
            dp, dv, dq = (np.asarray(o, float) for o in outputs[:3])
            self.dpi_pose.compose(dq, dv, dp, self.window_frames * self.period_s)
            self.position_m = self.dpi_pose.position_m

    # --- navigation -----------------------------------------------------------------------
    def on_dvl(self, vel_body_m_s: np.ndarray, valid: bool) -> None:
        if valid:
            self.dvl_velocity_m_s[:] = vel_body_m_s
            if not self.dvl_seen:
                self.dvl_seen = True
                self.position_m = np.asarray(self.cfg.initial_position_m, float).copy()

    def _advance_navigation(self, rate_rad_s: np.ndarray, dt_s: float) -> None:
        q = self._quat_floats
        q[:] = self.quat  # the attitude at this sample stays in self.quat until it is recorded and sent
        if self.dvl_seen and not self.is_dpi:
            v = self.dvl_velocity_m_s
            dx, dy, dz = rotate(q, float(v[0]), float(v[1]), float(v[2]))
            p = self.position_m
            p[0] += dx * dt_s
            p[1] += dy * dt_s
            p[2] += dz * dt_s
        integrate_attitude(q, float(rate_rad_s[0]), float(rate_rad_s[1]), float(rate_rad_s[2]), dt_s)
        self.quat[:] = q
