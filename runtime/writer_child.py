"""A log written by a child process of its own, fed through a pipe: the runtime's side of ``log.mcap`` and
``log.can_log`` (``runtime/mcap_stream.py``, ``runtime/can_log_stream.py``).

The formatting libraries (mcap's writer, python-can's log writers) are pure Python, ≈ 10–15 µs a message; on a
thread of the runtime they held the GIL the 500 Hz loop needs, and the loop missed deadlines while they formatted
(45 → 358 misses in 2 minutes). So a child process (niced, never SCHED_FIFO, kept off the loop's pinned cores)
formats, and this side only copies bytes: the caller hands over whole batches, a sender thread writes them down
the child's stdin (a pipe write releases the GIL).

Memory is bounded: when the child falls behind (a replay faster than real time, a slow disk) and ``backlog``
batches wait, further ones are left out of the log and counted (``dropped``), never out of the run. A child that
fails (disk full, …) ends its log only (``error``: the loop counts it as log_error); the run goes on. ``cpu_s``:
the child's CPU, known after ``close``, for the run's summary (it is not in the loop process's own CPU clock).

The child's side: ``frame`` / ``read_frame`` (a 1-byte kind and a little-endian uint32 length before each
payload), ``step_aside`` (SIGINT and SIGTERM ignored: a Ctrl-C or a service stop reaches the whole process group,
and the child must outlive the runtime's last batches; the input's end without the END frame — the runtime was
killed — still ends the log complete).
"""

from __future__ import annotations

import os
import queue
import resource
import signal
import struct
import subprocess
import threading
import time
from typing import BinaryIO

from imuedge.core.errors import ConfigError
from imuedge.core.python_command import python_module

FRAME_HEAD = struct.Struct("<cI")
END = b"E"
NICE = 10  # below the loop: on a shared core the loop's step comes first
CLOSE_TIMEOUT_S = 60.0  # the child writes at most the backlog after the end frame


def frame(kind: bytes, payload: bytes) -> bytes:
    return FRAME_HEAD.pack(kind, len(payload)) + payload


def read_frame(stream: BinaryIO) -> tuple[bytes, bytes] | None:
    """The next frame, or None at the end of input (a frame cut short is the end too)."""
    head = stream.read(FRAME_HEAD.size)
    if len(head) < FRAME_HEAD.size:
        return None
    kind, length = FRAME_HEAD.unpack(head)
    payload = stream.read(length)
    return (kind, payload) if len(payload) == length else None


def step_aside() -> None:
    """The child's start: deaf to the group's signals, never real-time, niced below the loop."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))  # never the loop's SCHED_FIFO, if it had it
    except (AttributeError, OSError):
        pass
    try:
        os.nice(NICE)
    except OSError:
        pass


class WriterChild:
    """``python -m module *args`` fed with frames; ``what`` names the log in errors (``log.mcap``)."""

    def __init__(self, what: str, module: str, args: list[str], first_frame: bytes, backlog: int,
                 pass_fds: tuple[int, ...] = ()):
        self.what = what
        try:
            self._child = subprocess.Popen([*python_module(module), *args], stdin=subprocess.PIPE,
                                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, pass_fds=pass_fds)
        except OSError as exc:
            raise ConfigError(f"{what}: cannot start its writer process ({exc})") from None
        self._queue: queue.Queue = queue.Queue(maxsize=backlog)
        self._queue.put(first_frame)
        self.dropped = 0  # units (rows, frames) left out because the child fell behind by the whole backlog
        self.error: BaseException | None = None
        self.cpu_s: float | None = None
        self._thread = threading.Thread(target=self._send, name=f"imuedge-{module.rsplit('.', 1)[-1]}", daemon=True)
        self._thread.start()

    def put(self, item: bytes, units: int) -> None:
        """One frame for the child (never blocks: beyond the backlog its ``units`` are counted as dropped)."""
        if self.error is not None:
            return
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self.dropped += units

    def keep_off_loop_cores(self) -> None:
        """Move the writer off the cores the loop is pinned to (``realtime.cpu``, or a pin from outside such as
        ``taskset``; the child inherited it), onto the others where there are any."""
        try:
            others = set(range(os.cpu_count() or 1)) - os.sched_getaffinity(0)
            if others:
                os.sched_setaffinity(self._child.pid, others)
        except (AttributeError, OSError):  # not Linux, a cpuset without those cores, the child gone: left where it is
            pass

    def close(self, timeout_s: float | None = None) -> None:
        """Send what is queued and the end, wait for the child to finish its log (complete after this). A child
        that does not finish within the timeout (a stalled disk) is killed: the run's exit never hangs on it."""
        timeout_s = CLOSE_TIMEOUT_S if timeout_s is None else timeout_s
        deadline = time.monotonic() + timeout_s
        if self._thread.is_alive():
            try:
                self._queue.put(None, timeout=timeout_s)
            except queue.Full:
                pass
            self._thread.join(timeout=max(0.0, deadline - time.monotonic()))
        if self._thread.is_alive():  # blocked on a pipe the child no longer reads (it holds the pipe's lock)
            self._give_up(timeout_s)  # the write fails now, the thread drains the queue …
            try:
                self._queue.put(None, timeout=5.0)  # … and ends at this, if the first end did not fit
            except queue.Full:
                pass
            self._thread.join(timeout=10.0)
        self._close_pipe()
        before = _children_cpu_s()  # only this child is reaped in between: its CPU alone
        try:
            status = self._child.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            status = self._give_up(timeout_s)
        self.cpu_s = _children_cpu_s() - before
        if status != 0:
            self._fail(self._child_error(status))
        self._child.stderr.close()

    # --- the sender thread ------------------------------------------------------------------
    def _send(self) -> None:
        pipe = self._child.stdin
        while (item := self._queue.get()) is not None:
            if self.error is not None:
                continue  # drain: the log has ended
            try:
                pipe.write(item)
                pipe.flush()
            except (OSError, ValueError):  # the child has gone: its last words say why
                self._fail(self._child_gone())
        if self.error is None:
            try:
                pipe.write(frame(END, b""))
                pipe.flush()
            except (OSError, ValueError):
                self._fail(self._child_gone())

    def _close_pipe(self) -> None:
        try:
            self._child.stdin.close()
        except OSError:  # a broken pipe's last flush: the child's status says why
            pass

    def _give_up(self, timeout_s: float) -> int:
        self._fail(f"the writer did not finish within {timeout_s:.0f} s: killed")
        self._child.kill()
        return self._child.wait()

    def _fail(self, why: str) -> None:
        if self.error is None:
            self.error = OSError(f"{self.what}: {why}")

    def _child_gone(self) -> str:
        try:
            return self._child_error(self._child.wait(timeout=5.0))
        except subprocess.TimeoutExpired:
            return "the writer process stopped reading"

    def _child_error(self, status: int) -> str:
        said = self._child.stderr.read().decode(errors="replace").strip().splitlines()
        return said[-1] if said else f"the writer process exited with status {status}"  # a traceback's last line


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime
