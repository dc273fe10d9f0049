"""Progress of a long step on stderr: what it is doing, how far, and when it should end.

One line at most every ``EVERY_S`` seconds (and at the end), so a log stays short; ``imuedge --no-progress``
switches every one off (``set_enabled``). stdout stays the command's result (a table, JSON).
"""

from __future__ import annotations

import sys
import time

EVERY_S = 5.0  # a line at least this often while work is done, never more often
_enabled = True


def set_enabled(enabled: bool) -> None:
    global _enabled
    _enabled = enabled


def enabled() -> bool:
    return _enabled


def _clock(seconds: float) -> str:
    seconds = max(0.0, seconds)
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.1f} min"


class Progress:
    """``with Progress("eval: scoring", total=12) as p: … p.advance(name)``; ``p.at(done)`` for a measure that is
    not a count (seconds of a stream)."""

    def __init__(self, what: str, total: float, unit: str = "", every_s: float = EVERY_S):
        self.what, self.total, self.unit, self.every_s = what, float(total), unit, every_s
        self.done = 0.0
        self.started = time.monotonic()
        self._last = self.started
        self._said_done = False

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        if exc[0] is None and not self._said_done:
            self._line("done", force=True)

    def advance(self, item: str = "", by: float = 1.0) -> None:
        self.done += by
        self._line(item)

    def at(self, done: float, item: str = "") -> None:
        self.done = done
        self._line(item)

    def _line(self, item: str, force: bool = False) -> None:
        now = time.monotonic()
        if not _enabled or self._said_done or (not force and now - self._last < self.every_s and self.done < self.total):
            return  # the end is said once
        self._last = now
        self._said_done = self.done >= self.total
        elapsed = now - self.started
        amount = f"{self.done:g}/{self.total:g}{self.unit}"
        if force or self.done >= self.total:
            eta = f"took {_clock(elapsed)}"
        elif self.done > 0:
            eta = f"{_clock(elapsed)} so far, about {_clock(elapsed * (self.total - self.done) / self.done)} left"
        else:
            eta = f"{_clock(elapsed)} so far"
        print(f"{self.what}: {amount} ({eta}){f' — {item}' if item else ''}", file=sys.stderr, flush=True)
