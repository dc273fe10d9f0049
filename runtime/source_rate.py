"""The source's own sample rate, measured, against the rate the model was trained at.

A sensor at 480 Hz under a 500 Hz model is nothing a sequence can see: every stamp moves on by about one
period, the index stays contiguous, and every strapdown step integrates the wrong dt (the run's clock 4 % slow).
A 100 Hz sensor into a 285.7 Hz model looks like two lost samples in every three. So the rate is measured at
start, over the first ``window_s`` of the sensor's own clock where it sends one (CAN's 1/4-ms clock modulo 1024 ms,
MAVLink's time_usec), of arrival time where it sends none (J1939):

- the median step of the stamps is the coarse period (a lost sample, a burst or one bad stamp does not move a
  median); within the tolerance, a least-squares line of the stamps against the sample index the sequence placed
  them at (lost samples counted), fitted again without the stamps a third of a period off it, is the period (a
  fit: the stamps' quantisation averages out, ~1e-5 of the period over 2 s of CAN's 1/4-ms clock, ~1e-8 with
  MAVLink's microseconds);
- by arrival time, a frame comes after it was sampled, never before: a slow start or a stalled reader delays
  samples (then hands them over in a burst), so the span from the first to the last arrival takes the first's
  delay for the source's time (27 ms late on a 3-s window: 0.9 % fast). The least-delayed arrival of the window's
  first third and that of its last third are each within the link's least delay of their sampling time: the
  slope between the two is the period;
- off the model's rate by more than ``tolerance``: refused — the loop stops, naming both rates; a model
  trained at one rate says nothing true about samples taken at another;
- within it: that period is what the attitude and position steps integrate with and what the sequence places
  samples by, recorded in the summary (TUM-VI's "200 Hz" IMU runs at 199.37 Hz: 0.3 % of every rotation).

After the verdict each further ``drift_window_s`` is measured the same way, cheaply (its first and last stamps
and the periods between); one off the period in use by more than ``tolerance`` is counted as ``source_rate``.
Per sample: a few float operations and two stores; numpy only at the verdicts.
"""

from __future__ import annotations

import math

import numpy as np

DRIFT_WINDOW_S = 10.0
_SAME_PERIOD = 1e-9  # a fit this close to the model's period is the model's (float rounding, not the source)
_MIN_SAMPLES = 20  # fewer than this over the window (a source far slower than the model's): measured anyway


