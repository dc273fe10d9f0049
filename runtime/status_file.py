"""A JSON status file that a watchdog, a telemetry bridge or a person on the vehicle can read while
``imuedge run`` runs (``log.status``): the health counters, samples recorded, resident set and latency,
rewritten every ``log.status_every_s`` and once at exit.

Written by a thread of its own, atomically (temporary name, fsync, rename), so the loop never waits on the
disk and a reader never sees half a file; after a crash or a SIGKILL it holds the counts of at most one
period ago. A write that fails is counted as log_error and tried again next period; navigation goes on.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from imuedge.core.atomic_files import write_text_atomic
from imuedge.core.errors import ConfigError


class StatusFile:
    def __init__(self, path: str | Path, every_s: float, snapshot: Callable[[], dict[str, Any]], on_error):
        self.path, self.every_s = Path(path), every_s
        self._snapshot, self._on_error = snapshot, on_error
        self._stopped = threading.Event()
        try:  # an unwritable path is an error at start-up, not a silent nothing for the whole run
            write_text_atomic(self.path, json.dumps({"state": "starting"}))
        except OSError as exc:
            raise ConfigError(f"log.status: cannot write {self.path} ({exc.strerror or exc})") from None
        self._thread = threading.Thread(target=self._run, name="imuedge-status", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        while not self._stopped.wait(self.every_s):
            self.write("running")

    def write(self, state: str) -> None:
        try:
            write_text_atomic(self.path, json.dumps({"state": state, **self._snapshot()}))
        except Exception as exc:  # noqa: BLE001 — counted (log_error); the next period tries again
            self._on_error(exc)

    def stop(self, final: dict[str, Any] | None = None) -> None:
        """Stop the thread and write the final state (the run's summary)."""
        self._stopped.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self._snapshot = (lambda: final) if final is not None else self._snapshot
        self.write("finished")
