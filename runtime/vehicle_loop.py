"""``imuedge run``: the loop on the vehicle computer.

Per frame: read → decode (the link's decoder pairs halves and places the sample in sequence, and returns
the ``ImuSample`` or ``DvlMeasurement`` the frame completed) → the estimator (model step with carried state,
attitude and position) returns the sample's ``SampleOutputs`` → this loop hands each output to its sinks:
the link (live outputs only) and the run recorder (every output; it feeds the MCAP). A health frame goes out at ``health_rate_hz``
whatever happens, so a consumer sees "stale" when the source goes silent and never mistakes old
outputs for fresh ones. Each sample's latency is measured from the moment its last frame was read
to the moment its outputs were handed to the bus or port.

Containment: each stage of one frame — decode, estimate, send, record — runs inside its own
``try``; an exception there is counted as that stage's fault (``decode_error``, ``estimate_error``,
``send_error``, ``log_error``), logged with its traceback at the 1st, 10th, 100th … occurrence, and the
loop goes on with the next frame. A recording sink that fails is closed and dropped; navigation goes on.
"""

from __future__ import annotations

import gc
import logging
import math
import signal
import sys
import time
from time import perf_counter_ns
from typing import Any

from imuedge.core.attitude_filter import VQF_FILTERS
from imuedge.core.config import to_plain_data
from imuedge.core.errors import ConfigError, TransportError
from imuedge.core.model_directory import open_model_directory
from imuedge.core.proc_status import proc_status_mb
from imuedge.runtime.attitude_stage_support import source_magnetometer_problem
from imuedge.runtime.estimator import Estimator
from imuedge.runtime.health import Health
from imuedge.runtime.imu_decoders import ImuSample
from imuedge.runtime.latency_histogram import LatencyHistogram
from imuedge.runtime.links import open_link
from imuedge.runtime.model_stepper import step_maker
from imuedge.runtime.native import sample_loop
from imuedge.runtime.native.selection import choose_sample_path
from imuedge.runtime.realtime import FrameWaiter, apply_realtime_options
from imuedge.runtime.run_logs import set_aside_earlier_run
from imuedge.runtime.run_recorder import RunRecorder
from imuedge.runtime.runtime_config import RuntimeConfig
from imuedge.runtime.sample_output import SampleOutput
from imuedge.runtime.source_rate import SourceRate
from imuedge.runtime.stage_clock import DECODE, ENCODE_SEND, RECORD, StageClock
from imuedge.runtime.status_file import StatusFile
from imuedge.runtime.verify_model import check_step_files_at_start

log = logging.getLogger("imuedge.runtime")

# what _receive returns when the compiled loop stopped at the time it was given (a timer, the run's end, a signal):
# no frame to handle, and the port was not seen quiet
TIMER_DUE = object()
_AGAIN = object()  # the compiled loop handed back something the loop had nothing to do with: call it again


def attitude_filter_name(cfg) -> str:
    """The config's attitude stage in the manifest's ``pipeline.attitude_filter`` words."""
    return f"{cfg.filter}+bias_estimation" if cfg.filter in VQF_FILTERS and cfg.vqf_bias_estimation else cfg.filter


def _warn_if_not_the_shipped_pipeline(manifest, attitude_cfg) -> None:
    """A model directory chosen by cross-validation names the attitude stage its figure was measured with; another
    one runs (the user's choice), but not silently."""
    pipeline = manifest.pipeline
    if pipeline is not None and attitude_filter_name(attitude_cfg) != pipeline.attitude_filter:
        log.warning("the model ships pipeline %s, measured with estimator.attitude.filter %s; this config runs %s",
                    pipeline.name, pipeline.attitude_filter, attitude_filter_name(attitude_cfg))


