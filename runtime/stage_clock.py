"""Where the loop's time goes, per sample: a few integer adds per stage, always on.

Each stage of the per-frame path adds its ``perf_counter_ns`` span to one slot: decode (frame to sample,
pairing and sequencing included), the live model step, attitude and position (the filter, navigation, DPI
composition), the recording row, encoding and sending the outputs. None of them blocks, so a span is the
CPU the stage used. What the loop used beyond their sum — reading and parsing frames off the port, the
health frame, the loop itself — is reported as ``read_parse_and_loop``, from the process CPU clock over
the run. Cost: two clock reads (vDSO, ~40 ns each) and an add per stage, about 0.5 µs a sample.
"""

from __future__ import annotations

STAGES = ("decode", "model_step", "attitude_position", "record", "encode_send")
DECODE, MODEL_STEP, ATTITUDE_POSITION, RECORD, ENCODE_SEND = range(len(STAGES))


class StageClock:
    def __init__(self):
        self.ns = [0] * len(STAGES)

    def add(self, stage: int, ns: int) -> None:
        self.ns[stage] += ns

    def summary(self, samples: int, loop_cpu_s: float | None) -> dict[str, float] | None:
        """µs per sample of each stage, and of the rest of the loop's CPU (None before the first sample)."""
        if samples <= 0:
            return None
        out = {name: ns / 1e3 / samples for name, ns in zip(STAGES, self.ns)}
        if loop_cpu_s is not None:
            out["read_parse_and_loop"] = max(0.0, loop_cpu_s * 1e6 / samples - sum(out.values()))
            out["total"] = loop_cpu_s * 1e6 / samples
        return out