class SourceRate:
    def __init__(self, model_period_s: float, clock_modulo_s: float | None, tolerance: float, window_s: float, health):
        self.model_period_s, self.clock_modulo_s = model_period_s, clock_modulo_s
        self.tolerance, self.window_s, self.health = tolerance, window_s, health
        capacity = int(math.ceil(4 * window_s / model_period_s)) + 16  # a source up to 4x the model's rate
        self._times_s = np.zeros(capacity)
        self._index = np.zeros(capacity)  # sample periods since the first, as the sequence placed them
        self._n = 0
        self.by: str | None = None  # "sensor clock" or "arrival time"
        self.period_s: float | None = None  # the measured period, once the window is full
        self.refused: str | None = None
        self._last_raw_s = 0.0
        self._unwrapped_s = 0.0
        self._drift_start_s = 0.0
        self._drift_periods = 0

    @property
    def measured(self) -> bool:
        return self.period_s is not None

    def add(self, clock_s: float, arrival_s: float, periods: int) -> bool:
        """One accepted sample, ``periods`` after the last as the sequence placed it (``clock_s`` NaN where the sensor
        sends no clock). True when this sample completed the start-up measurement (read ``refused`` and ``period_s``)."""
        if self.by is None:
            self.by = "arrival time" if math.isnan(clock_s) else "sensor clock"
        t_s = self._unwrap(arrival_s if math.isnan(clock_s) else clock_s)
        if self.period_s is None:
            n = self._n
            self._times_s[n] = t_s
            self._index[n] = self._index[n - 1] + periods if n else 0
            self._n = n + 1
            if t_s - self._times_s[0] >= self.window_s or self._n == len(self._times_s):
                self._verdict()
                return True
            return False
        self._check_drift(t_s, periods)
        return False

    def _unwrap(self, raw_s: float) -> float:
        step_s = raw_s - self._last_raw_s
        self._last_raw_s = raw_s
        if self.clock_modulo_s and self.by == "sensor clock":
            step_s %= self.clock_modulo_s
            if step_s > self.clock_modulo_s / 2:  # a frame that came late: back in time, not a rollover ahead
                step_s -= self.clock_modulo_s
        self._unwrapped_s += step_s
        return self._unwrapped_s

    def _verdict(self) -> None:
        times_s, index = self._times_s[: self._n], self._index[: self._n]
        steps_s = np.diff(times_s)
        steps_s = steps_s[steps_s > 0]
        self._drift_start_s, self._drift_periods = float(times_s[-1]), 0
        if len(steps_s) < 2:
            self.period_s = self.model_period_s  # nothing to measure (a stalled clock): the sequence counts it
            return
        # the median step: a lost sample, a burst or one bad stamp does not move it. Off the model's period, the
        # sequence's placement (by the model's period) means nothing, and this is the measure
        coarse_s = float(np.median(steps_s))
        whole_periods = np.maximum(1, np.round(steps_s / coarse_s))
        self.period_s = float(steps_s.sum() / whole_periods.sum())  # the mean step, losses counted as whole steps
        if self.by == "arrival time":  # bursts say nothing of a step, and the first sample may have come late
            self.period_s = _lower_envelope_period(index, times_s)
        elif abs(self.period_s / self.model_period_s - 1.0) <= self.tolerance:
            self.period_s = _robust_slope(index, times_s - times_s[0], coarse_s)
        off = self.period_s / self.model_period_s - 1.0
        if abs(off) < _SAME_PERIOD:  # the model's period, up to the fit's rounding: integrated as the model's
            self.period_s, off = self.model_period_s, 0.0
        rate_off = self.model_period_s / self.period_s - 1.0  # the rate's offset, as the user reads the two rates
        if abs(rate_off) > self.tolerance or self._n < _MIN_SAMPLES:
            self.refused = (f"the source runs at {1 / self.period_s:.2f} Hz (measured by its {self.by} over "
                            f"{times_s[-1] - times_s[0]:.1f} s), the model expects {1 / self.model_period_s:.2f} Hz "
                            f"({rate_off * 100:+.1f} %, beyond source.rate_tolerance {self.tolerance:g}): run a model "
                            "trained at the source's rate, or set the sensor's output rate to the model's")

    def _check_drift(self, t_s: float, periods: int) -> None:
        self._drift_periods += periods
        span_s = t_s - self._drift_start_s
        if span_s < DRIFT_WINDOW_S:
            return
        period_s = span_s / self._drift_periods
        self._drift_start_s, self._drift_periods = t_s, 0
        if abs(period_s / self.period_s - 1.0) > self.tolerance:
            self.health.fault("source_rate", detail=lambda: f"the source ran at {1 / period_s:.2f} Hz over the last "
                                                            f"{span_s:.1f} s, {1 / self.period_s:.2f} Hz measured at start")

    def summary(self) -> dict:
        out = {"model_hz": 1.0 / self.model_period_s, "measured_by": self.by}
        if self.period_s is not None:
            out.update(measured_hz=1.0 / self.period_s, period_used_s=self.model_period_s if self.refused else self.period_s)
        if self.refused:
            out["refused"] = self.refused
        return out


def _robust_slope(periods: np.ndarray, times_s: np.ndarray, coarse_s: float) -> float:
    """The line's slope, fitted again without the stamps more than a third of a period off the first fit (one bad
    stamp in the window must not tilt the line)."""
    slope, offset = np.polyfit(periods, times_s, 1)
    for _ in range(2):  # twice: a gross outlier tilts the first line enough to hide a smaller one
        inliers = np.abs(times_s - (slope * periods + offset)) < coarse_s / 3
        if inliers.sum() < max(2, len(times_s) // 2):
            break
        slope, offset = np.polyfit(periods[inliers], times_s[inliers], 1)
    return float(slope)


def _lower_envelope_period(periods: np.ndarray, times_s: np.ndarray) -> float:
    """The period from arrival times: the slope between the least-delayed arrival of the window's first third and
    that of its last third (delay against a line of the current slope; twice, as the line picks its points)."""
    period_s = float((times_s[-1] - times_s[0]) / max(1.0, periods[-1]))  # the span: the first guess
    third = len(times_s) // 3
    if third < 1:
        return period_s
    for _ in range(2):
        delay_s = times_s - periods * period_s
        first = int(np.argmin(delay_s[:third]))
        last = len(times_s) - third + int(np.argmin(delay_s[-third:]))
        if periods[last] <= periods[first]:
            break
        period_s = float((times_s[last] - times_s[first]) / (periods[last] - periods[first]))
    return period_s
