"""CAN over slcan with the per-sample work compiled (``runtime/native/sample_path.c``): the port's bytes are read,
split into lines, checked, decoded and paired in C (the project's frames, or J1939 ARI + ACCS), one call per sample;
the outputs are packed and formatted as
slcan lines in C and go out in one write. python-can still opens, configures and closes the adapter, and parses
every line the C path does not decode (extended and remote frames, an adapter's responses), which the Python
decoder then takes as before. With ``log.can_log`` each frame in and out is a record the C path writes as it
decodes or encodes it (Python adds the frames it parses or sends, in their place), handed to the log's writer in
batches (``runtime/can_log_stream.py``). The pure-Python ``CanLink`` is the reference: the same bytes in give the same
bytes out, counts and recordings (tests/test_native_sample_path.py)."""

from __future__ import annotations

import time

from can.interfaces.slcan import slcanBus

from imuedge.core.errors import TransportError
from imuedge.core.protocol.can_frames import bad_dlc_message, j1939_pgn
from imuedge.runtime.can_log_stream import flags_of
from imuedge.runtime.links.base import SEND_TIMEOUT_S, wait_and_read_into
from imuedge.runtime.links.can_link import KNOWN_FAILURES, CanLink
from imuedge.runtime.native import can_sample_path as native
from imuedge.runtime.runtime_config import CanSourceConfig

_NEED_BYTES, _SAMPLE, _DVL, _FAULT, _LINE, _MALFORMED, _IGNORED_OUTPUT, _MAG, _J1939_SAMPLE = (
    native.NEED_BYTES, native.SAMPLE, native.DVL, native.FAULT, native.LINE, native.MALFORMED, native.IGNORED_OUTPUT,
    native.MAG, native.J1939_SAMPLE)
# the faults the C decoder finds in J1939 frames, named and described as CanImuDecoder._on_j1939 does
_J1939_FAULTS = {native.ARI_NOT_AVAILABLE: ("non_finite", "J1939 ARI reports not available"),
                 native.ARI_WITHOUT_ACCS: ("missing_half", "ARI without ACCS"),
                 native.ACCS_WITHOUT_ARI: ("missing_half", "ACCS"), native.ACCS_NOT_AVAILABLE: ("non_finite", "ACCS")}
_LOG_HAND_OVER_AT = native.LOG_RECORDS // 2  # records waiting before the per-event path hands them over


