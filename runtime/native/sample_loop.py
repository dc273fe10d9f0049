"""The compiled sample loop (``sample_loop.c``): the run's steady state without entering Python per sample.

While every sample is the usual one — the next in the sequence, no fault, the model step in time, the mode
``running`` (or ``uncalibrated``) — ``ie_loop_run`` reads the port and takes each sample to its wire bytes and journal row on the Python
objects' own state: this module copies that state into the C struct before the call and back after it (a few dozen
fields, at the health rate and at each hand-back, not per sample). Whatever is not the usual sample comes back to
``runtime/vehicle_loop.py`` before anything changed for it, and takes the Python path as before; a model step that
failed, was not finite or was late comes back after the step, and Python finishes that sample. Python also keeps
the timers (health, status, stop) and everything that logs. ``VehicleLoop`` with ``sample_path: python`` is the
reference: the identical-bytes tests require the same wire bytes, health counts and recordings from both."""

from __future__ import annotations

import ctypes
import math
import os

from imuedge.runtime import latency_histogram, run_recorder
from imuedge.runtime.links.base import SEND_TIMEOUT_S
from imuedge.runtime.navigators import DpiNavigator
from imuedge.runtime.stage_clock import STAGES

TIMEOUT, DUE, EVENT, STEP, READ_ERROR, INTERRUPTED = range(6)
SLCAN, MAVLINK = 0, 1
# why the C loop handed an event back (sample_loop.c's HB_ enum, in its order): the event is not our IMU's sample or
# lacks a field, a value is not finite, a value at the sensor's range, the sample is not the next one by the clock
# (lost, duplicated, late, a jump), the frame counter disagrees, the source rate's drift window ends, a DPI-LSTM
# window ends, the journal chunk is full, the frame is no sample (DVL, a heartbeat, a line python-can parses)
HAND_BACK_REASONS = ("not_ours", "non_finite", "saturated", "sequence", "counter", "drift_window", "dpi_window",
                     "chunk_full", "not_a_sample")
FAULT_COUNTS = ("tx_overflow", "position_clipped", "send_error")  # the faults the C loop counts (the rest it hands back)
_DETAIL = {"tx_overflow": "the port took no more within the send timeout (compiled loop)",
           "position_clipped": "a position beyond the frame's range was sent at the limit (compiled loop)",
           "send_error": "an output the encoder could not pack was not sent (compiled loop)"}

_p, _i32, _i64, _f64 = ctypes.c_void_p, ctypes.c_int32, ctypes.c_int64, ctypes.c_double


class Arrivals(ctypes.Structure):
    """``ie_arrivals``: ``ArrivalSchedule``'s state."""

    _fields_ = [("origin_s", _f64), ("k", _i64), ("window_start_s", _f64), ("window_lowest_s", _f64), ("window_s", _f64),
                ("unconfirmed_lateness_s", _f64)]

    def take_from(self, schedule) -> None:
        self.origin_s = math.nan if schedule._origin_s is None else schedule._origin_s
        self.k, self.window_start_s, self.window_lowest_s = schedule._k, schedule._window_start_s, schedule._window_lowest_s
        self.window_s, self.unconfirmed_lateness_s = schedule.window_s, schedule._unconfirmed_lateness_s

    def give_to(self, schedule) -> None:
        schedule._origin_s, schedule._k = self.origin_s, self.k
        schedule._window_start_s, schedule._window_lowest_s = self.window_start_s, self.window_lowest_s
        schedule._unconfirmed_lateness_s = self.unconfirmed_lateness_s


