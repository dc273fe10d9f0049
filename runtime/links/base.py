"""The interface every transport link implements, and the common part they share: open with back-off,
and the rule that a link's known failures are ``TransportError`` — counted as a bus error, the port
closed and reopened later (back-off doubling from ``min_s`` to ``max_s``), never raised into the loop.

A link implements the primitives (python-can style): ``_open``, ``_close``, ``_read`` (one item or
None, raising TransportError), ``send_output``, ``send_health``, and owns a ``decoder`` (its wire
protocol's ``imu_decoders`` class). ``recv`` and ``decode`` are here.
"""

from __future__ import annotations

import os
import select
import time
from contextlib import contextmanager

from imuedge.core.errors import TransportError
from imuedge.runtime.imu_decoders import CanImuDecoder, DvlMeasurement, ImuSample, MavlinkImuDecoder
from imuedge.runtime.sample_output import SampleOutput

SEND_TIMEOUT_S = 0.002  # a send that cannot go out this fast is dropped and counted: the loop never waits on a port


@contextmanager
def as_transport_error(known_failures: tuple[type[BaseException], ...]):
    """Re-raise a link's known failures as TransportError (not on the per-frame path: a try is cheaper there)."""
    try:
        yield
    except known_failures as exc:
        raise TransportError(f"{type(exc).__name__}: {exc}") from exc


def wait_and_read_into(path, fd: int, deadline: float) -> bool:
    """For a compiled path's receive buffer (``path.read_fd``): bytes read into it (True), or none until ``deadline``
    (False); a read error or a hang-up is a TransportError (the link reconnects), as pyserial's SerialException is
    on the Python path."""
    n = path.read_fd(fd)
    if n == 0:
        if not select.select((fd,), (), (), max(0.0, deadline - time.monotonic()))[0]:
            return False
        n = path.read_fd(fd)
        if n == 0:
            raise TransportError("device reports readiness to read but returned no data (disconnected?)")
    if n < 0:
        raise TransportError(f"read: {os.strerror(-n)}")
    return True


class Link:
    """``recv`` → item; ``decode(item)`` → the ``ImuSample`` or ``DvlMeasurement`` it completed, or None."""

    decoder: CanImuDecoder | MavlinkImuDecoder  # set by each link: frames in, samples out

    def __init__(self, health, min_s: float, max_s: float, what: str):
        self.health, self.min_s, self.max_s, self.what = health, min_s, max_s, what
        self._backoff_s = min_s
        self._retry_at = 0.0
        self.connected = False
        self.opens = 0  # how many times the port was opened: a waiter bound to its descriptor rebinds when it changes
        self.log_summary: dict = {}  # what the link's own log (the CAN log) adds to the run's summary, after close

    # --- primitives of each link -----------------------------------------------------------
    def _open(self) -> None:
        raise NotImplementedError

    def _close(self) -> None:
        raise NotImplementedError

    def _read(self, timeout_s: float):
        raise NotImplementedError

    def decode(self, item, arrival_s: float) -> ImuSample | DvlMeasurement | None:
        """What the item completed (the decoder's preallocated sample or measurement, overwritten by the next)."""
        raise NotImplementedError

    def send_output(self, counter: int, sample_time_s: float, output: SampleOutput) -> None:
        """One sample's output frames; ``counter`` is the input sample's, ``sample_time_s`` its time on the sensor's grid."""
        raise NotImplementedError

    def send_health(self, health) -> None:
        raise NotImplementedError

    def note_quiet(self) -> None:
        """A read timed out on an empty port (the loop tells the sequencing: see SampleSequence.note_quiet)."""
        self.decoder.sequence.note_quiet()

    def fileno(self) -> int | None:
        """The open port's file descriptor where it has one (the busy-poll waiter polls it), else None."""
        return None

    def has_buffered(self) -> bool:
        """Whether items are already read off the port and waiting (then the descriptor may not be readable)."""
        return False

    def has_queued(self) -> bool:
        """Whether items are parsed and waiting in the link (they go to the loop before any newer frame)."""
        return False

    def hand_over_log(self) -> None:
        """What the link's own log holds goes to its writer (links with none have nothing to do)."""

    def keep_logs_off_loop_cores(self) -> None:
        """The link's log writer process, if any, off the loop's pinned cores."""

    # --- common ---------------------------------------------------------------------------
    def recv(self, timeout_s: float):
        """The next item, or None (timeout, or the link is down and waiting to reopen)."""
        if not self.connected and not self._try_open():
            return None
        try:
            return self._read(timeout_s)
        except TransportError as exc:
            self._failed(f"read: {exc}")
            return None

    def close(self) -> None:
        self._close_quietly()

    def _try_open(self) -> bool:
        now = time.monotonic()
        if now < self._retry_at:
            time.sleep(min(0.01, self._retry_at - now))
            return False
        try:
            self._open()
        except TransportError as exc:
            self._failed(f"open {self.what}: {exc}")
            return False
        if self._retry_at:
            self.health.event("reconnects")
        self.connected, self._backoff_s = True, self.min_s
        self.opens += 1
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
        except TransportError:  # closing a failed port may fail again; nothing to do
            pass
