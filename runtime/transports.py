"""The bus or port the runtime reads from and writes to, reopened with back-off when it fails.

CAN: any python-can interface by configuration (``can.Bus(interface=…, channel=…)``). MAVLink: a
serial device through pyserial, parsed by pymavlink. ``recv`` never raises: a failure is counted
as a bus error, the port is closed and reopened later (back-off doubling from ``min_s`` to ``max_s``).
"""

from __future__ import annotations

import collections
import time

from imuedge.runtime.protocol.mavlink_frames import new_mavlink
from imuedge.runtime.runtime_config import CanSourceConfig, MavlinkSourceConfig

SEND_TIMEOUT_S = 0.002


class _Reconnecting:
    def __init__(self, health, min_s: float, max_s: float, what: str):
        self.health, self.min_s, self.max_s, self.what = health, min_s, max_s, what
        self._backoff_s = min_s
        self._retry_at = 0.0
        self.connected = False

    def _try_open(self) -> bool:
        now = time.monotonic()
        if now < self._retry_at:
            time.sleep(min(0.01, self._retry_at - now))
            return False
        try:
            self._open()
        except Exception as exc:  # noqa: BLE001 — any failure to open is retried with back-off
            self._failed(f"open {self.what}: {exc}")
            return False
        if self._retry_at:
            self.health.event("reconnects")
        self.connected, self._backoff_s = True, self.min_s
        return True

    def _failed(self, detail: str) -> None:
        self.health.fault("bus_error", detail=detail)
        self._close_quietly()
        self.connected = False
        self._retry_at = time.monotonic() + self._backoff_s
        self._backoff_s = min(self.max_s, 2 * self._backoff_s)

    def _close_quietly(self) -> None:
        try:
            self._close()
        except Exception:  # noqa: BLE001 — closing a failed port may fail again; nothing to do
            pass


class CanTransport(_Reconnecting):
    def __init__(self, cfg: CanSourceConfig, health, min_s: float, max_s: float):
        super().__init__(health, min_s, max_s, f"CAN {cfg.interface}:{cfg.channel}")
        self.cfg, self.bus = cfg, None

    def _open(self) -> None:
        import can

        kwargs = dict(self.cfg.options)
        fast = kwargs.pop("fast", True)
        if self.cfg.bitrate is not None:
            kwargs["bitrate"] = self.cfg.bitrate
        if self.cfg.interface == "slcan" and fast:
            from imuedge.runtime.fast_slcan import FastSlcanBus

            self.bus = FastSlcanBus(channel=self.cfg.channel, **kwargs)
        else:
            self.bus = can.Bus(interface=self.cfg.interface, channel=self.cfg.channel, **kwargs)

    def _close(self) -> None:
        if self.bus is not None:
            self.bus.shutdown()
        self.bus = None

    def recv(self, timeout_s: float):
        if not self.connected and not self._try_open():
            return None
        try:
            msg = self.bus.recv(timeout_s)
        except Exception as exc:  # noqa: BLE001 — python-can raises CanOperationError, serial errors, OSError
            self._failed(f"recv: {exc}")
            return None
        if msg is not None and msg.is_error_frame:
            self.health.fault("bus_error", detail="error frame")
            return None
        return msg

    def send(self, messages) -> None:
        """Send without ever blocking the loop for long: a frame that cannot go out within the timeout is
        counted and dropped (a failed link shows up in ``recv``, which reconnects)."""
        if not self.connected:
            return
        for m in messages:
            try:
                self.bus.send(m, timeout=SEND_TIMEOUT_S)
            except Exception as exc:  # noqa: BLE001 — python-can raises CanOperationError / CanTimeoutError
                self.health.fault("tx_overflow", detail=f"send: {exc}")
                return

    def close(self) -> None:
        self._close_quietly()


class MavlinkTransport(_Reconnecting):
    def __init__(self, cfg: MavlinkSourceConfig, health, min_s: float, max_s: float):
        super().__init__(health, min_s, max_s, f"serial {cfg.device}")
        self.cfg, self.port = cfg, None
        self.mav = new_mavlink(self, cfg.system_id, cfg.component_id)  # writes go through self.write
        self._queue = collections.deque()

    def _open(self) -> None:
        import serial

        self.port = serial.serial_for_url(self.cfg.device, baudrate=self.cfg.baud, timeout=0.01)

    def _close(self) -> None:
        if self.port is not None:
            self.port.close()
        self.port = None

    def recv(self, timeout_s: float):
        if self._queue:
            return self._queue.popleft()
        if not self.connected and not self._try_open():
            return None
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
        except Exception as exc:  # noqa: BLE001 — serial errors, a vanished pty
            self._failed(f"read: {exc}")
            return None

    def write(self, data: bytes) -> None:
        if not self.connected:
            return
        try:
            if self.port.write_timeout != SEND_TIMEOUT_S:
                self.port.write_timeout = SEND_TIMEOUT_S
            self.port.write(data)
        except Exception as exc:  # noqa: BLE001 — a full or vanished port: counted; recv reconnects
            self.health.fault("tx_overflow", detail=f"write: {exc}")

    def close(self) -> None:
        self._close_quietly()
