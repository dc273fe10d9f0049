"""A JSON status file that a watchdog, a telemetry bridge or a person on the vehicle can read while
``imuedge run`` runs (``log.status``): the health counters, samples recorded, resident set and latency,
rewritten every ``log.status_every_s`` and once at exit.

Written by a thread of its own, atomically (temporary name, fsync, rename), so the loop never waits on the
disk and a reader never sees half a file. Every write says who and when (``pid``, ``updated_unix_s``,
``every_s``): a file still "running" whose pid is gone, or older than a few periods, is a run that was killed —
a SIGKILL leaves no chance to say so, the reader can tell. The file is padded to ``STATUS_BYTES``, so on a full
disk (where the temporary file cannot be made) it is rewritten in place in the blocks it already has: the status
stays current when the disk is what failed. A write that fails anyway is counted as log_error and tried again next
period; navigation goes on.
"""

from __future__ import annotations

import errno
import json
import os
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from imuedge.core.atomic_files import write_text_atomic
from imuedge.core.errors import ConfigError

STATUS_BYTES = 8192  # the file's size, padded with spaces (valid JSON): room to rewrite it in place on a full disk
_DISK_FULL = (errno.ENOSPC, errno.EDQUOT)


class StatusFile:
    def __init__(self, path: str | Path, every_s: float, snapshot: Callable[[], dict[str, Any]], on_error):
        self.path, self.every_s = Path(path), every_s
        self._snapshot, self._on_error = snapshot, on_error
        self._stopped = threading.Event()
        try:  # an unwritable path is an error at start-up, not a silent nothing for the whole run
            write_text_atomic(self.path, self._text({"state": "starting"}))
        except OSError as exc:
            raise ConfigError(f"log.status: cannot write {self.path} ({exc.strerror or exc})") from None
        self._thread = threading.Thread(target=self._run, name="imuedge-status", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        while not self._stopped.wait(self.every_s):
            self.write("running")

    def _text(self, content: dict[str, Any]) -> str:
        text = json.dumps({**content, "pid": os.getpid(), "updated_unix_s": round(time.time(), 3), "every_s": self.every_s})
        return text.ljust(STATUS_BYTES)

    def write(self, state: str) -> None:
        try:
            text = self._text({"state": state, **self._snapshot()})
            try:
                write_text_atomic(self.path, text)
            except OSError as exc:
                if exc.errno not in _DISK_FULL:
                    raise
                self._rewrite_in_place(text)
        except Exception as exc:  # noqa: BLE001 — counted (log_error); the next period tries again
            self._on_error(exc)

    def _rewrite_in_place(self, text: str) -> None:
        """The disk is full: the file's own blocks take the new status (a reader may see it mid-write for a moment)."""
        with open(self.path, "r+", encoding="utf-8") as f:
            f.write(text)
            f.truncate()
            f.flush()
            os.fsync(f.fileno())

    def stop(self, final: dict[str, Any] | None = None) -> None:
        """Stop the thread and write the final state (the run's summary)."""
        self._stopped.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self._snapshot = (lambda: final) if final is not None else self._snapshot
        self.write("finished")
