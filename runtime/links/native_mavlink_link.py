"""MAVLink 2 over a serial device with the per-sample work compiled (``runtime/native/mavlink_path.c``): the port's
bytes are read, framed, checked and unpacked in C, one call per HIGHRES_IMU; the sample's output messages are packed
in C and go out in one write. pyserial still opens, configures and closes the port; pymavlink still parses every
unit the C path does not decode (anything but an unsigned MAVLink 2 HIGHRES_IMU with a good CRC) and sends the
heartbeat, on the same sequence numbers. The decoder's rules are the Python path's own function
(``MavlinkImuDecoder.on_highres_imu``). The pure-Python ``MavlinkLink`` is the reference: the same bytes in give the
same bytes out, counts and recordings (tests/test_native_mavlink_path.py)."""

from __future__ import annotations

import os
import time

from imuedge.core.errors import TransportError
from imuedge.runtime.links.base import wait_and_read_into
from imuedge.runtime.links.mavlink_link import MavlinkLink
from imuedge.runtime.native import mavlink_sample_path as native
from imuedge.runtime.runtime_config import MavlinkSourceConfig

_NEED_BYTES, _HIGHRES_IMU, _UNIT = native.NEED_BYTES, native.HIGHRES_IMU, native.UNIT


class NativeMavlinkLink(MavlinkLink):
    def __init__(self, cfg: MavlinkSourceConfig, health, period_s: float, min_s: float, max_s: float, library):
        super().__init__(cfg, health, period_s, min_s, max_s)
        self.path = native.MavlinkSamplePath(library, cfg.system_id, cfg.component_id)
        self.decoder.use_values(self.path.values)
        self._event = self.path.event
        self._next_event = self.path.next_event
        self._fd: int | None = None

    # --- receive ------------------------------------------------------------------------------------------
    def _open(self) -> None:
        super()._open()
        fd = self.fileno()
        if fd is None:  # the selection keeps URL ports on the Python path; a port without one is a failed open
            self._close()
            raise TransportError(f"{self.cfg.device}: no file descriptor for the compiled path")
        os.set_blocking(fd, False)
        self._fd = fd

    def has_buffered(self) -> bool:
        return bool(self._queue) or (self.port is not None and self.path.has_unit())

    def _read(self, timeout_s: float):
        """The next item — ``_HIGHRES_IMU`` (an int: the event is in the C context) or a message pymavlink parsed —,
        or None when nothing came within ``timeout_s``. What the C path hands back is parsed by pymavlink, whose
        state between units is empty: it makes of each the one message the pure-Python path makes."""
        if self._queue:
            return self._queue.popleft()
        deadline = None
        while True:
            event = self._next_event()
            if event != _NEED_BYTES:
                item = self.item_from_event(event)
                if item is not None:
                    return item
                continue
            if deadline is None:
                deadline = time.monotonic() + timeout_s
            if not wait_and_read_into(self.path, self._fd, deadline):
                return None

    def item_from_event(self, event: int):
        """What the loop decodes for an event of the C path (``_HIGHRES_IMU``, or the first message pymavlink makes
        of a unit), or None (a unit that makes none)."""
        if event == _UNIT:
            messages = self.mav.parse_buffer(self.path.unit())
            if not messages:
                return None
            self._queue.extend(messages)
            return self._queue.popleft()
        return event

    def decode(self, item, arrival_s: float):
        if type(item) is int:
            event = self._event
            return self.decoder.on_highres_imu(event.time_usec, event.fields_updated, event.imu_id, arrival_s)
        return self.decoder.on_message(item, arrival_s)

    # --- send ---------------------------------------------------------------------------------------------
    def send_output(self, counter: int, sample_time_s: float, output) -> None:
        position_m = output.position_or_none
        mav = self.mav
        data, sent = self.path.encode_outputs(mav.seq, int(round(sample_time_s * 1e6)), output.rate_rad_s,
                                              output.acc_in_m_s2, output.quat_wxyz, position_m)
        mav.seq = (mav.seq + sent) % 256  # pymavlink's counter: the heartbeat it sends goes on from here
        if data:
            self._write_all(data)
        if sent < 2 + (position_m is not None):  # as struct.pack raises on the pure-Python path: counted as send_error
            raise ValueError(f"cannot pack output message {sent + 1} of the sample at {sample_time_s:.6f} s as MAVLink "
                             f"(a time before 0 or a value beyond float32: rate {output.rate_rad_s.tolist()}, "
                             f"position {position_m})")

    def _write_all(self, data) -> None:
        """One ``os.write`` when the kernel takes it all (the usual case); the rest through pyserial's write, which
        waits up to SEND_TIMEOUT_S (a full port is counted as tx_overflow), as the Python path's writes."""
        if not self.connected:
            return
        try:
            written = os.write(self._fd, data)
        except BlockingIOError:
            written = 0
        except OSError as exc:
            self.health.fault("tx_overflow", detail=f"write: {exc}")
            return
        if written < len(data):
            self.write(bytes(data[written:]))

