"""Per IMU sample: model step with carried state → corrected rate → attitude → position.

In named parts (VQF / Fusion style): ``EstimatorCoefficients`` are derived once from the manifest and
the config; ``EstimatorState`` is what moves from sample to sample (readable, resettable); the parts
are a ``RestCalibrator``, a ``GapPolicy``, the ``ModelStepper`` and a ``Navigator`` for the model's
kind. ``on_sample(sample)`` returns the ``SampleOutputs`` that sample produced — the estimator knows nothing of
where they go (the loop hands them to the link and the recorder) — and reads as its steps:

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

import logging
import math
from dataclasses import dataclass, field
from time import perf_counter_ns

import numpy as np

from imuedge.core.attitude_filter import VQF_FILTERS, make_attitude_filter
from imuedge.core.errors import ModelError
from imuedge.core.model_directory import ModelDirectory
from imuedge.core.rotations import level_from_accelerometer
from imuedge.runtime.gap_policy import FILL, GapPolicy
from imuedge.runtime.imu_decoders import DvlMeasurement, ImuSample
from imuedge.runtime.model_stepper import ModelStepper
from imuedge.runtime.native.estimator_lane import STEP_FAILED, STEP_OK
from imuedge.runtime.navigators import DpiNavigator, DvlNavigator, Navigator
from imuedge.runtime.rest_calibrator import RestCalibrator
from imuedge.runtime.runtime_config import EstimatorConfig
from imuedge.runtime.sample_output import SampleOutputs
from imuedge.runtime.stage_clock import ATTITUDE_POSITION, MODEL_STEP, StageClock

NAN = float("nan")
MAG_STALE_AFTER_S = 2.0  # vqf9d: no magnetometer reading for this long is counted (heading is then unobserved)

log = logging.getLogger("imuedge.runtime")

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
    # the sample in hand (a held fill repeats it) and the model's input made from it (the rest bias taken off)
    last_gyr_rad_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    last_acc_m_s2: np.ndarray = field(default_factory=lambda: np.zeros(3))
    model_in_rad_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rest_applied: bool = False
    rest_rejected: bool = False  # a rest calibration was configured and the rest window was not still
    attitude_started: bool = False  # the attitude filter has been started from the first attitude
    sample_index: int = -1  # the one clock: sample periods since the first sample, lost ones included
    fallback: bool = False  # this sample's rate is the calibrated raw gyro, not the model's
    consecutive_failures: int = 0


def vqf_backend_for(attitude_cfg, native_library):
    """VQF's backend for the runtime: the native library's copy of VQF's C++ wherever the library loads (the
    vehicle's, and the same on every machine), else the ``vqf`` package; None where the stage is no VQF."""
    if attitude_cfg.filter not in VQF_FILTERS:
        return None
    if native_library is None:
        from imuedge.runtime.native.library import load_library

        native_library, _ = load_library()
    if native_library is None:
        return None  # the package, or a ConfigError naming both at make_attitude_filter
    from imuedge.runtime.native.vqf_attitude import native_vqf_backend

    return native_vqf_backend(native_library)


