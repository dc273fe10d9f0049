"""One link's compiled sample path: the C context (its receive buffer, the pairing state, its output buffer) set
up from ``imuedge.dbc`` through the codec — the DBC stays the one source of every id, bit position and scale."""

from __future__ import annotations

import ctypes

import numpy as np

from imuedge.core.protocol.can_frames import CanCodec
from imuedge.core.protocol.signal_packer import SignalPacker
from imuedge.runtime.can_log_stream import RECORD, REMOTE

# sample_path.c's events and faults
NEED_BYTES, SAMPLE, DVL, FAULT, LINE, MALFORMED, IGNORED_OUTPUT, MAG, J1939_SAMPLE = range(9)
UNKNOWN_ID, BAD_DLC, MISSING_ACCEL, MISSING_GYRO, ARI_NOT_AVAILABLE, ARI_WITHOUT_ACCS, ACCS_WITHOUT_ARI, ACCS_NOT_AVAILABLE = (
    range(1, 9))
LOG_RECORDS = 1024  # IE_LOG_RECORDS in sample_path.h
MAG_PACKER_SLOT, ARI_PACKER_SLOT, ACCS_PACKER_SLOT = 6, 7, 8  # P_MAG, P_ARI, P_ACCS: after the decoded and encoded
# sample_path.c's packer slots, in its order
_DECODED = ("gyro", "accel", "dvl")


class Event(ctypes.Structure):
    """``ie_event``: read after each ``next_event``."""

    _fields_ = [("frames_in", ctypes.c_int32), ("fault", ctypes.c_int32), ("frame_id", ctypes.c_int32),
                ("dlc", ctypes.c_int32), ("counter", ctypes.c_int32), ("saturated", ctypes.c_int32),
                ("valid", ctypes.c_int32), ("line_length", ctypes.c_int32), ("clock_s", ctypes.c_double),
                ("gyr_rad_s", ctypes.c_double * 3), ("acc_m_s2", ctypes.c_double * 3), ("log_used", ctypes.c_int32),
                ("log_dropped", ctypes.c_int32)]


def _int32s(values) -> ctypes.Array:
    return (ctypes.c_int32 * len(values))(*values)


def _doubles(values) -> ctypes.Array:
    return (ctypes.c_double * len(values))(*values)