class LoopStruct(ctypes.Structure):
    """``ie_loop``, field for field."""

    _fields_ = [
        # set once
        ("transport", _i32), ("fd", _i32), ("path", _p), ("can_event", _p), ("mav_event", _p), ("out_bytes", _p),
        ("lane", _p), ("sample_gyr", _p), ("sample_acc", _p), ("imu_id", _i32), ("gyro_range_rad_s", _f64),
        ("accel_range_m_s2", _f64), ("clock_modulo_s", _f64), ("counter_modulo", _i32), ("arrival_sequenced", _i32),
        ("position_low_m", _f64),
        ("position_high_m", _f64), ("model_period_s", _f64), ("send_timeout_s", _f64), ("dpi_window_frames", _i32),
        ("col_sample_index", _i32), ("col_values", _i32), ("col_position", _i32), ("col_latency", _i32),
        ("col_sent", _i32), ("col_catch_up", _i32), ("col_fallback", _i32), ("col_mag", _i32), ("latency_top_us", _i32),
        # copied in and back
        ("period_s", _f64), ("last_clock_s", _f64), ("last_arrival_s", _f64), ("last_counter", _i32),
        ("last_counter_received", _i32), ("quiet_since_last", _i32), ("send", _i32), ("rate_last_raw_s", _f64),
        ("rate_unwrapped_s", _f64), ("rate_drift_start_s", _f64), ("rate_drift_periods", _i64), ("rate_modulo_s", _f64),
        ("sample_index", _i64), ("dpi_samples_in_model", _i64), ("deadline_ns", _i64), ("binding", _i32),
        ("position_known", _i32), ("mav_seq", _i32), ("recording", _i32), ("integration_period_s", _f64),
        ("record_buffer", _p), ("record_rows", _i32), ("record_row", _i32), ("record_width", _i32),
        ("latency_counts", _p), ("latency_n", _i64), ("latency_max_s", _f64), ("last_latency_us", _f64),
        ("read_timeout_s", _f64), ("return_at_s", _f64), ("busy_poll_s", _f64), ("next_due_s", _f64),
        ("samples_left", _i64), ("pending_mag_counter", _i32), ("pending_mag_uT", _f64 * 3), ("arrivals", Arrivals),
        ("arrivals_next", Arrivals),
        # what one call did
        ("samples", _i64), ("frames_in", _i64), ("samples_ok", _i64), ("outputs_sent", _i64), ("mag_frames", _i64),
        ("position_clipped", _i64), ("tx_overflow", _i64), ("send_error", _i64), ("recorded", _i64),
        ("unrecorded", _i64), ("last_fault", _i32), ("event", _i32), ("error", _i32), ("step_result", _i32),
        ("stage_ns", _i64 * len(STAGES)), ("handed_back", _i64 * len(HAND_BACK_REASONS)), ("last_frame_s", _f64),
        ("counter", _i32), ("clock_s", _f64), ("arrival_s", _f64), ("sequence_arrival_s", _f64), ("mag_uT", _f64 * 3),
    ]


def _column(name: str) -> int:
    return run_recorder._COLUMN[name].start