class VehicleLoop:
    def __init__(self, cfg: RuntimeConfig):
        self.cfg = cfg
        self.directory = open_model_directory(cfg.model)
        sample_path = choose_sample_path(cfg)  # (library or None, which, why): the link's, the estimator's, the check's
        checked = check_step_files_at_start(self.directory, self.directory.manifest.resolve_precision(cfg.estimator.precision),
                                            step_maker(sample_path[0])[0])
        log.info("golden vectors: %s compute what PyTorch computed (%d frames)", ", ".join(r["file"] for r in checked),
                 checked[0]["frames"] if checked else 0)
        _warn_if_not_the_shipped_pipeline(self.directory.manifest, cfg.estimator.attitude)
        if cfg.estimator.attitude.filter == "vqf9d" and source_magnetometer_problem(cfg.source):
            raise ConfigError(f"estimator.attitude.filter vqf9d: {source_magnetometer_problem(cfg.source)}")
        self.period_s = 1.0 / self.directory.sample_rate_hz
        self.health = Health()
        self.earlier_run = set_aside_earlier_run(cfg.log)  # before any log is opened: never over an earlier run's
        # created now, so an unwritable path fails at start-up; dropped by this loop if it fails
        # the resolved config in the journal's header, so the recording (a recovered one too) says what ran
        run_meta = {"model": str(cfg.model), "config": to_plain_data(cfg)}
        self.recorder = (RunRecorder(cfg.log.recording, self.period_s, meta=run_meta, mcap_path=cfg.log.mcap)
                         if cfg.log.recording else None)
        self._mcap_error_counted = False
        self._failed_recorder: RunRecorder | None = None  # a recording dropped mid-run: its journal is what is left
        self._rows_unrecorded = 0  # outputs after the recording was dropped
        self.stages = StageClock()
        self.estimator = Estimator(self.directory, cfg.estimator, self.health, self.stages, native_library=sample_path[0])
        self.link = open_link(cfg, self.health, self.period_s, sample_path)
        self.source_rate = SourceRate(self.period_s, self.link.decoder.sequence.clock_modulo_s, cfg.source.rate_tolerance,
                                      cfg.source.rate_window_s, self.health)
        self._stop = False
        self._stale = False
        self._busy_poll_s = cfg.realtime.busy_poll_us * 1e-6
        self._waiter: FrameWaiter | None = None
        self._waiter_opens = 0
        self.realtime_applied: dict[str, str] = {}
        self.latency = LatencyHistogram()  # fixed memory, however long the run
        self.status = (StatusFile(cfg.log.status, cfg.log.status_every_s, self._status_snapshot,
                                  lambda exc: self.health.contained("log_error", exc)) if cfg.log.status else None)
        # the compiled loop takes the steady state where the link and the estimator's steps are compiled
        self._compiled = (sample_loop.CompiledLoop(sample_path[0], self)
                          if sample_path[0] is not None and self.estimator._lane is not None
                          and hasattr(self.link, "item_from_event") else None)
        self._return_at_s = math.inf  # when the compiled loop hands back for the loop's timers (run sets it)

    def stop(self, *_: Any) -> None:
        self._stop = True

    # --- the mode: set here and only here ----------------------------------------------------
    def _update_mode(self) -> None:
        est = self.estimator
        self.health.mode = ("stale" if self._stale else "calibrating" if not est.calibrated
                            else "fallback" if est.fallback else "uncalibrated" if est.state.rest_rejected else "running")

    # --- one iteration ----------------------------------------------------------------------
    def _on_sample(self, sample: ImuSample, arrival_s: float) -> None:
        est = self.estimator
        if self.source_rate.add(sample.clock_s, sample.arrival_s, sample.periods_since_last):
            if self._source_rate_refused():
                return
        try:
            outputs = est.on_sample(sample)
        except Exception as exc:  # noqa: BLE001 — contained: this sample is lost, counted, the next one goes on
            self.health.contained("estimate_error", exc)
            self._update_mode()
            self._record_all(est.outputs)  # what it completed before the failure is recorded, not sent
            return
        self._update_mode()
        self._send_and_record(sample, outputs, arrival_s)

    def _send_and_record(self, sample: ImuSample, outputs, arrival_s: float) -> None:
        for output in outputs:
            latency_s = None
            if not output.catching_up:
                latency_s = self._send(sample, output, arrival_s)
            self._record(output, latency_s)

    def _finish_compiled_sample(self, result: int) -> None:
        """A sample the compiled loop stepped and handed back (its step failed, was not finite or was late): the
        estimator finishes it as any lane sample, then it is sent and recorded as any other."""
        c = self._compiled.s
        sample = self.link.decoder.sample
        sample.counter, sample.clock_s, sample.arrival_s, sample.periods_since_last = c.counter, c.clock_s, c.sequence_arrival_s, 1
        try:
            outputs = self.estimator.finish_compiled_step(result, c.mag_uT)
        except Exception as exc:  # noqa: BLE001 — contained as in _on_sample
            self.health.contained("estimate_error", exc)
            self._update_mode()
            self._record_all(self.estimator.outputs)
            return
        self._update_mode()
        self._send_and_record(sample, outputs, c.arrival_s)

    def _source_rate_refused(self) -> bool:
        """The start-up measurement is done: a source off the model's rate stops the run (its outputs would be
        the model's answer to samples it was never trained on, integrated with the wrong dt); within the
        tolerance its period is what the sequence and the estimator use from now on."""
        rate = self.source_rate
        if rate.refused:
            self.health.fault("source_rate", detail=rate.refused)
            log.error("source refused: %s", rate.refused)
            self._stop = True
            return True
        self.link.decoder.sequence.set_period(rate.period_s)
        self.estimator.set_source_period(rate.period_s)
        log.info("source rate %.4f Hz by its %s (model %.4f Hz): its period %.9g s is integrated",
                 1 / rate.period_s, rate.by, 1 / self.period_s, rate.period_s)
        return False

    def _send(self, sample: ImuSample, output: SampleOutput, arrival_s: float) -> float | None:
        """A live output to the link (contained: an encoder or port failure loses this output only); its
        latency from the frame's arrival, or None when it did not go out."""
        if self.cfg.outputs.send:
            started = perf_counter_ns()
            try:
                self.link.send_output(sample.counter, output.sample_index * self.period_s, output)
            except Exception as exc:  # noqa: BLE001 — counted as send_error, logged; the loop goes on
                self.health.contained("send_error", exc)
                return None
            self.stages.add(ENCODE_SEND, perf_counter_ns() - started)
        if self._waiter is not None:
            self._waiter.next_due_s = arrival_s + self.period_s
        latency_s = time.perf_counter() - arrival_s
        self.health.last_latency_us = latency_s * 1e6
        self.health.event("outputs_sent")
        self.latency.add(latency_s)
        return latency_s

    def _record(self, output: SampleOutput, latency_s: float | None) -> None:
        if self.recorder is None:
            self._rows_unrecorded += 1  # counted: the summary says what the recording lacks
            return
        started = perf_counter_ns()
        try:
            self.recorder.add(output, latency_s)
        except Exception as exc:  # noqa: BLE001 — contained: the recording is dropped, navigation goes on
            self._rows_unrecorded += 1
            self._drop_recorder(exc)
        self.stages.add(RECORD, perf_counter_ns() - started)

    def _record_all(self, outputs) -> None:
        for output in outputs:
            self._record(output, None)

    def _drop_recorder(self, exc: BaseException) -> None:
        """A recording that failed is closed and dropped (counted as log_error); outputs keep going out. What it
        had written stays in its journal (``imuedge recover``)."""
        self.health.contained("log_error", exc)
        recorder, self.recorder = self.recorder, None
        self._failed_recorder = recorder
        try:
            recorder.close_journal()
        except Exception:  # noqa: BLE001, S110 — the failure is already counted; the journal keeps what reached it
            pass

    def _health_to_mcap(self) -> None:
        if self.recorder is not None and not self._mcap_failed():
            self.recorder.note_health(self.health.mode, self.health.counts)

    def _mcap_failed(self) -> bool:
        """The MCAP stopped (disk full, …): counted once as log_error; the journal and the loop go on."""
        error = self.recorder.mcap_error if self.recorder is not None else None
        if error is not None and not self._mcap_error_counted:
            self._mcap_error_counted = True
            self.health.contained("log_error", error)
        return error is not None

    # --- the loop ---------------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        cfg = self.cfg
        # Everything allocated so far (modules, model, buffers) lives for the whole run: move it out of the
        # collector's sight, so a collection during a step scans only what the loop itself allocates.
        self.realtime_applied = apply_realtime_options(cfg.realtime)
        if self.recorder is not None:
            self.recorder.keep_mcap_off_loop_cores()
        self.link.keep_logs_off_loop_cores()
        gc.collect()
        gc.freeze()
        self._loop_started = (time.monotonic(), time.process_time())
        if self.status is not None:
            self.status.start()
        started = time.monotonic()
        last_frame = started
        next_health = started
        timeout_s = min(cfg.stale_after_s / 2, 1.0 / cfg.outputs.health_rate_hz)
        stop = cfg.stop
        while not self._stop:
            self._return_at_s = next_health if stop.duration_s is None else min(next_health, started + stop.duration_s)
            item = self._receive(timeout_s)
            now = time.monotonic()
            if self._compiled is not None and self._compiled.last_frame_s > last_frame:
                last_frame = self._compiled.last_frame_s  # the frames it took
            if item is TIMER_DUE:
                pass
            elif item is not None:
                arrival_s = time.perf_counter()
                last_frame = now
                if self._stale:
                    self._stale = False
                    self._update_mode()
                    log.info("source back after silence")
                self._handle(item, arrival_s)
            else:
                self.link.note_quiet()
            if item is None and not self._stale and now - last_frame > cfg.stale_after_s:
                self._stale = True
                self._update_mode()
                self.health.fault("stale", detail=f"no frame for {cfg.stale_after_s} s")
            if now >= next_health:
                self._contained("send_error", self.link.send_health, self.health)
                self._health_to_mcap()
                next_health = now + 1.0 / cfg.outputs.health_rate_hz
            if self._should_stop(now, started, last_frame):
                break
        return self.finish()

    def _receive(self, timeout_s: float):
        """The next item; with ``realtime.busy_poll_us`` the wait for it is the busy-poll waiter's. Where the compiled
        loop is ready it takes every usual sample first and returns what it hands back."""
        link = self.link
        if self._busy_poll_s and link.connected and link.opens != self._waiter_opens:
            self._bind_waiter()
        compiled = self._compiled
        while compiled is not None and compiled.ready():
            item = self._through_compiled_loop(compiled, timeout_s)
            if item is not _AGAIN:
                return item
        if self._busy_poll_s and link.connected:
            if self._waiter is not None and not link.has_buffered() and not self._waiter.wait(timeout_s):
                return None
        return link.recv(timeout_s)

    def _through_compiled_loop(self, compiled, timeout_s: float):
        limit = self.cfg.stop.max_samples
        code = compiled.run(timeout_s, self._return_at_s, -1 if limit is None else max(0, limit - self.health.counts["samples_ok"]))
        self.link.hand_over_log()  # the CAN log's records the loop wrote go to its writer
        if code == sample_loop.EVENT:
            try:
                item = self.link.item_from_event(compiled.s.event)
            except TransportError as exc:
                self.link._failed(f"read: {exc}")
                return None
            return _AGAIN if item is None else item
        if code == sample_loop.STEP:
            self._finish_compiled_sample(compiled.s.step_result)
            return _AGAIN
        if code == sample_loop.TIMEOUT:
            return None
        if code == sample_loop.READ_ERROR:
            self.link._failed(compiled.read_error())
            return None
        return TIMER_DUE

    def _bind_waiter(self) -> None:
        if self._waiter is not None:
            self._waiter.close()
        fd = self.link.fileno()
        self._waiter = FrameWaiter(fd, self._busy_poll_s) if fd is not None else None
        self._waiter_opens = self.link.opens
        if fd is None:
            log.warning("realtime.busy_poll_us not applied: this link has no file descriptor to poll; waiting as usual")
            self.realtime_applied["busy_poll_us"] = "not applied: the link has no file descriptor to poll"

    def _handle(self, item, arrival_s: float) -> None:
        if item is TIMER_DUE:
            return
        started = perf_counter_ns()
        try:
            result = self.link.decode(item, arrival_s)
        except Exception as exc:  # noqa: BLE001 — contained: one frame the decoder cannot take is counted and skipped
            self.health.contained("decode_error", exc)
            return
        self.stages.add(DECODE, perf_counter_ns() - started)
        if result is None:
            return
        if type(result) is ImuSample:
            self._on_sample(result, arrival_s)
            return
        try:
            self.estimator.on_dvl(result)
        except Exception as exc:  # noqa: BLE001 — contained like a sample
            self.health.contained("estimate_error", exc)

    def _contained(self, kind: str, action, *args) -> None:
        """``action(*args)`` outside the per-frame path (health, close, the recording at exit), contained."""
        try:
            action(*args)
        except Exception as exc:  # noqa: BLE001 — counted and logged; the run still ends with its summary
            self.health.contained(kind, exc)

    def _should_stop(self, now: float, started: float, last_frame: float) -> bool:
        stop = self.cfg.stop
        return ((stop.max_samples is not None and self.health.counts["samples_ok"] >= stop.max_samples)
                or (stop.duration_s is not None and now - started >= stop.duration_s)
                or (stop.idle_exit_s is not None and now - last_frame >= stop.idle_exit_s))

    def _resource_use(self) -> dict[str, Any]:
        started = getattr(self, "_loop_started", None)
        out: dict[str, Any] = {"peak_rss_mb": proc_status_mb("VmHWM")}
        if started:
            wall_s, cpu_s = time.monotonic() - started[0], time.process_time() - started[1]
            out.update({"loop_wall_s": wall_s, "loop_cpu_s": cpu_s, "loop_cpu_percent_of_one_core": 100.0 * cpu_s / wall_s})
        return out

    def finish(self) -> dict[str, Any]:
        self._contained("send_error", self.link.send_health, self.health)
        self._contained("send_error", self.link.close)
        recorder = self.recorder
        if recorder is not None:
            self._contained("log_error", recorder.finish, {"model": str(self.cfg.model), "health": self.health.summary(),
                                                           "source_rate": self.source_rate.summary()})
            self._mcap_failed()  # a failure found only at the end (the last chunk, the summary)
        latency = self.latency.summary()
        summary = {"health": self.health.summary(), **self._recording_summary(),
                   "torch_loaded": "torch" in sys.modules, **self._resource_use(),
                   "rest_bias_rad_s": self.estimator.state.gyro_bias_rad_s.tolist(),
                   "rest_applied": self.estimator.state.rest_applied, "realtime": self.realtime_applied,
                   "sample_path": self.link.sample_path, "model_step": self.estimator.stepper.step_api,
                   "compiled_loop": self._compiled.summary() if self._compiled is not None else None,
                   "source_rate": self.source_rate.summary()}
        if latency is not None:
            summary["latency_us"] = latency
        summary.update(self.link.log_summary)
        if "can_log_writer_cpu_s" in summary and summary.get("loop_wall_s"):  # beside the loop's own clock, as the MCAP's
            summary["can_log_writer_cpu_percent_of_one_core"] = 100.0 * summary["can_log_writer_cpu_s"] / summary["loop_wall_s"]
        if recorder is not None:  # the MCAP writer process's CPU is not in the loop's own clock: the run's cost is the sum
            summary.update(recorder.mcap_summary())
            if "mcap_writer_cpu_s" in summary and summary.get("loop_wall_s"):
                summary["mcap_writer_cpu_percent_of_one_core"] = 100.0 * summary["mcap_writer_cpu_s"] / summary["loop_wall_s"]
        stages = self.stages.summary(self.health.counts["samples_ok"], summary.get("loop_cpu_s"))
        if stages is not None:
            summary["cpu_us_per_sample"] = stages
        if self.status is not None:
            self.status.stop(summary)
        return summary

    def _recording_summary(self) -> dict[str, Any]:
        """Rows recorded and rows lost, honest after a disk fault: a recording dropped mid-run has its rows in the
        journal (``imuedge recover`` rebuilds the recording and the MCAP from it), the rest were never written."""
        out: dict[str, Any] = {}
        if self.earlier_run is not None and self.earlier_run.unrecovered_journal is not None:
            out["earlier_run_unrecovered_journal"] = str(self.earlier_run.unrecovered_journal)
        recorder, failed = self.recorder, self._failed_recorder
        if recorder is None and failed is None:
            return {**out, "samples_recorded": 0, "recording_dropped_rows": 0}
        if recorder is not None and self._recorder_finished_ok(recorder):
            # rows the recorder left out when the disk fell behind by every buffer are not in the file: said here
            if recorder.dropped_rows:
                log.warning("log.recording: %d rows left out (the disk fell behind by every buffer)", recorder.dropped_rows)
            return {**out, "samples_recorded": recorder.n - recorder.dropped_rows, "recording_dropped_rows": recorder.dropped_rows}
        failed = failed or recorder
        journal = failed.journal_path
        lost = failed.n - failed.rows_in_journal + self._rows_unrecorded
        recover = f"imuedge recover {journal}" + (f"  and  imuedge recover {journal} --out {self.cfg.log.mcap}"
                                                  if self.cfg.log.mcap else "")
        log.error("log.recording failed (%s): %d rows are in %s, %d were never written; rebuild the recording with: %s",
                  failed.error, failed.rows_in_journal, journal, lost, recover)
        return {**out, "samples_recorded": failed.rows_in_journal, "recording_dropped_rows": lost,
                "recording_failed": {"error": str(failed.error), "journal": str(journal), "rows_in_journal": failed.rows_in_journal,
                                     "recover": recover}}

    @staticmethod
    def _recorder_finished_ok(recorder: RunRecorder) -> bool:
        return recorder.error is None and recorder.finished

    def _status_snapshot(self) -> dict[str, Any]:
        """What the status thread writes each period (read under the GIL; counters are plain ints)."""
        recorder = self.recorder
        return {"health": self.health.summary(), "samples_recorded": recorder.n if recorder else 0,
                "latency_us": self.latency.summary(), **self._resource_use()}


def run_failures(summary: dict[str, Any]) -> list[str]:
    """Why a run is not a pass (its exit status is then non-zero): its recording failed or lost rows, or its
    source was refused. Faults of the input are counted, not failures of the run."""
    failures = []
    failed = summary.get("recording_failed")
    if failed:
        failures.append(f"the recording failed ({failed['error']}); {failed['rows_in_journal']} rows are in "
                        f"{failed['journal']}: {failed['recover']}")
    elif summary.get("recording_dropped_rows"):
        failures.append(f"the recording left out {summary['recording_dropped_rows']} rows (the disk fell behind)")
    source = summary.get("source_rate") or {}
    if source.get("refused"):
        failures.append(source["refused"])
    return failures


def run_vehicle_loop(cfg: RuntimeConfig) -> dict[str, Any]:
    loop = VehicleLoop(cfg)
    previous = signal.getsignal(signal.SIGTERM)
    try:
        signal.signal(signal.SIGTERM, loop.stop)
    except ValueError:  # not the main thread (tests run the loop in a thread)
        previous = None
    try:
        return loop.run()
    except KeyboardInterrupt:
        return loop.finish()
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
