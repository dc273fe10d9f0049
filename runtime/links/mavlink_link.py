"""MAVLink 2 over a serial device (pyserial, any ``serial_for_url`` address), parsed by pymavlink:
HIGHRES_IMU in through ``MavlinkImuDecoder``; the corrected HIGHRES_IMU, ATTITUDE_QUATERNION and
LOCAL_POSITION_NED out, and a 1 Hz HEARTBEAT as health (so the node and a GCS see the runtime alive)."""

from __future__ import annotations

import collections
import time

import serial

from imuedge.core.errors import TransportError
from imuedge.core.protocol.mavlink_frames import new_mavlink, send_outputs
from imuedge.runtime.imu_decoders import MavlinkImuDecoder
from imuedge.runtime.links.base import SEND_TIMEOUT_S, Link, as_transport_error
from imuedge.runtime.runtime_config import MavlinkSourceConfig

KNOWN_FAILURES = (serial.SerialException, OSError, ValueError)  # a vanished pty, a port that will not open
MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, MAV_STATE_ACTIVE, MAV_STATE_CRITICAL = 18, 8, 4, 5
HEARTBEAT_PERIOD_S = 1.0


class MavlinkLink(Link):
    def __init__(self, cfg: MavlinkSourceConfig, health, period_s: float, min_s: float, max_s: float):
        super().__init__(health, min_s, max_s, f"serial {cfg.device}")
        self.cfg, self.port = cfg, None
        self.mav = new_mavlink(self, cfg.system_id, cfg.component_id)  # pymavlink writes through self.write
        self.decoder = MavlinkImuDecoder(period_s, health, imu_id=cfg.imu_id)
        self._queue = collections.deque()
        self._last_heartbeat = -1e9

    # --- primitives -----------------------------------------------------------------------
    def _open(self) -> None:
        with as_transport_error(KNOWN_FAILURES):
            self.port = serial.serial_for_url(self.cfg.device, baudrate=self.cfg.baud, timeout=0.01)

    def _close(self) -> None:
        port, self.port = self.port, None
        if port is not None:
            with as_transport_error(KNOWN_FAILURES):
                port.close()

    def fileno(self) -> int | None:
        try:
            return self.port.fileno() if self.port is not None else None
        except (AttributeError, OSError, ValueError):  # a URL port (socket://…) may have none
            return None

    def has_buffered(self) -> bool:
        return bool(self._queue)

    def has_queued(self) -> bool:
        return bool(self._queue)

    def _read(self, timeout_s: float):
        if self._queue:
            return self._queue.popleft()
        try:
            if self.port.timeout != timeout_s:
                self.port.timeout = timeout_s
            while True:
                first = self.port.read(1)  # blocks up to timeout_s
                if not first:
                    return None
                messages = self.mav.parse_buffer(first + self.port.read(self.port.in_waiting))
                if messages:
                    self._queue.extend(messages)
                    return self._queue.popleft()
        except KNOWN_FAILURES as exc:
            raise TransportError(str(exc)) from exc

    def decode(self, msg, arrival_s: float):
        return self.decoder.on_message(msg, arrival_s)

    def send_output(self, counter: int, sample_time_s: float, output) -> None:
        send_outputs(self.mav, int(round(sample_time_s * 1e6)), output.rate_rad_s, output.acc_in_m_s2, output.quat_wxyz,
                     output.position_or_none)

    def send_health(self, health) -> None:
        now = time.monotonic()
        if now - self._last_heartbeat < HEARTBEAT_PERIOD_S:
            return
        self._last_heartbeat = now
        state = MAV_STATE_ACTIVE if health.mode in ("running", "calibrating") else MAV_STATE_CRITICAL
        self.mav.heartbeat_send(MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0, state)

    def write(self, data: bytes) -> None:
        """pymavlink's output file: bytes to the port, never waiting on it for long."""
        if not self.connected:
            return
        try:
            if self.port.write_timeout != SEND_TIMEOUT_S:
                self.port.write_timeout = SEND_TIMEOUT_S
            self.port.write(data)
        except KNOWN_FAILURES as exc:  # a full or vanished port: counted; recv reconnects
            self.health.fault("tx_overflow", detail=f"write: {exc}")
