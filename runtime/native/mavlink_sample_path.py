"""One MAVLink link's compiled sample path: the C context of ``mavlink_path.c`` (its receive buffer, its last event,
its output buffer), with the views the decoder and the link read."""

from __future__ import annotations

import ctypes

import numpy as np

# mavlink_path.c's events
NEED_BYTES, HIGHRES_IMU, UNIT = 0, 1, 2
UNIT_BYTES = 8192  # MAV_RX_BYTES: the longest unit handed back is a run of non-frame bytes as long as the buffer
OUT_BYTES = 3 * (10 + 64 + 2)


class MavEvent(ctypes.Structure):
    """``ie_mav_event``: read after each ``next_event``."""

    _fields_ = [("time_usec", ctypes.c_uint64), ("fields_updated", ctypes.c_int32), ("imu_id", ctypes.c_int32),
                ("unit_length", ctypes.c_int32), ("messages_out", ctypes.c_int32), ("values", ctypes.c_double * 9)]


class MavlinkSamplePath:
    def __init__(self, lib: ctypes.CDLL, system_id: int, component_id: int):
        self.lib = lib
        self._memory = ctypes.create_string_buffer(lib.ie_mav_size())
        self.handle = ctypes.addressof(self._memory)
        lib.ie_mav_init(self.handle, system_id, component_id)
        self.event = MavEvent.from_buffer(self._memory, lib.ie_mav_event_offset())
        self.values = np.frombuffer(self.event.values, dtype=np.float64)  # the decoder reads the message here
        self._unit = (ctypes.c_char * UNIT_BYTES).from_buffer(self._memory, lib.ie_mav_unit_offset())
        self._out = memoryview((ctypes.c_char * OUT_BYTES).from_buffer(self._memory, lib.ie_mav_out_offset())).cast("B")
        # the outputs' values go to C as pointers into these (no Python floats per sample)
        self.rate_rad_s, self.acc_m_s2, self.quat_wxyz, self.position_m = np.zeros(3), np.zeros(3), np.zeros(4), np.zeros(3)
        self._output_pointers = [a.ctypes.data for a in (self.rate_rad_s, self.acc_m_s2, self.quat_wxyz)]
        self._position_pointer = self.position_m.ctypes.data
        self.next_event = lambda: lib.ie_mav_next(self.handle)  # bound once: the per-frame call
        self._read_fd, self._encode = lib.ie_mav_rx_read_fd, lib.ie_mav_encode_outputs

    def clear(self) -> None:
        """A reopened port starts with an empty buffer."""
        self.lib.ie_mav_rx_clear(self.handle)

    def push(self, data: bytes) -> None:
        if data and self.lib.ie_mav_rx_push(self.handle, bytes(data), len(data)) < 0:
            raise ValueError(f"{len(data)} bytes do not fit the receive buffer")

    def read_fd(self, fd: int) -> int:
        return self._read_fd(self.handle, fd)

    def has_unit(self) -> bool:
        return bool(self.lib.ie_mav_rx_has_unit(self.handle))

    def unit(self) -> bytes:
        """The bytes of a UNIT event: one unit as pymavlink frames it, for pymavlink to parse."""
        return self._unit[:self.event.unit_length]

    def encode_outputs(self, seq: int, time_usec: int, rate_rad_s, acc_m_s2, quat_wxyz, position_m) -> tuple[memoryview, int]:
        """(the sample's output messages as bytes — a view of the C buffer, valid until the next call —, how many
        messages they are); fewer than asked where a value overflows a float32 (the caller counts a failed send)."""
        self.rate_rad_s[:], self.acc_m_s2[:], self.quat_wxyz[:] = rate_rad_s, acc_m_s2, quat_wxyz
        has_position = position_m is not None
        if has_position:
            self.position_m[:] = position_m
        n = self._encode(self.handle, seq, time_usec, *self._output_pointers, int(has_position), self._position_pointer)
        return self._out[:n], self.event.messages_out
