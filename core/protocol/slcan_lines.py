"""Classic CAN data frames as Lawicel slcan lines (``t<id:3><dlc><data>\\r``, ``T<id:8><dlc><data>\\r``): the one
formatter both ends use — the runtime's fast slcan host writing its outputs, the simulated adapter
forwarding the bus to the host. Parsing stays with each end (the host checks lines before python-can's parser)."""

from __future__ import annotations


def slcan_data_line(frame_id: int, data: bytes, extended: bool = False) -> str:
    if extended:
        return f"T{frame_id:08X}{len(data):d}{data.hex().upper()}\r"
    return f"t{frame_id:03X}{len(data):d}{data.hex().upper()}\r"