class CanSamplePath:
    def __init__(self, lib: ctypes.CDLL, codec: CanCodec, gyro_saturation_rad_s: float, accel_saturation_m_s2: float,
                 j1939_axes=None):
        """``j1939_axes``: with protocol j1939, (gyro axes, gyro signs, accel axes, accel signs) as the decoder has them
        (the ARI / ACCS signal of each body axis and its sign)."""
        self.lib = lib
        self._memory = ctypes.create_string_buffer(lib.ie_path_size())
        self.handle = ctypes.addressof(self._memory)
        lib.ie_path_init(self.handle)
        messages = (codec.gyro, codec.accel, codec.dvl)
        packers = [SignalPacker(m) for m in messages] + [codec._pack_rate, codec._pack_attitude, codec._pack_position]
        frame_ids = [m.frame_id for m in messages] + [codec.rate.frame_id, codec.attitude.frame_id, codec.position.frame_id]
        for slot, (packer, frame_id) in enumerate(zip(packers, frame_ids)):
            self._set_packer(slot, frame_id, packer)
        self._set_packer(MAG_PACKER_SLOT, codec.mag.frame_id, SignalPacker(codec.mag))
        if j1939_axes is not None:
            self._set_j1939(codec, *j1939_axes)
        output_ids = [codec.rate.frame_id, codec.attitude.frame_id, codec.position.frame_id, codec.health.frame_id]
        lib.ie_set_limits(self.handle, _int32s(output_ids), codec.counter_modulo, gyro_saturation_rad_s,
                          accel_saturation_m_s2, codec.gyro_limit_rad_s, *codec.quat_range, *codec.position_range_m)
        self.event = Event.from_buffer(self._memory, lib.ie_event_offset())
        self._line = (ctypes.c_char * 8192).from_buffer(self._memory, lib.ie_line_offset())
        self._out = memoryview((ctypes.c_char * 256).from_buffer(self._memory, lib.ie_out_offset())).cast("B")
        # views the decoder copies from (numpy over the event's arrays: no Python floats made per sample)
        self.gyr_rad_s = np.frombuffer(self.event.gyr_rad_s, dtype=np.float64)
        self.acc_m_s2 = np.frombuffer(self.event.acc_m_s2, dtype=np.float64)
        if lib.ie_log_record_size() != RECORD.size:
            raise ValueError(f"the library's CAN log record is {lib.ie_log_record_size()} bytes, {RECORD.size} expected")
        self._log = memoryview((ctypes.c_char * (LOG_RECORDS * RECORD.size)).from_buffer(self._memory,
                                                                                       lib.ie_log_offset())).cast("B")
        self.next_event = lambda: lib.ie_rx_next(self.handle)  # bound once: the per-frame call
        self._read_fd, self._encode = lib.ie_rx_read_fd, lib.ie_encode_outputs

    def _set_packer(self, slot: int, frame_id: int, packer: SignalPacker) -> None:
        fields = packer._fields  # (start, length, mask, scale, offset, signed), in the packer's order
        self.lib.ie_set_packer(self.handle, slot, frame_id, packer.length, len(fields),
                               _int32s([f[0] for f in fields]), _int32s([f[1] for f in fields]),
                               _int32s([int(f[5]) for f in fields]), _doubles([f[3] for f in fields]),
                               _doubles([f[4] for f in fields]))

    def _set_j1939(self, codec: CanCodec, gyro_axes, gyro_signs, accel_axes, accel_signs) -> None:
        ari, accs = SignalPacker(codec.ari), SignalPacker(codec.accs)
        self._set_packer(ARI_PACKER_SLOT, codec.ari.frame_id, ari)
        self._set_packer(ACCS_PACKER_SLOT, codec.accs.frame_id, accs)
        self.lib.ie_set_j1939(self.handle, codec.pgn_ari, codec.pgn_accs, _int32s([ari.names.index(a) for a in gyro_axes]),
                              _doubles([float(x) for x in gyro_signs]), _int32s([accs.names.index(a) for a in accel_axes]),
                              _doubles([float(x) for x in accel_signs]), codec.j1939_rate_invalid_from_deg_s,
                              codec.j1939_accel_invalid_from_m_s2)

    def clear(self) -> None:
        """A reopened port starts with an empty buffer (the pairing state stays, as the Python decoder's does)."""
        self.lib.ie_rx_clear(self.handle)

    def push(self, data: bytes) -> None:
        """Bytes read before this path took the port (python-can's, while opening it)."""
        if data and self.lib.ie_rx_push(self.handle, bytes(data), len(data)) < 0:
            raise ValueError(f"{len(data)} bytes do not fit the receive buffer")

    def read_fd(self, fd: int) -> int:
        return self._read_fd(self.handle, fd)

    def has_line(self) -> bool:
        return bool(self.lib.ie_rx_has_line(self.handle))

    def line(self) -> str:
        """The line of a LINE or MALFORMED event, as ``FastSlcanBus`` decodes it."""
        return self._line[:self.event.line_length].decode("ascii", "replace")

    def log_frames(self, on: bool) -> None:
        """Every frame in and out into the CAN log's records (``log.can_log``)."""
        self.lib.ie_set_logging(self.handle, int(on))

    def log_frame(self, timestamp_s: float, frame_id: int, flags: int, data: bytes, length: int | None = None) -> None:
        """A frame Python made or parsed, in its place among the records the C path writes (``length``: a remote
        frame's DLC; a data frame's is its data's, never more)."""
        data = bytes(data)
        length = len(data) if length is None or not flags & REMOTE else length
        self.lib.ie_log_frame(self.handle, timestamp_s, frame_id, length, flags, data)

    def take_log(self) -> tuple[bytes, int]:
        """(the records written since the last take, how many found the log full), and the log empty again."""
        event = self.event
        records = bytes(self._log[:event.log_used * RECORD.size])
        dropped = event.log_dropped
        event.log_used = event.log_dropped = 0
        return records, dropped

    def reset_pairing(self) -> None:
        self.lib.ie_reset_pairing(self.handle)

    def encode_outputs(self, counter: int, rate, quat, position) -> memoryview:
        """The sample's output frames as slcan lines (a view of the C buffer, valid until the next call)."""
        r0, r1, r2 = rate
        qw, qx, qy, qz = quat
        if position is None:
            n = self._encode(self.handle, counter, r0, r1, r2, qw, qx, qy, qz, 0, 0.0, 0.0, 0.0)
        else:
            p0, p1, p2 = position
            n = self._encode(self.handle, counter, r0, r1, r2, qw, qx, qy, qz, 1, p0, p1, p2)
        if n < 0:  # as Python's round() raises on the pure-Python path: counted as a failed send, never sent wrong
            raise ValueError(f"cannot encode a NaN output (rate {list(rate)}, quat {list(quat)}, position {position})")
        return self._out[:n]
