"""``imuedge run``: the loop on the vehicle computer.

Per frame: read → decode → pair halves / place in sequence → model step with carried state →
attitude and position → send the output frames → log. A health frame goes out at ``health_rate_hz``
whatever happens, so a consumer sees "stale" when the source goes silent and never mistakes old
outputs for fresh ones. Each sample's latency is measured from the moment its last frame was read
to the moment its outputs were handed to the bus or port.
"""

from __future__ import annotations

import gc
import logging
import signal
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from imuedge.runtime.estimator import Estimator
from imuedge.runtime.health import Health
from imuedge.runtime.imu_decoders import DVL_MEASUREMENT, SAMPLE, CanImuDecoder, MavlinkImuDecoder
from imuedge.runtime.model_directory import open_model_directory
from imuedge.runtime.protocol.can_frames import CanCodec
from imuedge.runtime.protocol.mavlink_frames import send_outputs
from imuedge.runtime.run_recorder import RunRecorder
from imuedge.runtime.runtime_config import RuntimeConfig
from imuedge.runtime.transports import CanTransport, MavlinkTransport

log = logging.getLogger("imuedge.runtime")
MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, MAV_STATE_ACTIVE, MAV_STATE_CRITICAL = 18, 8, 4, 5


class VehicleLoop:
    def __init__(self, cfg: RuntimeConfig):
        self.cfg = cfg
        self.directory = open_model_directory(cfg.model)
        self.period_s = 1.0 / self.directory.sample_rate_hz
        self.health = Health()
        self.estimator = Estimator(self.directory, cfg.estimator, self.health)
        self.recorder = RunRecorder(self.period_s) if cfg.log.recording else None
        if self.recorder is not None:
            self.estimator.record = lambda est, catching_up: self.recorder.add(est, est._last_gyr, est._last_acc, catching_up)
        self.is_can = cfg.source.transport == "can"
        if self.is_can:
            self.codec = CanCodec()
            c = cfg.source.can
            self.transport = CanTransport(c, self.health, cfg.reconnect_min_s, cfg.reconnect_max_s)
            self.decoder = CanImuDecoder(self.codec, self.period_s, self.health, c.protocol, c.j1939_gyro_axes,
                                         c.j1939_gyro_signs, c.j1939_accel_axes, c.j1939_accel_signs)
        else:
            self.transport = MavlinkTransport(cfg.source.mavlink, self.health, cfg.reconnect_min_s, cfg.reconnect_max_s)
            self.decoder = MavlinkImuDecoder(self.period_s, self.health)
        self.can_logger = None
        if cfg.log.can_log and self.is_can:
            import can

            Path(cfg.log.can_log).parent.mkdir(parents=True, exist_ok=True)
            self.can_logger = can.Logger(cfg.log.can_log)
        self._stop = False
        self._last_heartbeat = -1e9
        self._latency_s = np.empty(1 << 16)
        self.n_latency = 0

    def stop(self, *_: Any) -> None:
        self._stop = True

    # --- one iteration ----------------------------------------------------------------------
    def _on_sample(self, arrival_s: float) -> None:
        s = self.decoder.sample
        est = self.estimator
        if not est.on_sample(s.gyr_rad_s, s.acc_m_s2, s.steps):
            return
        self.health.mode = "fallback" if est.fallback else "running"
        if self.cfg.outputs.send:
            self._send_outputs(s)
        latency_s = time.perf_counter() - arrival_s
        if self.recorder is not None:
            self.recorder.mark_sent(self.recorder.n - 1, latency_s)
        self.health.last_latency_us = latency_s * 1e6
        self.health.event("outputs_sent")
        if self.n_latency == len(self._latency_s):
            self._latency_s = np.concatenate([self._latency_s, np.empty_like(self._latency_s)])
        self._latency_s[self.n_latency] = latency_s
        self.n_latency += 1

    def _send_outputs(self, s) -> None:
        est = self.estimator
        if self.is_can:
            frames = self.codec.encode_outputs(s.counter, est.rate_rad_s, est.quat, est.position_m)
            self.transport.send(frames)
            if self.can_logger is not None:
                for f in frames:
                    self.can_logger(f)
        else:
            send_outputs(self.transport.mav, int(round(self.estimator.samples * self.period_s * 1e6)), est.rate_rad_s,
                         s.acc_m_s2, est.quat, est.position_m)

    def _send_health(self) -> None:
        h = self.health
        if not self.is_can:
            now = time.monotonic()
            if now - self._last_heartbeat >= 1.0:  # MAVLink's 1 Hz HEARTBEAT: the node and GCS see us alive
                self._last_heartbeat = now
                self.transport.mav.heartbeat_send(MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0,
                                                  MAV_STATE_ACTIVE if h.mode in ("running", "calibrating") else MAV_STATE_CRITICAL)
            return
        frame = self.codec.encode_health(h.mode, h.last_fault, h.counts["samples_ok"], h.total_faults,
                                         h.last_latency_us, h.counts["state_reset"])
        self.transport.send([frame])
        if self.can_logger is not None:
            self.can_logger(frame)

    # --- the loop ---------------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        cfg = self.cfg
        # Everything allocated so far (modules, model, buffers) lives for the whole run: move it out of the
        # collector's sight, so a collection during a step scans only what the loop itself allocates.
        gc.collect()
        gc.freeze()
        self._loop_started = (time.monotonic(), time.process_time())
        started = time.monotonic()
        last_frame = started
        next_health = started
        stale = False
        timeout_s = min(cfg.stale_after_s / 2, 1.0 / cfg.outputs.health_rate_hz)
        while not self._stop:
            item = self.transport.recv(timeout_s)
            now = time.monotonic()
            if item is not None:
                arrival_s = time.perf_counter()
                last_frame = now
                if stale:
                    stale = False
                    log.info("source back after silence")
                self._handle(item, arrival_s)
            elif not stale and now - last_frame > cfg.stale_after_s:
                stale = True
                self.health.mode = "stale"
                self.health.fault("stale", detail=f"no frame for {cfg.stale_after_s} s")
            if now >= next_health:
                self._send_health()
                next_health = now + 1.0 / cfg.outputs.health_rate_hz
            if self._should_stop(now, started, last_frame):
                break
        return self.finish()

    def _handle(self, item, arrival_s: float) -> None:
        if self.is_can:
            if self.can_logger is not None:
                self.can_logger(item)
            result = self.decoder.on_frame(item, arrival_s)
        else:
            result = self.decoder.on_message(item, arrival_s)
        if result == SAMPLE:
            self._on_sample(arrival_s)
        elif result == DVL_MEASUREMENT:
            self.estimator.on_dvl(self.decoder.dvl.vel_body_m_s, self.decoder.dvl.valid)

    def _should_stop(self, now: float, started: float, last_frame: float) -> bool:
        stop = self.cfg.stop
        return ((stop.max_samples is not None and self.health.counts["samples_ok"] >= stop.max_samples)
                or (stop.duration_s is not None and now - started >= stop.duration_s)
                or (stop.idle_exit_s is not None and now - last_frame >= stop.idle_exit_s))

    def _resource_use(self) -> dict[str, Any]:
        started = getattr(self, "_loop_started", None)
        out: dict[str, Any] = {"peak_rss_mb": _peak_rss_mb()}
        if started:
            wall_s, cpu_s = time.monotonic() - started[0], time.process_time() - started[1]
            out.update({"loop_wall_s": wall_s, "loop_cpu_s": cpu_s, "loop_cpu_percent_of_one_core": 100.0 * cpu_s / wall_s})
        return out

    def finish(self) -> dict[str, Any]:
        self._send_health()
        self.transport.close()
        if self.can_logger is not None:
            self.can_logger.stop()
        if self.recorder is not None:
            self.recorder.write(self.cfg.log.recording, "runtime", self.directory.sample_rate_hz,
                                {"model": str(self.cfg.model), "health": self.health.summary()})
        latency = self._latency_s[: self.n_latency]
        summary = {"health": self.health.summary(), "samples_recorded": self.recorder.n if self.recorder else 0,
                   "torch_loaded": "torch" in sys.modules, **self._resource_use(),
                   "rest_bias_rad_s": self.estimator.gyro_bias_rad_s.tolist(), "rest_applied": self.estimator.rest_applied}
        if len(latency):
            summary["latency_us"] = {"p50": float(np.percentile(latency, 50) * 1e6), "p99": float(np.percentile(latency, 99) * 1e6),
                                     "max": float(latency.max() * 1e6), "n": int(len(latency))}
        return summary


def _peak_rss_mb() -> float | None:
    """This process's peak resident set since exec (Linux VmHWM; ru_maxrss would include the pre-exec fork)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None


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
