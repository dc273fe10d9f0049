"""Classic CAN data frames as Lawicel slcan lines (``t<id:3><dlc><data>\\r``, ``T<id:8><dlc><data>\\r``): the one
formatter both ends use — the runtime's fast slcan host writing its outputs, the simulated adapter
forwarding the bus to the host. Parsing stays with each end (the host checks lines before python-can's parser)."""

from __future__ import annotations

from functools import lru_cache


@lru_cache(maxsize=256)
def _head(frame_id: int, length: int, extended: bool) -> str:
    """``t<id><dlc>``, formatted once per (id, length): a sample's three output frames reuse theirs."""
    return f"T{frame_id:08X}{length:d}" if extended else f"t{frame_id:03X}{length:d}"


def slcan_data_line(frame_id: int, data: bytes, extended: bool = False) -> str:
    return _head(frame_id, len(data), extended) + data.hex().upper() + "\r"
