"""What to do with lost samples: hold-fill a short gap so the conv buffers keep their time base, reset
the model state after a gap longer than the model remembers (its receptive field)."""

from __future__ import annotations

FILL, RESET = "fill", "reset"


class GapPolicy:
    def __init__(self, max_fill_frames: int):
        self.max_fill_frames = max_fill_frames

    @staticmethod
    def default_max_fill_frames(receptive_field_frames: int | None, reset_after_gap_s: float, period_s: float) -> int:
        """The receptive field; where it is unbounded (a stateful LSTM), ``reset_after_gap_s`` of samples."""
        return receptive_field_frames if receptive_field_frames else int(round(reset_after_gap_s / period_s))

    def decide(self, lost_samples: int) -> str:
        return FILL if lost_samples <= self.max_fill_frames else RESET
