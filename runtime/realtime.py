"""The loop's real-time options (``realtime:`` in the runtime config), each one optional; ``imuedge bench`` runs the
loop with them off and on, side by side:

- ``cpu``: pin the process to one core (give it one the kernel keeps free: ``isolcpus=``/``nohz_full=``);
- ``fifo_priority``: SCHED_FIFO at this priority (1–99), so the autopilot's and the logger's threads do not
  preempt a step (needs CAP_SYS_NICE or root, or an rtprio limit in /etc/security/limits.conf);
- ``lock_memory``: mlockall(current and future), so no page of the loop is ever paged out (CAP_IPC_LOCK or
  a memlock limit);
- ``busy_poll_us``: from this long before the next sample is due until it arrives (or as long again after),
  the loop polls the port instead of sleeping in the kernel: the core stays out of deep idle and the
  step's code and data stay in its caches (a step after one period asleep cost 3–5× one back to back).
  Costs about busy_poll_us per sample period of one core.

An option the process may not use (unprivileged, unsupported platform) is a warning naming it, and the loop
runs without it. Nothing here runs per frame except ``FrameWaiter.wait`` (no allocation, no syscall but the
poll itself).
"""

from __future__ import annotations

import ctypes
import logging
import os
import select
import time
from dataclasses import dataclass
from typing import Optional

from imuedge.core.config import check_number
from imuedge.core.errors import ConfigError

log = logging.getLogger("imuedge.runtime")

_MCL_CURRENT, _MCL_FUTURE = 1, 2  # <sys/mman.h> on Linux


@dataclass
class RealtimeConfig:
    cpu: Optional[int] = None
    fifo_priority: Optional[int] = None
    lock_memory: bool = False
    busy_poll_us: float = 0.0

    def __post_init__(self):
        if self.cpu is not None and (isinstance(self.cpu, bool) or not isinstance(self.cpu, int) or self.cpu < 0):
            raise ConfigError(f"realtime.cpu: {self.cpu!r}, expected a CPU number ≥ 0")
        if self.fifo_priority is not None and not (isinstance(self.fifo_priority, int) and 1 <= self.fifo_priority <= 99):
            raise ConfigError(f"realtime.fifo_priority: {self.fifo_priority!r}, expected an integer 1–99 (SCHED_FIFO)")
        check_number("realtime.busy_poll_us", self.busy_poll_us, 0.0, above=False, high=1e6, allow_none=False)


def apply_realtime_options(cfg: RealtimeConfig) -> dict[str, str]:
    """Apply what can be applied; {option: "on" | why not} (each refusal also logged as a warning)."""
    result: dict[str, str] = {}
    if cfg.cpu is not None:
        result["cpu"] = _try("cpu", lambda: os.sched_setaffinity(0, {cfg.cpu}))
    if cfg.fifo_priority is not None:
        result["fifo_priority"] = _try("fifo_priority", lambda: os.sched_setscheduler(
            0, os.SCHED_FIFO, os.sched_param(cfg.fifo_priority)))
    if cfg.lock_memory:
        result["lock_memory"] = _try("lock_memory", _mlockall)
    if cfg.busy_poll_us:
        result["busy_poll_us"] = f"{cfg.busy_poll_us:g}"
    return result


def _try(option: str, action) -> str:
    try:
        action()
        return "on"
    except (OSError, AttributeError, ValueError) as exc:
        reason = f"{type(exc).__name__}: {exc}"
        log.warning("realtime.%s not applied (%s); the loop runs without it", option, reason)
        return f"not applied: {reason}"


def _mlockall() -> None:
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
        errno = ctypes.get_errno()
        raise OSError(errno, os.strerror(errno))


class FrameWaiter:
    """Waits for the port to have data: asleep in the kernel until ``busy_poll_s`` before the next sample is
    due, then polling it without sleeping. For links that expose a file descriptor (slcan, socketcan,
    serial); anything else, or ``busy_poll_s`` 0, is a plain blocking read by the loop."""

    def __init__(self, fd: int, busy_poll_s: float):
        self.busy_poll_s = busy_poll_s
        self._poll = select.epoll()
        self._poll.register(fd, select.EPOLLIN)
        self.next_due_s = None  # perf_counter time the next sample is due (set by the loop at each sample)

    def wait(self, timeout_s: float) -> bool:
        """True as soon as the port is readable; False after ``timeout_s`` (or a late sample's spin) without."""
        now = time.perf_counter()
        due = self.next_due_s
        if due is None:
            return bool(self._poll.poll(timeout_s))
        spin_from = due - self.busy_poll_s
        if now < spin_from:
            if self._poll.poll(min(timeout_s, spin_from - now)):
                return True
            if time.perf_counter() < spin_from:  # woken by the timeout, not by the time to spin
                return False
        spin_until = due + self.busy_poll_s
        while time.perf_counter() < spin_until:
            if self._poll.poll(0):
                return True
        self.next_due_s = None  # late: sleep until it comes
        return False

    def close(self) -> None:
        self._poll.close()
