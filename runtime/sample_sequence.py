"""Where a new IMU sample sits in the sequence: the next one, after lost ones, a duplicate, or late.

From a rolling counter and/or the sensor clock (CAN: 4-bit counter + clock modulo 1024 ms;
MAVLink: time_usec), or from arrival times where the sensor sends neither (J1939, ``ArrivalSchedule``). The placement is the
number of sample periods since the last accepted sample: 1 is the next sample, k > 1 means k − 1
were lost, 0 a duplicate, −1 an older sample arriving late.
"""

from __future__ import annotations

from imuedge.runtime.arrival_schedule import ArrivalSchedule

DUPLICATE, OUT_OF_ORDER = 0, -1
_JITTER_FRACTION = 0.3  # a sensor clock off its grid by more than this share of a period is a jump
# An absolute sensor clock (MAVLink time_usec) that disagrees with the arrival times by more than this has
# been reset (a flight-controller reboot: backwards) or jumped (forwards): the sequence resynchronises on
# it, placing the sample by its arrival time, instead of calling every later sample late or a gap of hours.
RESYNC_S = 0.5
# A modulo clock (CAN: 1024 ms) further back than this is a reset, not a late frame: a CAN bus delivers in
# order, and a reordering adapter holds back a frame or two, not 8 periods.
_LATE_LIMIT_PERIODS = 8


class SampleSequence:
    def __init__(self, period_s: float, counter_modulo: int | None, clock_modulo_s: float | None, health):
        self.period_s = period_s
        self.counter_modulo = counter_modulo
        self.clock_modulo_s = clock_modulo_s
        self.health = health
        self.arrivals = ArrivalSchedule(period_s)
        self.reset()

    def reset(self) -> None:
        self.last_counter = None
        self.last_clock_s = None
        self.last_arrival_s = None
        self.arrivals.reset()
        self.quiet_since_last = False

    def note_quiet(self) -> None:
        """The loop waited on an empty port (a read timed out): the source itself was silent for a while. Only
        then can an arrival gap longer than the clock's rollover be a silence: without it the loop was busy or
        descheduled and read a backlog, whose read times say nothing of the sensor's clock."""
        self.quiet_since_last = True

    def place(self, counter: int | None, clock_s: float | None, arrival_s: float) -> int:
        """Periods since the last accepted sample (≥ 1 accepted; DUPLICATE or OUT_OF_ORDER rejected)."""
        if clock_s is None and counter is None:
            return self.arrivals.place(arrival_s)
        if self.last_arrival_s is None:
            self._accept(counter, clock_s, arrival_s)
            return 1
        if clock_s is not None:
            periods = self._periods_from_clock(clock_s, arrival_s)
        else:
            periods = max(1, round((arrival_s - self.last_arrival_s) / self.period_s))
        if counter is not None and self.counter_modulo and periods > 0:
            periods = self._agree_with_counter(periods, counter)
        if periods <= 0:
            return periods
        self._accept(counter, clock_s, arrival_s)
        return periods

    def _periods_from_clock(self, clock_s: float, arrival_s: float) -> int:
        elapsed_s = clock_s - self.last_clock_s
        if self.clock_modulo_s:
            elapsed_s %= self.clock_modulo_s
            if elapsed_s > self.clock_modulo_s / 2:  # the clock went backwards
                elapsed_s -= self.clock_modulo_s
            # silent for longer than the clock's rollover: count the rollovers from the arrival time, but only
            # where the arrival gap exceeds the clock's by 3/4 of a rollover and the loop saw the port empty
            # meanwhile (a loop that stalled reads a backlog: that is a late read, not a silent sensor)
            wraps = int(((arrival_s - self.last_arrival_s) - elapsed_s) / self.clock_modulo_s + 0.25)
            if wraps > 0 and self.quiet_since_last:
                elapsed_s += wraps * self.clock_modulo_s
            if elapsed_s < -_LATE_LIMIT_PERIODS * self.period_s:  # reset (a sensor reboot), not a late frame
                self.health.fault("time_jump", detail=f"sensor clock moved {elapsed_s * 1e3:.2f} ms: resynchronised on it")
                return max(1, round((arrival_s - self.last_arrival_s) / self.period_s))
        else:
            arrival_gap_s = arrival_s - self.last_arrival_s
            if elapsed_s < -RESYNC_S or elapsed_s - arrival_gap_s > RESYNC_S:
                self.health.fault("time_jump", detail=f"sensor clock moved {elapsed_s:.3f} s in {arrival_gap_s:.3f} s: "
                                                      "resynchronised on it")
                return max(1, round(arrival_gap_s / self.period_s))
        if abs(elapsed_s) < _JITTER_FRACTION * self.period_s:
            return DUPLICATE
        if elapsed_s < 0:
            return OUT_OF_ORDER
        periods = round(elapsed_s / self.period_s)
        if abs(elapsed_s - periods * self.period_s) > _JITTER_FRACTION * self.period_s:
            self.health.fault("time_jump", detail=f"sensor clock moved {elapsed_s * 1e3:.2f} ms")
        return max(1, periods)

    def _agree_with_counter(self, periods: int, counter: int) -> int:
        advance = (counter - self.last_counter) % self.counter_modulo
        if periods % self.counter_modulo == advance:
            return periods
        if advance == 0:
            return DUPLICATE
        self.health.fault("time_jump", detail=f"counter advanced {advance}, clock {periods} periods")
        return advance  # the counter is the stronger evidence for a short step

    def _accept(self, counter, clock_s, arrival_s) -> None:
        self.last_counter, self.last_clock_s, self.last_arrival_s = counter, clock_s, arrival_s
        self.quiet_since_last = False
