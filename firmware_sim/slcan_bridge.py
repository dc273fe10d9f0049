"""Two slcan adapters on one simulated CAN bus: whatever one host sends, the other receives.

This is how a replay reaches the runtime without hardware: ``python -m can.player -i slcan -c A``
on one side, ``imuedge run`` reading slcan on ``B`` on the other.
"""

from __future__ import annotations

import threading
import time

from imuedge.firmware_sim.slcan_adapter import SlcanAdapter


class SlcanBridge:
    def __init__(self, link_a, link_b, both_ways: bool = False):
        """Frames from host A reach host B; with ``both_ways`` B's reach A too (A must then read them)."""
        self.a, self.b = SlcanAdapter(link_a), SlcanAdapter(link_b)
        self.both_ways = both_ways
        self.forwarded = 0
        self.overflowed = {"a": 0, "b": 0}  # frames a host did not read in time (its adapter's buffer was full)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> SlcanBridge:
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.is_set():
            moved = 0
            for source, target, side in ((self.a, self.b, "b"), (self.b, self.a, "a")):
                source.poll()
                if side == "a" and not self.both_ways:
                    source.received.clear()
                for msg in source.received:
                    if target.is_open:
                        if target.send(msg, block=False):
                            moved += 1
                        else:
                            self.overflowed[side] += 1
                source.received.clear()
            self.forwarded += moved
            if not moved:
                time.sleep(0.0005)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.a.close()
        self.b.close()
