"""The USB-CAN adapter end of an slcan link: CAN frames ↔ the Lawicel ASCII lines python-can's ``slcan``
interface speaks (``t<id:3><dlc><data>\\r``, ``T<id:8><dlc><data>\\r``).

Written here rather than taken from python-can because python-can implements the *host* side of
slcan; this is the firmware side, which must also wait for the host's ``O`` (open channel) command
before it forwards bus traffic, as an adapter does.
"""

from __future__ import annotations

import time

import can

from imuedge.core.protocol.slcan_lines import slcan_data_line
from imuedge.firmware_sim.pty_link import PtyLink


def slcan_line(msg: can.Message) -> bytes:
    return slcan_data_line(msg.arbitration_id, bytes(msg.data[:msg.dlc]), msg.is_extended_id).encode()


def parse_slcan_line(line: str) -> can.Message | None:
    if line[:1] == "t" and len(line) >= 5:
        dlc = int(line[4])
        return can.Message(arbitration_id=int(line[1:4], 16), data=bytes.fromhex(line[5:5 + 2 * dlc]), is_extended_id=False)
    if line[:1] == "T" and len(line) >= 10:
        dlc = int(line[9])
        return can.Message(arbitration_id=int(line[1:9], 16), data=bytes.fromhex(line[10:10 + 2 * dlc]), is_extended_id=True)
    return None


class SlcanAdapter:
    def __init__(self, link_path):
        self.link = PtyLink(link_path)
        self._buffer = b""
        self.is_open = False
        self.received: list[can.Message] = []  # frames the host sent onto the bus (the runtime's outputs)

    def poll(self) -> None:
        """Read what the host wrote: commands and frames."""
        self._buffer += self.link.read_available()
        *lines, self._buffer = self._buffer.split(b"\r")
        for raw in lines:
            line = raw.decode(errors="replace")
            if line in ("O", "L"):
                self.is_open = True
            elif line == "C":
                self.is_open = False
            else:
                msg = parse_slcan_line(line)
                if msg is not None:
                    self.received.append(msg)

    def wait_open(self, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.poll()
            if self.is_open:
                return True
            time.sleep(0.005)
        return False

    def send(self, msg: can.Message, block: bool = True) -> bool:
        """Forward a bus frame to the host; ``block=False`` drops it when the host is not reading (overflow)."""
        return self.link.write(slcan_line(msg), block)

    def send_raw(self, data: bytes) -> None:
        self.link.write(data)

    def close(self) -> None:
        self.link.close()
