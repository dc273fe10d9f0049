"""CAN: any python-can interface to a bus on this computer by configuration (``can.Bus(interface=…, channel=…)``), the project's
frames or J1939 through ``CanImuDecoder``, outputs and health as ``imuedge.dbc`` frames, and every frame
in and out through python-can's log writer (in a process of its own: ``runtime/can_log_stream.py``) when
``log.can_log`` is set."""

from __future__ import annotations

import time

import can
from can.interfaces.slcan import slcanBus

from imuedge.core.errors import TransportError
from imuedge.core.protocol.can_frames import CanCodec
from imuedge.runtime.can_log_stream import CanLogStream
from imuedge.runtime.imu_decoders import CanImuDecoder
from imuedge.runtime.links.base import SEND_TIMEOUT_S, Link, as_transport_error
from imuedge.runtime.runtime_config import CanSourceConfig

# What python-can and the serial layers below it raise when an adapter fails or goes away
# (CanOperationError, CanInitializationError, CanInterfaceNotImplementedError are CanError;
# serial.SerialException is an OSError; a half-written slcan line can end in ValueError).
KNOWN_FAILURES = (can.CanError, OSError, ValueError)


class CanLink(Link):
    def __init__(self, cfg: CanSourceConfig, health, period_s: float, min_s: float, max_s: float,
                 can_log: str | None = None):
        super().__init__(health, min_s, max_s, f"CAN {cfg.interface}:{cfg.channel}")
        self.cfg, self.bus = cfg, None
        self._send_frames, self._has_complete_line = self._send_one_by_one, None  # bound to the bus at each open
        # the one place the bus class is chosen: python-can's own, or its slcan class with the hot paths made cheap
        if cfg.interface == "slcan" and cfg.options.get("fast", True):
            from imuedge.runtime.fast_slcan import FastSlcanBus  # checks the python-can version now, at start

            self._make_bus = lambda kwargs: FastSlcanBus(channel=cfg.channel, **kwargs)
        else:
            self._make_bus = lambda kwargs: can.Bus(interface=cfg.interface, channel=cfg.channel, **kwargs)
        self.codec = CanCodec()
        self.decoder = CanImuDecoder(self.codec, period_s, health, cfg.protocol, cfg.j1939_gyro_axes, cfg.j1939_gyro_signs,
                                     cfg.j1939_accel_axes, cfg.j1939_accel_signs)
        # python-can names the channel on the frames it receives, except slcan's
        self.can_log = CanLogStream(can_log, None if cfg.interface == "slcan" else cfg.channel) if can_log else None

    # --- primitives -----------------------------------------------------------------------
    def _open(self) -> None:
        kwargs = dict(self.cfg.options)
        kwargs.pop("fast", None)
        if self.cfg.bitrate is not None:
            kwargs["bitrate"] = self.cfg.bitrate
        with as_transport_error(KNOWN_FAILURES):
            self.bus = bus = self._make_bus(kwargs)
        # what the fast slcan class adds, bound once per port: outputs in one write, its line buffer, its checks
        self._send_frames = getattr(bus, "send_standard_frames", None) or self._send_one_by_one
        self._has_complete_line = getattr(bus, "has_complete_line", None)
        if hasattr(bus, "on_malformed"):
            bus.on_malformed = self._on_malformed_line

    def _on_malformed_line(self, line: str) -> None:
        """A line the adapter sent that is not a well-formed frame: counted and skipped, the port stays open."""
        self.health.fault("malformed_line", detail=repr(line[:40]))

    def _close(self) -> None:
        bus, self.bus = self.bus, None
        if bus is not None:
            with as_transport_error(KNOWN_FAILURES):
                bus.shutdown()

    def fileno(self) -> int | None:
        # python-can's own slcan class buffers what it read where a waiter cannot see it: no descriptor to poll
        if self.bus is None or (isinstance(self.bus, slcanBus) and self._has_complete_line is None):
            return None
        try:
            return self.bus.fileno()
        except (NotImplementedError, can.CanError, OSError):  # virtual and some vendor buses have none
            return None

    def has_buffered(self) -> bool:
        return self.bus is not None and self._has_complete_line is not None and self._has_complete_line()

    def _read(self, timeout_s: float):
        try:
            msg = self.bus.recv(timeout_s)
        except KNOWN_FAILURES as exc:
            raise TransportError(str(exc)) from exc
        return self._not_an_error_frame(msg)

    def _not_an_error_frame(self, msg):
        """``msg``, or None for an error frame (counted as a bus error)."""
        if msg is not None and msg.is_error_frame:
            self.health.fault("bus_error", detail="error frame")
            return None
        return msg

    def decode(self, msg, arrival_s: float):
        if self.can_log is not None:
            self._log_received(msg)
        return self.decoder.on_frame(msg, arrival_s)

    def _log_received(self, msg) -> None:
        self.can_log.add_message(msg)

    def _log_sent(self, sent_s: float, payloads: list[tuple[int, bytes]]) -> None:
        self.can_log.add_sent(sent_s, payloads)

    def hand_over_log(self) -> None:
        """What the CAN log holds goes to its writer (at the health rate and at the end); a writer that failed is
        counted once as log_error and the log dropped: the loop's inputs and outputs go on."""
        stream = self.can_log
        if stream is None:
            return
        stream.flush()
        if stream.error is not None:
            self.health.contained("log_error", stream.error)
            self.can_log = None
            self._close_can_log(stream)

    def _close_can_log(self, stream) -> None:
        try:
            stream.close()
        except Exception as exc:  # noqa: BLE001 — the tail of the log is lost; the run still ends with its summary
            self.health.contained("log_error", exc)
        self.log_summary = stream.summary()

    def send_output(self, counter: int, sample_time_s: float, output) -> None:
        position_m = self._position_to_send(output)
        self._send(self.codec.output_payloads(counter, output.rate_rad_s, output.quat_wxyz, position_m))

    def _position_to_send(self, output) -> list[float] | None:
        """The output's position (Python floats), or None; one beyond the frame's range is sent at the limit, counted."""
        if not output.position_known:
            return None
        position_m = output.position_m.tolist()
        low, high = self.codec.position_range_m
        p0, p1, p2 = position_m
        if not (low <= p0 <= high and low <= p1 <= high and low <= p2 <= high):
            self.health.fault("position_clipped", detail=lambda: f"{position_m} m beyond the frame's ±{high:g} m")
        return position_m

    def send_health(self, health) -> None:
        self._send([self.codec.health_payload(health.mode, health.last_fault, health.counts["samples_ok"],
                                              health.total_faults, health.last_latency_us, health.counts["state_reset"])])
        self.hand_over_log()

    def keep_logs_off_loop_cores(self) -> None:
        if self.can_log is not None:
            self.can_log.keep_off_loop_cores()

    def close(self) -> None:
        super().close()
        self.hand_over_log()
        stream, self.can_log = self.can_log, None
        if stream is not None:
            self._close_can_log(stream)
            if stream.error is not None:  # found only at the end (the last batch, the writer's close)
                self.health.contained("log_error", stream.error)

    def _send(self, payloads: list[tuple[int, bytes]]) -> None:
        """Every frame out goes here, as (standard id, data) pairs: logged (where ``log.can_log`` is set), then sent
        without ever blocking the loop for long — frames the port cannot take within the timeout are counted
        (tx_overflow) and dropped (a failed link shows up in ``recv``, which reconnects)."""
        if self.can_log is not None:  # a log shows them as what they are: our frames out, at the time they went
            self._log_sent(time.time(), payloads)
        if not self.connected:
            return
        try:
            self._send_frames(payloads, SEND_TIMEOUT_S)
        except KNOWN_FAILURES as exc:
            self.health.fault("tx_overflow", detail=f"send: {exc}")

    def _send_one_by_one(self, payloads, timeout_s: float) -> None:
        for frame_id, data in payloads:
            self.bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False), timeout_s)
