"""Placing samples that carry neither a counter nor a clock (J1939 ARI/ACCS) from their arrival times alone.

USB-CAN adapters and busy hosts deliver frames in bursts: nothing for a while, then several samples at
once. Counting such a pause as lost samples (arrival gap / period) makes phantom losses, held-filled
fakes, and then a timeline ahead of the sensor's. Instead: the sensor samples on a grid t0 + k·T, and a
frame can arrive late but never before it was sampled. Every sample is taken as the next one (k + 1) and
its lateness against the grid is tracked:
- a sample arriving before its grid time shows the grid was late: the origin snaps back to it;
- once per window (of arrival time) the lowest lateness seen is the verdict: a burst drains back to zero
  lateness within the window, lost samples do not — they leave every later sample a whole number of
  periods late. So ≥ half a period of lowest lateness is round(lateness / T) lost samples — once the next
  window shows the same lateness (within half a period): a backlog longer than a window that the reader drains
  slowly (a first model step, a slow disk; the loop takes its samples a few ms apart, not all at once) leaves a
  whole window late too, but less late in the next. Lost samples are placed at the sample that closes the
  confirming window (at most three windows after the loss; counted like any other loss). Below half a period
  it is host/sensor clock drift, and the origin follows it.
"""

from __future__ import annotations

import math

# Longer than the backlog a stalled host drains in one go (a rest catch-up, a slow disk), short enough that
# a loss is placed within 1.5 s (three windows) of where it happened.
WINDOW_S = 0.5


class ArrivalSchedule:
    def __init__(self, period_s: float, window_s: float = WINDOW_S):
        self.period_s = period_s
        self.window_s = window_s
        self.reset()

    def reset(self) -> None:
        self._origin_s: float | None = None
        self._k = 0
        self._window_start_s = 0.0
        self._window_lowest_s = math.inf
        self._unconfirmed_lateness_s = math.nan  # a window's lowest lateness that showed samples lost, until the next

    def place(self, arrival_s: float) -> int:
        """Periods since the last sample: 1, or 1 + n where a window has shown n samples lost."""
        if self._origin_s is None:
            self._origin_s, self._k = arrival_s, 0
            self._open_window(arrival_s)
            return 1
        self._k += 1
        lateness_s = arrival_s - (self._origin_s + self._k * self.period_s)
        if lateness_s < 0.0:  # before its grid time: the grid was late
            self._origin_s += lateness_s
            lateness_s = 0.0
        self._window_lowest_s = min(self._window_lowest_s, lateness_s)
        if arrival_s - self._window_start_s < self.window_s:
            return 1
        lowest_s = self._window_lowest_s
        lost = round(lowest_s / self.period_s)
        if lost and not abs(lowest_s - self._unconfirmed_lateness_s) < self.period_s / 2:
            self._unconfirmed_lateness_s = lowest_s  # lost samples, or a backlog still draining: the next window says
            self._open_window(arrival_s)
            return 1
        self._unconfirmed_lateness_s = math.nan
        self._k += lost
        self._origin_s += lowest_s - lost * self.period_s  # what is left is drift
        self._open_window(arrival_s)
        return 1 + lost

    def _open_window(self, arrival_s: float) -> None:
        self._window_start_s, self._window_lowest_s = arrival_s, math.inf
