"""A pseudo-terminal pair whose slave end is reachable at a fixed path (a symlink), so the runtime opens
``/tmp/imuedge-slcan`` as it would open ``/dev/ttyACM0``. The node keeps the slave open too, so the
master never sees a hang-up while the runtime reconnects."""

from __future__ import annotations

import fcntl
import os
import termios
import time
import tty
from pathlib import Path

from imuedge.core.errors import TransportError

STALLED_AFTER_S = 5.0  # a reader that takes nothing for this long has gone away


class PtyLink:
    def __init__(self, link_path: str | Path):
        self.master_fd, self._slave_fd = os.openpty()
        tty.setraw(self._slave_fd)  # no echo, no line editing: bytes pass as they are
        self.slave_name = os.ttyname(self._slave_fd)
        self.link_path = Path(link_path)
        if self.link_path.is_symlink() or self.link_path.exists():
            self.link_path.unlink()
        self.link_path.symlink_to(self.slave_name)
        os.set_blocking(self.master_fd, False)

    def write(self, data: bytes, block: bool = True) -> bool:
        """Write all of ``data``; with ``block=False`` give up (False) when the reader's buffer is full."""
        view = memoryview(data)
        stalled_since = None
        while view:
            try:
                written = os.write(self.master_fd, view)
            except BlockingIOError:  # the reader is not keeping up: wait for it, as a UART with flow control would
                if not block and len(view) == len(data):
                    return False
                stalled_since = stalled_since or time.monotonic()
                if time.monotonic() - stalled_since > STALLED_AFTER_S:
                    raise TransportError(f"{self.link_path}: nobody has read for {STALLED_AFTER_S} s") from None
                time.sleep(0.0002)
                continue
            view = view[written:]
            stalled_since = None
        return True

    def waiting_at_reader(self) -> int:
        """Bytes written and not yet read by the runtime: the pty hands a write over in pieces, so a reader that
        must see a write whole waits until this reaches its length."""
        return int.from_bytes(fcntl.ioctl(self._slave_fd, termios.FIONREAD, b"\0\0\0\0"), "little")

    def read_available(self) -> bytes:
        try:
            return os.read(self.master_fd, 65536)
        except (BlockingIOError, OSError):
            return b""

    def close(self) -> None:
        for fd in (self.master_fd, self._slave_fd):
            try:
                os.close(fd)
            except OSError:
                pass
        if self.link_path.is_symlink():
            self.link_path.unlink()