class Estimator:
    def __init__(self, directory: ModelDirectory, cfg: EstimatorConfig, health, stages: StageClock | None = None,
                 native_library=None):
        """``native_library``: the compiled per-sample path (runtime/native/), whose strapdown steps then run in C."""
        self.cfg, self.health = cfg, health
        self.stages = stages or StageClock()
        self.coefficients = c = EstimatorCoefficients.derive(directory, cfg)
        self._deadline_ns = int(c.deadline_s * 1e9)
        self.precision = directory.manifest.resolve_precision(cfg.precision)
        self.stepper = ModelStepper(directory, self.precision, native_library)
        self.rest = RestCalibrator(c.rest_window_s, directory.sample_rate_hz, c.rest_calibration)
        self.gaps = GapPolicy(c.max_fill_frames)
        self._vqf_backend = vqf_backend_for(cfg.attitude, native_library)
        self.attitude = make_attitude_filter(cfg.attitude, c.period_s, self._vqf_backend)
        # vqf9d: the live sample's magnetometer reading (NaN: none, and for every sample caught up on), the samples
        # since the last reading, and whether VQF held the field disturbed at the sample before
        self.nine_d = cfg.attitude.filter == "vqf9d"
        self._mag_uT = [NAN, NAN, NAN]
        self._mag_stale_after = max(1, int(round(MAG_STALE_AFTER_S / c.period_s)))
        self._samples_since_mag = 0
        self._mag_was_disturbed = False
        self._rest_mag_uT = np.full((self.rest.window_frames, 3), np.nan)  # the rest window's, for its catch-up
        self.integration_period_s = c.period_s  # the model's, until the source's own is measured (set_source_period)
        self._quat_floats = [1.0, 0.0, 0.0, 0.0]
        preintegrator = None
        if native_library is not None:
            from imuedge.runtime.native import strapdown

            preintegrator = strapdown.NativeWindowPreintegrator(native_library)
            if cfg.attitude.filter == "integrate":  # VQF keeps its own code (C++ behind its backend), on the plain list
                self.attitude = strapdown.NativeIntegrateAttitude(native_library)
                self._quat_floats = strapdown.Quaternion(1.0, 0.0, 0.0, 0.0)
            elif cfg.attitude.filter == "mahony":
                self.attitude = strapdown.NativeMahonyAttitude(native_library, cfg.attitude.mahony_kp_per_s,
                                                               cfg.attitude.mahony_ki_per_s2)
                self._quat_floats = strapdown.Quaternion(1.0, 0.0, 0.0, 0.0)
        manifest = directory.manifest
        self.navigator: Navigator = (DpiNavigator(cfg.initial_position_m, manifest.increment_window_frames, c.period_s,
                                                  manifest.is_residual, preintegrator)
                                     if manifest.is_dpi else DvlNavigator(cfg.initial_position_m))
        self.outputs = SampleOutputs()  # what the sample in hand produced (reused: no allocation per sample)
        self._lane = self._compiled_lane(native_library)
        self.reset()

    def _compiled_lane(self, native_library):
        """The compiled steps for a live sample (runtime/native/estimator_lane.py), where the step runs through the
        C API and the attitude stage is open-loop, Mahony or VQF 6D in the library; None elsewhere (VQF 9D, the
        ``vqf`` package's VQF: the Python steps run every sample)."""
        from imuedge.runtime.native import estimator_lane as lane
        from imuedge.runtime.native.ort_step import NativeStatefulStep
        from imuedge.runtime.native.vqf_attitude import NativeVqf

        single, name = self.stepper._single, self.cfg.attitude.filter
        kinds = {"integrate": lane.INTEGRATE, "mahony": lane.MAHONY, "vqf": lane.VQF}
        if (native_library is None or not isinstance(single, NativeStatefulStep) or name not in kinds
                or (name == "vqf" and not isinstance(self.attitude._backend, NativeVqf))
                or any(o.dtype != np.float32 for o in single.outputs)):
            return None
        navigator = (lane.DPI if isinstance(self.navigator, DpiNavigator) else
                     lane.DVL if isinstance(self.navigator, DvlNavigator) else lane.NO_NAVIGATOR)
        return lane.EstimatorLane(native_library, single, self.outputs.items[0].values, self.coefficients.corrects_gyro,
                                  kinds[name], self.attitude if name == "mahony" else None, navigator)

    def reset(self) -> None:
        """Back to the start: calibration (if any) again, fresh model state, no attitude or position."""
        initial = self.cfg.initial_quat_wxyz
        self.state = EstimatorState(quat=None if initial is None else np.asarray(initial, float).copy())
        self.rest.reset()
        self.stepper.reset()
        self.navigator.reset()
        self._rest_mag_uT[:] = np.nan
        self._mag_uT[:] = (NAN, NAN, NAN)
        self._samples_since_mag, self._mag_was_disturbed = 0, False

    def set_source_period(self, period_s: float) -> None:
        """The source's measured period (within the tolerance of the model's): what every attitude and position
        step integrates from now on. VQF fixes its sample time when made: remade here if it has not started."""
        self.integration_period_s = period_s
        self.navigator.set_period(period_s)
        if self.cfg.attitude.filter in VQF_FILTERS:
            if self.state.attitude_started:
                if period_s != self.coefficients.period_s:
                    log.warning("estimator.attitude.filter %s started before the source's rate was measured: it keeps the "
                                "model's sample time %.6g s (the source's is %.6g s)", self.cfg.attitude.filter,
                                self.coefficients.period_s, period_s)
            else:
                self.attitude = make_attitude_filter(self.cfg.attitude, period_s, self._vqf_backend)

    # --- read-outs for the loop's mode -----------------------------------------------------
    @property
    def calibrated(self) -> bool:
        return self.rest.done

    @property
    def fallback(self) -> bool:
        return self.state.fallback

    # --- the pipeline ---------------------------------------------------------------------
    def on_sample(self, sample: ImuSample) -> SampleOutputs:
        """Process one accepted sample: its outputs, with those of the samples it caught up on before it (a
        bridged gap, the rest window); none while calibrating. If it raises, ``self.outputs`` holds the outputs
        completed before the failure."""
        self.outputs.clear()
        gyr_rad_s, acc_m_s2, periods = sample.gyr_rad_s, sample.acc_m_s2, sample.periods_since_last
        if not self.rest.done:
            lost = periods - 1
            while lost > 0 and not self.rest.done:  # samples lost in the rest window: held, as a live gap would be
                lost -= 1
                self.health.event("samples_filled")
                if self.rest.add_held():
                    self._finish_calibration()
            if not self.rest.done:
                if self.rest.collected < len(self._rest_mag_uT):
                    self._rest_mag_uT[self.rest.collected] = sample.mag_uT
                if self.rest.add(gyr_rad_s, acc_m_s2):
                    self._finish_calibration()
                return self.outputs
            periods = lost + 1  # the window filled up inside the gap: the rest of it is bridged live, below
        s = self.state
        index_before = s.sample_index
        try:
            if periods > 1:
                self._bridge_gap(periods - 1)
            m = sample.mag_uT  # recorded always; the attitude stage uses it where it is vqf9d
            self._mag_uT[0], self._mag_uT[1], self._mag_uT[2] = float(m[0]), float(m[1]), float(m[2])
            self._process(gyr_rad_s, acc_m_s2)
        except Exception:
            # the loop contains it; the sample still takes its place in time, so later samples keep their index
            s.sample_index = index_before + periods
            raise
        return self.outputs

    def on_dvl(self, dvl: DvlMeasurement) -> None:
        self.navigator.on_dvl(dvl.vel_body_m_s, dvl.valid)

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
        # catch up: the model sees the rest window as offline, VQF 9D (and the recording) its magnetometer readings too
        self._process_block(self.rest.rows, self._rest_mag_uT)

    def _bridge_gap(self, lost: int) -> None:
        if self.gaps.decide(lost) == FILL:
            self.health.event("samples_filled", lost)
            s = self.state
            self._process_block(np.tile(np.concatenate([s.last_gyr_rad_s, s.last_acc_m_s2]), (lost, 1)))
            return
        self.health.fault("state_reset", detail=f"gap of {lost} samples > {self.gaps.max_fill_frames}")
        self.stepper.reset()
        self.state.sample_index += lost
        self._advance_attitude_and_position(lost * self.integration_period_s)  # best available over the gap

    def _process(self, gyr, acc, catching_up: bool = False) -> None:
        if self._lane is not None and not catching_up and self._lane_covers():
            self._process_in_lane(gyr, acc)
            return
        self._begin(gyr, acc)
        outputs = self._step(self.state.model_in_rad_s, acc)
        self._finish(None if outputs is None else [o[0, 0] for o in outputs], catching_up)

    def _process_block(self, rows: np.ndarray, mag_rows: np.ndarray | None = None) -> None:
        """Samples that are not live (the rest window, held-filled gaps): chunked steps where the model
        directory has them (T = 10 makes a 1,500-sample catch-up ~8× faster), the same state throughout.
        ``mag_rows``: their magnetometer readings (VQF 9D; NaN rows: none)."""
        chunk = self.stepper.chunk_frames
        take_mag = self._take_mag_row if mag_rows is not None else _no_mag_row
        whole = len(rows) - len(rows) % chunk if chunk > 1 else 0
        for start in range(0, whole, chunk):
            block = rows[start:start + chunk].astype(np.float32)
            block[:, :3] -= self.state.gyro_bias_rad_s
            try:
                outputs = self.stepper.step_chunk(block)
            except Exception as exc:  # noqa: BLE001 — counted; these samples go through the T = 1 path instead
                self.health.fault("step_failed", detail=f"chunked step: {exc!r}")
                for k in range(start, start + chunk):
                    take_mag(mag_rows, k)
                    self._process(rows[k, :3], rows[k, 3:], catching_up=True)
                continue
            for i, row in enumerate(rows[start:start + chunk]):
                self._begin(row[:3], row[3:])
                take_mag(mag_rows, start + i)
                self._finish([o[0, i] for o in outputs], catching_up=True)
        for k in range(whole, len(rows)):
            take_mag(mag_rows, k)
            self._process(rows[k, :3], rows[k, 3:], catching_up=True)
        if whole:
            self._warm_single_step()

    def _lane_covers(self) -> bool:
        """A live sample the compiled steps take: the attitude known and its stage started, the only output of its
        sample, and (DPI-LSTM) not the last sample of a window (composed here)."""
        s, nav = self.state, self.navigator
        if s.quat is None or not s.attitude_started or self.outputs.count:
            return False
        return type(nav) is not DpiNavigator or (nav.pose is not None and (nav.samples_in_model + 1) % nav.window_frames != 0)

    def compiled_loop_ready(self, gyr, acc) -> bool:
        """Whether the compiled loop (runtime/native/sample_loop.py) may take the next live samples: the lane covers
        them (it checks a DPI window's end per sample), none is falling back, and the lane is bound to the arrays
        they will use."""
        s, nav = self.state, self.navigator
        if self._lane is None or not self.rest.done or s.fallback or s.quat is None or not s.attitude_started:
            return False
        if type(nav) is DpiNavigator and nav.pose is None:
            return False
        self._bind_lane(gyr, acc)
        return True

    def finish_compiled_step(self, result: int, mag_uT) -> SampleOutputs:
        """A live sample the compiled loop stepped and handed back (its step failed, was not finite or was late):
        the rest of ``_process_in_lane`` from the step's result, as for any lane sample."""
        self.outputs.clear()
        m = self._mag_uT
        m[0], m[1], m[2] = mag_uT[0], mag_uT[1], mag_uT[2]
        self._after_lane_step(result)
        return self.outputs

    def _bind_lane(self, gyr, acc) -> None:
        s, lane, nav = self.state, self._lane, self.navigator
        bound = (gyr, acc, s, s.quat, s.gyro_bias_rad_s, self.attitude, getattr(nav, "position_m", None),
                 getattr(nav, "velocity_body_m_s", None), getattr(nav, "acc_bias_m_s2", None), getattr(nav, "period_s", None))
        if not lane.is_bound_to(bound):
            lane.bind(bound, gyr, acc, s, nav, self.attitude)

    def _process_in_lane(self, gyr, acc) -> None:
        """``_process`` for a live sample in two C calls: ``_begin`` and the step, then (after the checks, here)
        ``_finish`` and ``_emit``'s rows; the same arrays, the same values."""
        self._bind_lane(gyr, acc)
        self.state.sample_index += 1
        self._after_lane_step(self._lane.step(self.stepper._single._current))

    def _after_lane_step(self, result: int) -> None:
        s, lane, nav = self.state, self._lane, self.navigator
        step = self.stepper._single
        if result == STEP_FAILED:
            use_model = self._step_failed(ModelError(f"model step: {step.error()}"))
        else:
            step._current ^= 1  # the run went through: the state moved on
            self.stages.add(MODEL_STEP, lane.lane.step_ns)
            use_model = self._step_checked(result == STEP_OK, lane.lane.checked_ns)
        if type(nav) is DpiNavigator:
            nav.samples_in_model += 1
        lane.finish(use_model, self.integration_period_s)
        self.stages.add(ATTITUDE_POSITION, lane.lane.attitude_ns)
        out = self.outputs.next_slot()  # its row is written; the rest of _emit
        out.sample_index = s.sample_index
        m = self._mag_uT
        out.mag_in_uT[0], out.mag_in_uT[1], out.mag_in_uT[2] = m[0], m[1], m[2]
        m[0] = m[1] = m[2] = NAN  # the lane takes no VQF 9D: the reading is the record's only
        out.position_known = nav.position_m is not None
        out.fallback = s.fallback
        out.catching_up = False

    def _take_mag_row(self, mag_rows: np.ndarray, k: int) -> None:
        m = mag_rows[k]
        self._mag_uT[0], self._mag_uT[1], self._mag_uT[2] = float(m[0]), float(m[1]), float(m[2])

    def _warm_single_step(self) -> None:
        try:
            self.stepper.warm_single()
        except Exception as exc:  # noqa: BLE001 — a warm-up that fails is counted; the next live step will tell
            self.health.fault("step_failed", detail=f"warm-up after chunked steps: {exc!r}")

    def _begin(self, gyr, acc) -> None:
        s = self.state
        if s.quat is None:
            s.quat = level_from_accelerometer(acc)
        s.model_in_rad_s[:] = gyr
        s.model_in_rad_s -= s.gyro_bias_rad_s
        s.last_gyr_rad_s[:] = gyr
        s.last_acc_m_s2[:] = acc
        s.sample_index += 1

    def _finish(self, frame_outputs, catching_up: bool) -> None:
        """``frame_outputs``: this sample's row of each model output, or None (fallback)."""
        s = self.state
        if self.coefficients.corrects_gyro and frame_outputs is not None:
            s.rate_rad_s[:] = frame_outputs[0]
        else:  # the fallback, and DPI-LSTM (pose, not a rate): attitude from the calibrated gyro
            s.rate_rad_s[:] = s.model_in_rad_s
        started = perf_counter_ns()
        self.navigator.on_model_outputs(frame_outputs, s.quat, s.model_in_rad_s, s.last_acc_m_s2)
        self.stages.add(ATTITUDE_POSITION, perf_counter_ns() - started)
        self._emit(catching_up)
        started = perf_counter_ns()
        self._advance_attitude_and_position(self.integration_period_s)
        self.stages.add(ATTITUDE_POSITION, perf_counter_ns() - started)

    def _emit(self, catching_up: bool) -> None:
        """This sample's output, before the state moves on to the next sample."""
        s, out = self.state, self.outputs.next_slot()
        out.sample_index = s.sample_index
        out.gyr_in_rad_s[:] = s.last_gyr_rad_s
        out.acc_in_m_s2[:] = s.last_acc_m_s2
        out.rate_rad_s[:] = s.rate_rad_s
        out.quat_wxyz[:] = s.quat
        m = self._mag_uT
        out.mag_in_uT[0], out.mag_in_uT[1], out.mag_in_uT[2] = m[0], m[1], m[2]
        if not self.nine_d:  # used once: by the record here, by VQF 9D at the attitude step otherwise
            m[0] = m[1] = m[2] = NAN
        position = self.navigator.position_m
        out.position_known = position is not None
        if out.position_known:
            out.position_m[:] = position
        out.fallback = s.fallback
        out.catching_up = catching_up

    def _step(self, gyr, acc):
        started_ns = perf_counter_ns()
        try:
            outputs = self.stepper.step(gyr, acc)
            self.stages.add(MODEL_STEP, perf_counter_ns() - started_ns)
        except Exception as exc:  # noqa: BLE001 — any failure of the step falls back, counted and logged
            self._step_failed(exc)
            return None
        finite = _all_finite(outputs)
        return outputs if self._step_checked(finite, perf_counter_ns() - started_ns) else None

    def _step_failed(self, exc: BaseException) -> bool:
        """A step that raised: this sample falls back (counted; False: its outputs are not used); repeated failures
        reset the state."""
        s = self.state
        s.consecutive_failures += 1
        s.fallback = True
        self.health.fault("step_failed", detail=repr(exc))
        self.health.event("fallback_steps")
        if s.consecutive_failures >= FAILURES_BEFORE_RESET:
            self.stepper.reset()
            self.health.fault("state_reset", detail="repeated step failures")
            s.consecutive_failures = 0
        return False

    def _step_checked(self, finite: bool, elapsed_ns: int) -> bool:
        """A step that ran: whether its outputs are used (finite, and within the deadline); else it falls back."""
        s = self.state
        s.consecutive_failures = 0
        if not finite:  # an input the model cannot take (or a poisoned state): never integrated
            s.fallback = True
            self.health.fault("output_non_finite")
            self.health.event("fallback_steps")
            self.stepper.reset()  # a non-finite value in the carried state would stay there
            self.health.fault("state_reset", detail="non-finite model output")
            return False
        if elapsed_ns > self._deadline_ns:
            s.fallback = True
            self.health.fault("deadline_miss")
            self.health.event("fallback_steps")
            return False
        s.fallback = False
        return True

    def _advance_attitude_and_position(self, dt_s: float) -> None:
        s = self.state
        q = self._quat_floats
        q[:] = s.quat  # the attitude at this sample stays in state.quat until it is recorded and sent
        if not s.attitude_started:  # the filter starts from the first attitude (levelled, or from the config)
            self.attitude.reset(q)
            s.attitude_started = True
        self.navigator.advance(q, dt_s)
        r, a = s.rate_rad_s, s.last_acc_m_s2
        if self.nine_d:
            self._advance_nine_d(q, r, a, dt_s)
        else:
            self.attitude.advance(q, float(r[0]), float(r[1]), float(r[2]), float(a[0]), float(a[1]), float(a[2]), dt_s)
        s.quat[:] = q

    def _advance_nine_d(self, q, r, a, dt_s: float) -> None:
        """VQF 9D with the live sample's magnetometer reading (used once), and what the health must say of it."""
        m = self._mag_uT
        self.attitude.advance(q, float(r[0]), float(r[1]), float(r[2]), float(a[0]), float(a[1]), float(a[2]), dt_s,
                              m[0], m[1], m[2])
        if m[0] == m[0]:  # a reading (not NaN)
            self._samples_since_mag = 0
            m[0] = m[1] = m[2] = NAN
        else:
            self._samples_since_mag += 1
            if self._samples_since_mag >= self._mag_stale_after:
                if self._samples_since_mag == self._mag_stale_after:
                    self.health.fault("mag_stale", detail=f"no magnetometer reading for {MAG_STALE_AFTER_S:g} s: "
                                      "heading unobserved (VQF 9D runs as 6D until one comes)")
                self.health.event("mag_stale_samples")
        disturbed = self.attitude.mag_disturbed
        if disturbed:
            self.health.event("mag_disturbed_samples")
            if not self._mag_was_disturbed:
                self.health.fault("mag_disturbed", detail="VQF holds the magnetometer disturbed: heading from the gyro")
        self._mag_was_disturbed = disturbed


def _no_mag_row(mag_rows, k: int) -> None:
    pass


def _all_finite(outputs) -> bool:
    """One sum per output (T = 1: a handful of numbers): NaN or ±inf anywhere makes the sum non-finite.
    Summed as Python floats: numpy's reduction costs ~3 µs a call for three numbers, this ~0.5 µs."""
    for o in outputs:
        if not math.isfinite(sum(o.ravel().tolist())):
            return False
    return True
