"""What the runtime counts: every fault kind, the mode, and a log line that does not flood.

Fault codes match ``VAL_ 528 last_fault`` in protocol/imuedge.dbc, so the health frame's
``last_fault`` reads the same on the bus, in the log and here.
"""

from __future__ import annotations

import errno
import logging
from collections.abc import Callable

FAULT_CODES = {"unknown_id": 1, "bad_dlc": 2, "lost_samples": 3, "duplicate": 4, "out_of_order": 5, "time_jump": 6,
               "non_finite": 7, "saturated": 8, "missing_half": 9, "bus_error": 10, "stale": 11, "step_failed": 12,
               "deadline_miss": 13, "state_reset": 14, "tx_overflow": 15,
               # contained failures: an exception in one stage for one frame, counted, logged, the loop goes on
               "decode_error": 16, "estimate_error": 17, "send_error": 18, "log_error": 19,
               "output_non_finite": 20, "malformed_line": 21,
               # the start-up rest was not still: running without its calibration (mode uncalibrated)
               "rest_rejected": 22, "position_clipped": 23,
               # MAVLink: a HIGHRES_IMU of our IMU that does not mark its gyro and accel as updated
               "not_updated": 24,
               # the source's measured rate is off the model's (refused at start) or drifted during the run
               "source_rate": 25,
               # vqf9d: VQF holds the magnetometer disturbed (each onset counted; the samples as an event), or no
               # magnetometer reading came for MAG_STALE_AFTER_S (heading is then unobserved: 6D until one comes)
               "mag_disturbed": 26, "mag_stale": 27}
# Events that are counted but are not faults of the input
EVENTS = ("frames_in", "samples_ok", "samples_filled", "outputs_sent", "reconnects", "fallback_steps", "dvl_frames",
          "ignored_output_frames", "other_imu_frames", "mag_frames", "mag_disturbed_samples", "mag_stale_samples")

log = logging.getLogger("imuedge.runtime")

# what goes on after each: said in the one log line instead of a traceback an operator would read as a crash
KNOWN_OS_CONDITIONS = {errno.ENOSPC: "that log stops, navigation and the other logs go on",
                       errno.EROFS: "that log stops, navigation and the other logs go on",
                       errno.EDQUOT: "that log stops, navigation and the other logs go on",
                       errno.ENODEV: "the link reconnects when the device is back",
                       errno.ENXIO: "the link reconnects when the device is back",
                       errno.EIO: "the link reconnects when the device is back"}


class Health:
    """Counters by name, the mode, the last fault; logs the 1st, 10th, 100th … occurrence of each fault."""

    def __init__(self):
        self.counts = {name: 0 for name in (*FAULT_CODES, *EVENTS)}
        self.mode = "init"
        self.last_fault = 0
        self.last_latency_us = 0.0

    def fault(self, kind: str, amount: int = 1, detail: str | Callable[[], str] = "") -> None:
        """``detail``: text for the log line, or a function that makes it — called only when the line is
        written (a fault that can repeat on every sample must not format a message on every sample)."""
        before = self.counts[kind]
        self.counts[kind] = before + amount
        self.last_fault = FAULT_CODES[kind]
        if _crosses_power_of_ten(before, before + amount):
            text = detail() if callable(detail) else detail
            log.warning("%s: %d so far%s", kind, before + amount, f" ({text})" if text else "")

    def contained(self, kind: str, exc: BaseException) -> None:
        """An exception caught at a stage boundary of the loop: counted as ``kind``, logged at the 1st, 10th, 100th …
        occurrence (never per frame), and the loop goes on. A known condition of the machine (a disk full or
        read-only, a device gone) is one line naming it; anything else keeps its traceback (a bug to report)."""
        before = self.counts[kind]
        self.counts[kind] = before + 1
        self.last_fault = FAULT_CODES[kind]
        if not _crosses_power_of_ten(before, before + 1):
            return
        if isinstance(exc, OSError) and exc.errno in KNOWN_OS_CONDITIONS:
            where = f" ({exc.filename})" if exc.filename else ""
            log.warning("%s: %d so far, contained: %s%s — %s", kind, before + 1, exc.strerror or exc, where,
                        KNOWN_OS_CONDITIONS[exc.errno])
            return
        log.warning("%s: %d so far, contained (%s: %s)", kind, before + 1, type(exc).__name__, exc, exc_info=exc)

    def event(self, kind: str, amount: int = 1) -> None:
        self.counts[kind] += amount

    @property
    def total_faults(self) -> int:
        return sum(self.counts[k] for k in FAULT_CODES)

    def summary(self) -> dict:
        return {"mode": self.mode, **self.counts, "total_faults": self.total_faults}


def _crosses_power_of_ten(before: int, after: int) -> bool:
    threshold = 1
    while threshold <= after:
        if before < threshold <= after:
            return True
        threshold *= 10
    return False