class CompiledLoop:
    """The C loop for one ``VehicleLoop`` over a compiled link (slcan or MAVLink)."""

    def __init__(self, lib: ctypes.CDLL, loop):
        from imuedge.runtime.links.native_mavlink_link import NativeMavlinkLink

        self.loop, self.link, self.estimator = loop, loop.link, loop.estimator
        self._run_call = lib.ie_loop_run
        if lib.ie_loop_size() != ctypes.sizeof(LoopStruct):
            raise RuntimeError(f"ie_loop is {lib.ie_loop_size()} bytes in the library, {ctypes.sizeof(LoopStruct)} here")
        self.s = s = LoopStruct()
        self._handle = ctypes.addressof(s)
        link, decoder = self.link, self.link.decoder
        self.mavlink = isinstance(link, NativeMavlinkLink)
        path = link.path
        s.transport, s.path = (MAVLINK if self.mavlink else SLCAN), path.handle
        s.out_bytes = path.handle + (lib.ie_mav_out_offset() if self.mavlink else lib.ie_out_offset())
        if self.mavlink:
            s.mav_event = ctypes.addressof(path.event)
            s.imu_id, s.gyro_range_rad_s, s.accel_range_m_s2 = decoder.imu_id, decoder._gyro_range, decoder._accel_range
        else:
            s.can_event = ctypes.addressof(path.event)
            codec = link.codec
            s.counter_modulo, s.clock_modulo_s = codec.counter_modulo, decoder.sequence.clock_modulo_s or 0.0
            s.arrival_sequenced = decoder.protocol == "j1939"  # no counter, no clock: placed by arrival
            s.position_low_m, s.position_high_m = codec.position_range_m
        s.sample_gyr, s.sample_acc = decoder.sample.gyr_rad_s.ctypes.data, decoder.sample.acc_m_s2.ctypes.data
        s.lane = self.estimator._lane._handle
        s.model_period_s, s.send_timeout_s = loop.period_s, SEND_TIMEOUT_S
        nav = self.estimator.navigator
        s.dpi_window_frames = nav.window_frames if type(nav) is DpiNavigator else 0
        s.col_sample_index, s.col_values, s.col_position = _column("sample_index"), _column("gyr_in_rad_s"), _column("position_out_m")
        s.col_latency, s.col_sent, s.col_catch_up = _column("latency_s"), _column("sent"), _column("filled_or_catch_up")
        s.col_fallback, s.col_mag, s.record_width = _column("fallback"), _column("mag_in_uT"), run_recorder.ROW_WIDTH
        s.latency_top_us = latency_histogram.TOP_US
        s.latency_counts = loop.latency.counts.ctypes.data
        self.samples = 0  # samples the C loop took to their journal row, over the run
        self.handed_back = {"events": 0, "steps": 0}  # what it handed back: an event before it changed anything, a step after
        self.events_handed_back_by_reason = dict.fromkeys(HAND_BACK_REASONS, 0)
        self.last_frame_s = -math.inf  # the monotonic time of its last frame

    # --- whether the next sample may go to C --------------------------------------------------------------
    def ready(self) -> bool:
        loop, link = self.loop, self.link
        # uncalibrated (the start-up rest was not still) runs every sample as running does; only the health says so
        if loop._stale or loop.health.mode not in ("running", "uncalibrated") or not link.connected or link.has_queued():
            return False
        rate = loop.source_rate
        if rate.period_s is None or rate.refused or rate.by != ("arrival time" if self.s.arrival_sequenced else "sensor clock"):
            return False
        sequence = link.decoder.sequence
        if self.s.arrival_sequenced:
            if sequence.arrivals._origin_s is None:
                return False
        elif sequence.last_arrival_s is None or sequence.last_clock_s is None:
            return False
        elif self.mavlink:
            if sequence._suspect_clock_s is not None:
                return False
        elif sequence.last_counter is None:
            return False
        recorder = loop.recorder
        if recorder is not None and recorder.error is not None:
            return False
        sample = link.decoder.sample
        return self.estimator.compiled_loop_ready(sample.gyr_rad_s, sample.acc_m_s2)

    # --- one call ------------------------------------------------------------------------------------------
    def run(self, timeout_s: float, return_at_s: float, samples_left: int) -> int:
        """Copy the state in, run until C hands back, copy it back: the LOOP_ code (``s.event``: the event)."""
        self._copy_in(timeout_s, return_at_s, samples_left)
        code = self._run_call(self._handle)
        self._copy_out()
        if code == EVENT:
            self.handed_back["events"] += 1
            by_reason = self.events_handed_back_by_reason
            for reason, n in zip(HAND_BACK_REASONS, self.s.handed_back):
                if n:
                    by_reason[reason] += n
        elif code == STEP:
            self.handed_back["steps"] += 1
        return code

    def summary(self) -> dict:
        return {"samples": self.samples, "events_handed_back": self.handed_back["events"],
                "events_handed_back_by_reason": {k: v for k, v in self.events_handed_back_by_reason.items() if v},
                "steps_handed_back": self.handed_back["steps"]}

    def _copy_in(self, timeout_s: float, return_at_s: float, samples_left: int) -> None:
        s, loop, link, est = self.s, self.loop, self.link, self.estimator
        sequence, rate, state = link.decoder.sequence, loop.source_rate, est.state
        s.fd = link._fd if self.mavlink else link.bus._fd
        if s.arrival_sequenced:
            s.period_s = sequence.period_s
            s.arrivals.take_from(sequence.arrivals)
        else:
            s.period_s, s.last_clock_s, s.last_arrival_s = sequence.period_s, sequence.last_clock_s, sequence.last_arrival_s
        if not self.mavlink:
            decoder = link.decoder
            s.pending_mag_counter = decoder._pending_mag_counter
            m = decoder._pending_mag_uT
            s.pending_mag_uT[0], s.pending_mag_uT[1], s.pending_mag_uT[2] = m[0], m[1], m[2]
            if not s.arrival_sequenced:
                s.last_counter = sequence.last_counter
                received = sequence._last_counter_received
                s.last_counter_received = received if received is not None else sequence.last_counter
        s.quiet_since_last, s.send = sequence.quiet_since_last, loop.cfg.outputs.send
        s.rate_last_raw_s, s.rate_unwrapped_s = rate._last_raw_s, rate._unwrapped_s
        s.rate_drift_start_s, s.rate_drift_periods = rate._drift_start_s, rate._drift_periods
        s.rate_modulo_s = (rate.clock_modulo_s or 0.0) if rate.by == "sensor clock" else 0.0  # SourceRate._unwrap's rule
        s.sample_index, s.binding, s.deadline_ns = state.sample_index, est.stepper._single._current, est._deadline_ns
        nav = est.navigator
        if s.dpi_window_frames:
            s.dpi_samples_in_model = nav.samples_in_model
        s.position_known = nav.position_m is not None
        s.integration_period_s = est.integration_period_s
        if self.mavlink:
            s.mav_seq = link.mav.seq
        recorder = loop.recorder
        s.recording = recorder is not None
        if recorder is not None:
            s.record_buffer = recorder._buffers[recorder._current].ctypes.data
            s.record_rows, s.record_row = recorder.chunk_rows, recorder._row
        latency = loop.latency
        s.latency_n, s.latency_max_s, s.last_latency_us = latency.n, latency.max_s, loop.health.last_latency_us
        s.read_timeout_s, s.return_at_s, s.samples_left = timeout_s, return_at_s, samples_left
        waiter = loop._waiter
        s.busy_poll_s = loop._busy_poll_s if waiter is not None else 0.0
        s.next_due_s = waiter.next_due_s if waiter is not None and waiter.next_due_s is not None else math.nan

    def _copy_out(self) -> None:
        s, loop, link, est = self.s, self.loop, self.link, self.estimator
        health = loop.health
        if not self.mavlink:
            decoder = link.decoder
            decoder._pending_mag_counter = s.pending_mag_counter
            decoder._pending_mag_uT[:] = s.pending_mag_uT
        if s.mag_frames:
            health.counts["mag_frames"] += s.mag_frames
        if s.samples_ok:
            self._sequence_out(link.decoder.sequence)
            rate = loop.source_rate
            rate._last_raw_s, rate._unwrapped_s, rate._drift_periods = s.rate_last_raw_s, s.rate_unwrapped_s, s.rate_drift_periods
            est.state.sample_index = s.sample_index
            est.stepper._single._current = s.binding
            if s.dpi_window_frames:
                est.navigator.samples_in_model = s.dpi_samples_in_model
            counts = health.counts
            counts["samples_ok"] += s.samples_ok
            counts["frames_in"] += s.frames_in
        if s.outputs_sent:
            health.counts["outputs_sent"] += s.outputs_sent
            health.last_latency_us = s.last_latency_us
            latency = loop.latency
            latency.n, latency.max_s = s.latency_n, s.latency_max_s
        if self.mavlink:
            link.mav.seq = s.mav_seq
        else:
            link._count_frames_in()
        if s.recorded:
            recorder = loop.recorder
            recorder._row = s.record_row
            recorder.n += s.recorded
        loop._rows_unrecorded += s.unrecorded
        for kind in FAULT_COUNTS:
            amount = getattr(s, kind)
            if amount:
                health.fault(kind, amount, detail=_DETAIL[kind])
        if s.last_fault:
            health.last_fault = s.last_fault
        stages = loop.stages.ns
        for i, ns in enumerate(s.stage_ns):
            stages[i] += ns
        waiter = loop._waiter
        if waiter is not None:
            waiter.next_due_s = None if math.isnan(s.next_due_s) else s.next_due_s
        if not math.isnan(s.last_frame_s):
            self.last_frame_s = s.last_frame_s
        self.samples += s.samples

    def _sequence_out(self, sequence) -> None:
        """The sequence's state after the samples the call took (only what SampleSequence.place moves for them)."""
        s = self.s
        if s.arrival_sequenced:
            s.arrivals.give_to(sequence.arrivals)
            return
        sequence.last_clock_s, sequence.last_arrival_s, sequence.quiet_since_last = s.last_clock_s, s.last_arrival_s, False
        if self.mavlink:
            sequence._clock_reference, sequence._suspect_run = s.last_clock_s, 0
        else:
            sequence.last_counter = sequence._counter_reference = sequence._last_counter_received = s.last_counter

    def read_error(self) -> str:
        error = self.s.error
        return f"read: {os.strerror(error)}" if error else "read: device reports readiness to read but returned no data (disconnected?)"
