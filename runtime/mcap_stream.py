"""The run as MCAP (``log.mcap``), written by a process of its own from the recorder's chunks.

mcap's writer is pure Python; on a thread of the runtime it held the GIL the 500 Hz loop needs, and the loop
missed deadlines while it formatted (45 → 358 misses in 2 minutes). So the formatting runs in
``runtime/mcap_writer_process.py``, a child process (niced, never SCHED_FIFO, kept off the loop's pinned
cores), and this side only copies bytes: the recorder's writer hands over each chunk the journal holds, a
sender thread writes it down the child's stdin (a pipe write releases the GIL).

Memory is bounded: when the child falls behind (a replay faster than real time, a slow disk) and
``BACKLOG_CHUNKS`` chunks wait, further chunks are left out of the MCAP and counted (``dropped_rows``), never
out of the journal. The MCAP file is opened here, before the run (an unwritable path is an error at start-up)
and handed to the child as an open descriptor. A child that fails (disk full, …) ends the MCAP only
(``error``: the loop counts it as log_error); the journal and the run go on. ``cpu_s``: the child's CPU,
known after ``close``, for the run's summary (it is not in the loop process's own CPU clock).
"""

from __future__ import annotations

import json
import os
import queue
import resource
import subprocess
import threading
import time
from pathlib import Path

import numpy as np

from imuedge.core.errors import ConfigError
from imuedge.core.python_command import python_module
from imuedge.runtime.mcap_writer_process import END, HEADER, HEALTH, ROWS, frame

# chunks waiting for the child before further ones are left out: 32 s of samples (≤ 3 MB at 500 Hz), more than the
# longest rest window, whose catch-up hands every chunk of it over at once
BACKLOG_CHUNKS = 32
CLOSE_TIMEOUT_S = 60.0  # the child writes at most the backlog and the summary after the end frame


class McapStream:
    def __init__(self, path: str | Path, period_s: float, columns: dict[str, slice], start_ns: int):
        try:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            out_fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        except OSError as exc:
            raise ConfigError(f"log.mcap: cannot write {path} ({exc.strerror or exc})") from None
        try:
            self._child = subprocess.Popen([*python_module("imuedge.runtime.mcap_writer_process"), str(out_fd)],
                                           stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                           pass_fds=(out_fd,))
        except OSError as exc:
            raise ConfigError(f"log.mcap: cannot start the MCAP writer process ({exc})") from None
        finally:
            os.close(out_fd)  # the child holds it now
        self._children_cpu_before = _children_cpu_s()
        width = max(s.stop for s in columns.values())
        header = {"period_s": period_s, "start_ns": start_ns, "row_width": width,
                  "columns": {k: [s.start, s.stop] for k, s in columns.items()}}
        self._queue: queue.Queue = queue.Queue(maxsize=BACKLOG_CHUNKS)
        self._queue.put(frame(HEADER, json.dumps(header).encode()))
        self.dropped_rows = 0
        self.error: BaseException | None = None
        self.cpu_s: float | None = None
        self._thread = threading.Thread(target=self._send, name="imuedge-mcap-sender", daemon=True)
        self._thread.start()

    # --- the recorder's and the loop's side ---------------------------------------------------
    def add_chunk(self, rows: np.ndarray) -> None:
        """Rows the journal holds now, as bytes (the caller's buffer is free again when this returns)."""
        self._put(frame(ROWS, np.ascontiguousarray(rows, "<f8").tobytes()), len(rows))

    def add_health(self, mode: str, counts: dict[str, int]) -> None:
        self._put(frame(HEALTH, json.dumps({"stamp_ns": time.time_ns(), "mode": mode, "counts": counts}).encode()), 0)

    def keep_off_loop_cores(self) -> None:
        """Move the writer off the cores the loop is pinned to (``realtime.cpu``, or a pin from outside such as
        ``taskset``; the child inherited it), onto the others where there are any."""
        try:
            others = set(range(os.cpu_count() or 1)) - os.sched_getaffinity(0)
            if others:
                os.sched_setaffinity(self._child.pid, others)
        except (AttributeError, OSError):  # not Linux, a cpuset without those cores, the child gone: left where it is
            pass

    def _put(self, item: bytes, rows: int) -> None:
        if self.error is not None:
            return
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self.dropped_rows += rows

    def close(self) -> None:
        """Send what is queued and the end, wait for the child to finish the MCAP (complete after this). A child
        that does not finish within CLOSE_TIMEOUT_S (a stalled disk) is killed: the run's exit never hangs on it."""
        deadline = time.monotonic() + CLOSE_TIMEOUT_S
        if self._thread.is_alive():
            try:
                self._queue.put(None, timeout=CLOSE_TIMEOUT_S)
            except queue.Full:
                pass
            self._thread.join(timeout=max(0.0, deadline - time.monotonic()))
        if self._thread.is_alive():  # blocked on a pipe the child no longer reads (it holds the pipe's lock)
            self._give_up()  # the write fails now, the thread drains the queue …
            try:
                self._queue.put(None, timeout=5.0)  # … and ends at this, if the first end did not fit
            except queue.Full:
                pass
            self._thread.join(timeout=10.0)
        self._close_pipe()
        try:
            status = self._child.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            status = self._give_up()
        self.cpu_s = _children_cpu_s() - self._children_cpu_before
        if status != 0:
            self._fail(self._child_error(status))
        self._child.stderr.close()

    # --- the sender thread ------------------------------------------------------------------
    def _send(self) -> None:
        pipe = self._child.stdin
        while (item := self._queue.get()) is not None:
            if self.error is not None:
                continue  # drain: the MCAP has ended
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

    def _give_up(self) -> int:
        self._fail(f"the MCAP writer did not finish within {CLOSE_TIMEOUT_S:.0f} s: killed")
        self._child.kill()
        return self._child.wait()

    def _fail(self, why: str) -> None:
        if self.error is None:
            self.error = OSError(f"log.mcap: {why}")

    def _child_gone(self) -> str:
        try:
            return self._child_error(self._child.wait(timeout=5.0))
        except subprocess.TimeoutExpired:
            return "the MCAP writer process stopped reading"

    def _child_error(self, status: int) -> str:
        said = self._child.stderr.read().decode(errors="replace").strip().splitlines()
        return said[-1] if said else f"the MCAP writer process exited with status {status}"  # a traceback's last line


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime
