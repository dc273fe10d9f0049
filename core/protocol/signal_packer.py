"""Packing and unpacking one DBC message's signals with integer shifts, for the per-frame path.

cantools reads the DBC and stays the reference; its ``encode``/``decode`` are general (dicts in, name checks,
bitstruct formats, choices) and cost 10–20 µs a frame here, with three output frames and two input frames a
sample at 500 Hz. Every signal of ``imuedge.dbc`` is little-endian with a linear scale, which this does
with the same arithmetic as cantools (raw = round((value − offset) / scale); value = raw · scale + offset;
two's complement for signed signals) — tests/test_wire_protocols.py checks it equals cantools bit for bit.
A message with a big-endian, float or multiplexed signal is refused at construction (use cantools for it).
"""

from __future__ import annotations

from collections.abc import Sequence

from imuedge.core.errors import ProtocolError


class SignalPacker:
    def __init__(self, message, order: Sequence[str] | None = None):
        """``order``: the signal names in the order ``encode`` takes values (default: the DBC's)."""
        signals = {s.name: s for s in message.signals}
        order = list(order) if order is not None else list(signals)
        if sorted(order) != sorted(signals):
            raise ProtocolError(f"{message.name}: signals {sorted(signals)}, packer given {order}")
        for s in signals.values():
            if s.byte_order != "little_endian" or s.is_float or s.is_multiplexer or s.multiplexer_ids:
                raise ProtocolError(f"{message.name}.{s.name}: only little-endian linear integer signals are packed here")
        self.name, self.length, self.names = message.name, message.length, order
        self._fields = [(signals[n].start, signals[n].length, (1 << signals[n].length) - 1, float(signals[n].scale),
                         float(signals[n].offset), signals[n].is_signed) for n in order]

    def encode(self, values: Sequence[float]) -> bytes:
        """The frame's bytes for ``values`` in ``names`` order (already within range: raw values are masked)."""
        word = 0
        for (start, _, mask, scale, offset, _), value in zip(self._fields, values):
            word |= (round((value - offset) / scale) & mask) << start
        return word.to_bytes(self.length, "little")

    def decode(self, data: bytes) -> dict[str, float]:
        word = int.from_bytes(data, "little")
        out = {}
        for name, (start, length, mask, scale, offset, signed) in zip(self.names, self._fields):
            raw = (word >> start) & mask
            if signed and raw >> (length - 1):
                raw -= 1 << length
            out[name] = raw * scale + offset
        return out
