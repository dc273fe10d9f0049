"""Per IMU sample: model step with carried state → corrected rate → attitude → position.

In named parts (VQF / Fusion style): ``EstimatorCoefficients`` are derived once from the manifest and
the config; ``EstimatorState`` is what moves from sample to sample (readable, resettable); the parts
are a ``RestCalibrator``, a ``GapPolicy``, the ``ModelStepper`` and a ``Navigator`` for the model's
kind. ``on_sample`` reads as its steps:

1. start-up rest calibration (if the model was trained with it): buffer the first rest window, take
   the gyro bias where the IMU was still, level the attitude from the mean specific force, then run
   the buffered samples through the model so its state is exactly what the offline model has;
2. lost samples: the gap policy hold-fills a short gap (the last sample repeated, counted) so the conv
   buffers keep their time base, and resets the model state after a longer one (counted);
3. the model step; if it raises or misses its deadline, the rest-calibrated raw gyro is used for
   this sample and ``state.fallback`` says so;
4. the attitude stage (``core/attitude_filter.py``: open-loop q ← q ⊗ exp(ω·Δt), Mahony or VQF, fed by this
   sample's rate and specific force; the output carries the attitude at this sample, as offline) and the
   navigator's position.

The estimator counts faults and events in ``Health`` but never sets its mode (the loop owns it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from time import perf_counter_ns

import numpy as np

from imuedge.core.attitude_filter import make_attitude_filter
from imuedge.core.model_directory import ModelDirectory
from imuedge.core.rotations import level_from_accelerometer
from imuedge.runtime.gap_policy import FILL, GapPolicy
from imuedge.runtime.model_stepper import ModelStepper
from imuedge.runtime.navigators import DpiNavigator, DvlNavigator, Navigator
from imuedge.runtime.rest_calibrator import RestCalibrator
from imuedge.runtime.runtime_config import EstimatorConfig
from imuedge.runtime.stage_clock import ATTITUDE_POSITION, MODEL_STEP, RECORD, StageClock

FAILURES_BEFORE_RESET = 10
DEFAULT_DEADLINE_PERIODS = 0.8


@dataclass(frozen=True)
class EstimatorCoefficients:
    """Derived once from the manifest and the config."""

    period_s: float
    deadline_s: float
    rest_calibration: bool
    rest_window_s: float
    max_fill_frames: int
    corrects_gyro: bool  # gyro denoisers output the rate; DPI-LSTM outputs pose increments

    @staticmethod
    def derive(directory: ModelDirectory, cfg: EstimatorConfig) -> EstimatorCoefficients:
        m = directory.manifest
        period_s = 1.0 / m.sample_rate_hz
        calibrate = {"model": m.input_conventions.rest_calibration, "on": True, "off": False}[cfg.rest_calibration]
        default_fill = GapPolicy.default_max_fill_frames(m.receptive_field_frames, cfg.reset_after_gap_s, period_s)
        return EstimatorCoefficients(
            period_s=period_s,
            deadline_s=cfg.deadline_s if cfg.deadline_s is not None else DEFAULT_DEADLINE_PERIODS * period_s,
            rest_calibration=calibrate, rest_window_s=m.input_conventions.rest_window_s,
            max_fill_frames=cfg.max_fill_frames if cfg.max_fill_frames is not None else default_fill,
            corrects_gyro=m.model_kind.corrects_gyro)


@dataclass
class EstimatorState:
    quat: np.ndarray | None  # attitude at the current sample, wxyz body → world (None until levelled)
    rate_rad_s: np.ndarray = field(default_factory=lambda: np.zeros(3))  # this sample's rate out
    gyro_bias_rad_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rest_applied: bool = False
    rest_rejected: bool = False  # a rest calibration was configured and the rest window was not still
    samples: int = 0  # samples handed to the model since calibration (filled ones included)
    sample_index: int = -1  # sample periods since the first sample, lost ones included
    fallback: bool = False  # this sample's rate is the calibrated raw gyro, not the model's
    consecutive_failures: int = 0


class Estimator:
    def __init__(self, directory: ModelDirectory, cfg: EstimatorConfig, health, recorder=None,
                 stages: StageClock | None = None):
        self.cfg, self.health, self.recorder = cfg, health, recorder
        self.stages = stages or StageClock()
        self.coefficients = c = EstimatorCoefficients.derive(directory, cfg)
        self._deadline_ns = int(c.deadline_s * 1e9)
        self.stepper = ModelStepper(directory, cfg.precision)
        self.rest = RestCalibrator(c.rest_window_s, directory.sample_rate_hz, c.rest_calibration)
        self.gaps = GapPolicy(c.max_fill_frames)
        self.attitude = make_attitude_filter(cfg.attitude, c.period_s)
        manifest = directory.manifest
        self.navigator: Navigator = (DpiNavigator(cfg.initial_position_m, manifest.increment_window_frames, c.period_s,
                                                  manifest.is_residual)
                                     if manifest.is_dpi else DvlNavigator(cfg.initial_position_m))
        # the sample in hand, public: the recorder reads it, held-fill repeats it
        self.last_gyr_rad_s, self.last_acc_m_s2 = np.zeros(3), np.zeros(3)
        self._model_in = np.zeros(3)
        self._quat_floats = [1.0, 0.0, 0.0, 0.0]
        # this sample's attitude and position, as recorded and as sent (the state moves on to the next sample)
        self.quat_out = np.array([1.0, 0.0, 0.0, 0.0])
        self._position_out = np.zeros(3)
        self._position_known = False
        self.reset()

    def reset(self) -> None:
        """Back to the start: calibration (if any) again, fresh model state, no attitude or position."""
        initial = self.cfg.initial_quat_wxyz
        self.state = EstimatorState(quat=None if initial is None else np.asarray(initial, float).copy())
        self.rest.reset()
        self.stepper.reset()
        self.navigator.reset()
        self._attitude_started = False

    # --- read-outs (the loop, the recorder and the output encoders use these) --------------------
    @property
    def calibrated(self) -> bool:
        return self.rest.done

    @property
    def quat(self) -> np.ndarray | None:
        return self.state.quat

    @property
    def rate_rad_s(self) -> np.ndarray:
        return self.state.rate_rad_s

    @property
    def position_m(self) -> np.ndarray | None:
        return self.navigator.position_m

    @property
    def position_out_m(self) -> np.ndarray | None:
        """This sample's position (None until one is known), as recorded and sent."""
        return self._position_out if self._position_known else None

    @property
    def fallback(self) -> bool:
        return self.state.fallback

    # --- the pipeline ---------------------------------------------------------------------
    def on_sample(self, gyr_rad_s: np.ndarray, acc_m_s2: np.ndarray, steps: int) -> bool:
        """Process one accepted sample; True when an output for it is ready (False while calibrating)."""
        if not self.rest.done:
            lost = steps - 1
            while lost > 0 and not self.rest.done:  # samples lost in the rest window: held, as a live gap would be
                lost -= 1
                self.health.event("samples_filled")
                if self.rest.add_held():
                    self._finish_calibration()
            if not self.rest.done:
                if self.rest.add(gyr_rad_s, acc_m_s2):
                    self._finish_calibration()
                return False
            steps = lost + 1  # the window filled up inside the gap: the rest of it is bridged live, below
        s = self.state
        index_before, samples_before = s.sample_index, s.samples
        try:
            if steps > 1:
                self._bridge_gap(steps - 1)
            self._process(gyr_rad_s, acc_m_s2)
        except Exception:
            # the loop contains it; the sample still takes its place in time, so later samples keep their index
            s.sample_index, s.samples = index_before + steps, samples_before + steps
            raise
        return True

    def on_dvl(self, vel_body_m_s: np.ndarray, valid: bool) -> None:
        self.navigator.on_dvl(vel_body_m_s, valid)

    def _finish_calibration(self) -> None:
        s, rest = self.state, self.rest.result
        s.rest_applied = rest.at_rest
        s.rest_rejected = not rest.at_rest
        if s.rest_rejected:  # loud, never silent: the outputs carry the uncalibrated gyro's bias from here on
            self.health.fault("rest_rejected", detail=f"the first {rest.window_s:g} s were not still (gyro std "
                              f"{rest.gyro_std_rad_s:.2e} rad/s, specific-force norm std {rest.acc_norm_std_m_s2:.3f} m/s^2): "
                              "running without the rest calibration, mode 'uncalibrated'")
        s.gyro_bias_rad_s = self.rest.gyro_bias_rad_s
        self.navigator.set_specific_force_bias(self.rest.specific_force_bias_m_s2)
        if s.quat is None:
            s.quat = level_from_accelerometer(rest.acc_mean_m_s2)
        self._process_block(self.rest.rows)  # catch up: the model sees the rest window as offline

    def _bridge_gap(self, lost: int) -> None:
        if self.gaps.decide(lost) == FILL:
            self.health.event("samples_filled", lost)
            self._process_block(np.tile(np.concatenate([self.last_gyr_rad_s, self.last_acc_m_s2]), (lost, 1)))
            return
        self.health.fault("state_reset", detail=f"gap of {lost} samples > {self.gaps.max_fill_frames}")
        self.stepper.reset()
        self.state.sample_index += lost
        self._advance_attitude_and_position(lost * self.coefficients.period_s)  # best available over the gap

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
            block[:, :3] -= self.state.gyro_bias_rad_s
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
        if whole:
            self._warm_single_step()

    def _warm_single_step(self) -> None:
        try:
            self.stepper.warm_single()
        except Exception as exc:  # noqa: BLE001 — a warm-up that fails is counted; the next live step will tell
            self.health.fault("step_failed", detail=f"warm-up after chunked steps: {exc!r}")

    def _begin(self, gyr, acc) -> None:
        s = self.state
        if s.quat is None:
            s.quat = level_from_accelerometer(acc)
        self._model_in[:] = gyr
        self._model_in -= s.gyro_bias_rad_s
        self.last_gyr_rad_s[:] = gyr
        self.last_acc_m_s2[:] = acc
        s.sample_index += 1

    def _finish(self, frame_outputs, catching_up: bool) -> None:
        """``frame_outputs``: this sample's row of each model output, or None (fallback)."""
        s = self.state
        if self.coefficients.corrects_gyro and frame_outputs is not None:
            s.rate_rad_s[:] = frame_outputs[0]
        else:  # the fallback, and DPI-LSTM (pose, not a rate): attitude from the calibrated gyro
            s.rate_rad_s[:] = self._model_in
        started = perf_counter_ns()
        self.navigator.on_model_outputs(frame_outputs, s.quat, s.samples, self._model_in, self.last_acc_m_s2)
        self.stages.add(ATTITUDE_POSITION, perf_counter_ns() - started)
        self.quat_out[:] = s.quat
        position = self.navigator.position_m
        self._position_known = position is not None
        if self._position_known:
            self._position_out[:] = position
        s.samples += 1
        if self.recorder is not None:
            started = perf_counter_ns()
            try:
                self.recorder.add(self, catching_up)
            except Exception as exc:  # noqa: BLE001 — contained: the recording is dropped, navigation goes on
                self.drop_recorder(exc)
            self.stages.add(RECORD, perf_counter_ns() - started)
        started = perf_counter_ns()
        self._advance_attitude_and_position(self.coefficients.period_s)
        self.stages.add(ATTITUDE_POSITION, perf_counter_ns() - started)

    def drop_recorder(self, exc: BaseException) -> None:
        """A recording that failed is closed and dropped (counted as log_error); outputs keep going out. What it
        had written stays in its journal (``imuedge recover``)."""
        self.health.contained("log_error", exc)
        recorder, self.recorder = self.recorder, None
        try:
            recorder.close_journal()
        except Exception:  # noqa: BLE001, S110 — the failure is already counted; the journal keeps what reached it
            pass

    def _step(self, gyr, acc):
        s = self.state
        started_ns = perf_counter_ns()
        try:
            outputs = self.stepper.step(gyr, acc)
            self.stages.add(MODEL_STEP, perf_counter_ns() - started_ns)
        except Exception as exc:  # noqa: BLE001 — any failure of the step falls back, counted and logged
            s.consecutive_failures += 1
            s.fallback = True
            self.health.fault("step_failed", detail=repr(exc))
            self.health.event("fallback_steps")
            if s.consecutive_failures >= FAILURES_BEFORE_RESET:
                self.stepper.reset()
                self.health.fault("state_reset", detail="repeated step failures")
                s.consecutive_failures = 0
            return None
        s.consecutive_failures = 0
        if not _all_finite(outputs):  # an input the model cannot take (or a poisoned state): never integrated
            s.fallback = True
            self.health.fault("output_non_finite")
            self.health.event("fallback_steps")
            self.stepper.reset()  # a non-finite value in the carried state would stay there
            self.health.fault("state_reset", detail="non-finite model output")
            return None
        if perf_counter_ns() - started_ns > self._deadline_ns:
            s.fallback = True
            self.health.fault("deadline_miss")
            self.health.event("fallback_steps")
            return None
        s.fallback = False
        return outputs

    def _advance_attitude_and_position(self, dt_s: float) -> None:
        s = self.state
        q = self._quat_floats
        q[:] = s.quat  # the attitude at this sample stays in state.quat until it is recorded and sent
        if not self._attitude_started:  # the filter starts from the first attitude (levelled, or from the config)
            self.attitude.reset(q)
            self._attitude_started = True
        self.navigator.advance(q, dt_s)
        r, a = s.rate_rad_s, self.last_acc_m_s2
        self.attitude.advance(q, float(r[0]), float(r[1]), float(r[2]), float(a[0]), float(a[1]), float(a[2]), dt_s)
        s.quat[:] = q


def _all_finite(outputs) -> bool:
    """One sum per output (T = 1: a handful of numbers): NaN or ±inf anywhere makes the sum non-finite.
    Summed as Python floats: numpy's reduction costs ~3 µs a call for three numbers, this ~0.5 µs."""
    for o in outputs:
        if not math.isfinite(sum(o.ravel().tolist())):
            return False
    return True