class NativeSlcanLink(CanLink):
    def __init__(self, cfg: CanSourceConfig, health, period_s: float, min_s: float, max_s: float, library,
                 can_log: str | None = None):
        super().__init__(cfg, health, period_s, min_s, max_s, can_log)
        decoder = self.decoder
        self.path = native.CanSamplePath(library, self.codec, decoder._gyro_saturation, decoder._accel_saturation,
                                         decoder.j1939_axes if decoder.protocol == "j1939" else None)
        self.path.log_frames(self.can_log is not None)
        self._event = self.path.event
        self._next_event = self.path.next_event
        codec = self.codec
        self._decoded = {m.frame_id: (m.name, m.length) for m in (codec.gyro, codec.accel, codec.dvl, codec.mag)}
        self._decoded_by_pgn = {codec.pgn_ari: (codec.ari.name, codec.ari.length), codec.pgn_accs: (codec.accs.name, codec.accs.length)}

    # --- receive ------------------------------------------------------------------------------------------
    def _open(self) -> None:
        super()._open()
        self.path.clear()
        buffered = self.bus._buffer  # what python-can read while opening the port goes first
        self.path.push(bytes(buffered))
        buffered.clear()

    def has_buffered(self) -> bool:
        return self.bus is not None and self.path.has_line()

    def _read(self, timeout_s: float):
        """The next event (an int) or python-can message, or None when nothing came within ``timeout_s``; a
        malformed line is counted and skipped, and a line python-can parses to no frame is skipped, as on the
        Python path."""
        deadline = None
        while True:
            event = self._next_event()
            if event == _NEED_BYTES:
                if deadline is None:
                    deadline = time.monotonic() + timeout_s
                if not wait_and_read_into(self.path, self.bus._fd, deadline):
                    self._count_frames_in()
                    return None
                continue
            item = self.item_from_event(event)
            if item is not None:
                return item

    def item_from_event(self, event: int):
        """What the loop decodes for an event of the C path (the event, or the frame python-can parses of a line it
        hands back), or None: a malformed line (counted) or a line that is no frame."""
        if event == _MALFORMED:
            self.health.fault("malformed_line", detail=repr(self.path.line()[:40]))
            return None
        if event == _LINE:
            return self._parse_with_python_can(self.path.line())
        return event

    def _parse_with_python_can(self, line: str):
        bus = self.bus
        bus._queue.put_nowait(line)
        try:
            msg, _ = slcanBus._recv_internal(bus, 0)
        except KNOWN_FAILURES as exc:
            raise TransportError(str(exc)) from exc
        return self._not_an_error_frame(msg)

    # --- decode -------------------------------------------------------------------------------------------
    def _count_frames_in(self) -> None:
        event = self._event
        if event.frames_in:
            self.health.event("frames_in", event.frames_in)
            event.frames_in = 0

    def decode(self, item, arrival_s: float):
        if self.can_log is not None and self._event.log_used >= _LOG_HAND_OVER_AT:
            self.hand_over_log()
        if type(item) is not int:  # a frame python-can parsed: the Python decoder's
            if self.can_log is not None:
                self._log_received(item)
            return self.decoder.on_frame(item, arrival_s)
        event = self._event
        self._count_frames_in()
        if item == _SAMPLE:
            # sequenced by the wall clock at decode, as FastSlcanBus stamps each message (time.time())
            return self.decoder.take_paired(event.counter, event.clock_s, time.time(), event.saturated,
                                            self.path.gyr_rad_s, self.path.acc_m_s2)
        if item == _J1939_SAMPLE:  # sequenced by its arrival: the wall clock at decode, as above
            return self.decoder.take_arrival_paired(time.time(), self.path.gyr_rad_s, self.path.acc_m_s2)
        if item == _DVL:
            return self.decoder.take_dvl(bool(event.valid), self.path.gyr_rad_s)
        if item == _MAG:
            return self.decoder.take_mag(event.counter, self.path.gyr_rad_s)
        if item == _IGNORED_OUTPUT:
            self.health.event("ignored_output_frames")
            return None
        self._count_fault(event)
        return None

    def _count_fault(self, event) -> None:
        """The fault the C decoder found, named and described as the Python decoder does."""
        code = event.fault
        if code == native.UNKNOWN_ID:
            self.health.fault("unknown_id", detail=f"0x{event.frame_id:X}")
        elif code == native.BAD_DLC:
            frame_id = event.frame_id & 0xFFFFFFFF
            name, length = self._decoded.get(frame_id) or self._decoded_by_pgn[j1939_pgn(frame_id)]
            self.health.fault("bad_dlc", detail=bad_dlc_message(name, frame_id, event.dlc, length))
        elif code in _J1939_FAULTS:
            kind, detail = _J1939_FAULTS[code]
            self.health.fault(kind, detail=detail)
        elif code == native.MISSING_ACCEL:
            self.health.fault("missing_half", detail=f"no IMU_ACCEL for counter {event.counter}")
        else:
            self.health.fault("missing_half", detail=f"no IMU_GYRO for counter {event.counter}")

    # --- the CAN log ---------------------------------------------------------------------------------------
    def _log_received(self, msg) -> None:
        self.path.log_frame(msg.timestamp, msg.arbitration_id, flags_of(msg), msg.data, msg.dlc)

    def _log_sent(self, sent_s: float, payloads) -> None:
        for frame_id, data in payloads:
            self.path.log_frame(sent_s, frame_id, 0, data)

    def hand_over_log(self) -> None:
        if self.can_log is not None:
            records, dropped = self.path.take_log()
            self.can_log.add_records(records, dropped)
        super().hand_over_log()

    # --- send ---------------------------------------------------------------------------------------------
    def send_output(self, counter: int, sample_time_s: float, output) -> None:
        position_m = self._position_to_send(output)
        lines = self.path.encode_outputs(counter, output.rate_rad_s.tolist(), output.quat_wxyz.tolist(), position_m)
        if not self.connected:
            return
        try:
            self.bus.write_lines(lines, SEND_TIMEOUT_S)
        except KNOWN_FAILURES as exc:
            self.health.fault("tx_overflow", detail=f"send: {exc}")
