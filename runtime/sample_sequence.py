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
# An absolute stamp more than this many periods ahead of what its arrival shows is suspect (a burst delivers late,
# never early; up to here it is arrival jitter)
_AHEAD_TOLERANCE_PERIODS = 3
# Stamps ahead by one steady offset on this many samples in a row, each arriving on time, are a clock step
CLOCK_STEP_SAMPLES = 8
# Clock and arrival agree within this many periods (plus 5 % of the gap: the two clocks' drift over a long outage)
_ARRIVAL_AGREES_PERIODS = 2
# A silence longer than this that neither counter nor clock accounts for is an outage measured by arrival time
_OUTAGE_S = 0.25


class SampleSequence:
    def __init__(self, period_s: float, counter_modulo: int | None, clock_modulo_s: float | None, health):
        self.period_s = period_s
        self.counter_modulo = counter_modulo
        self.clock_modulo_s = clock_modulo_s
        self.health = health
        self.arrivals = ArrivalSchedule(period_s)
        self.reset()

    def set_period(self, period_s: float) -> None:
        """The source's measured period (runtime/source_rate.py): samples are placed by it from now on."""
        self.period_s = self.arrivals.period_s = period_s

    def reset(self) -> None:
        self._suspect_clock_s: float | None = None
        self._suspect_run = 0  # consecutive samples whose stamps the arrival has outvoted
        self._clock_reference: float | None = None
        self._counter_reference: int | None = None
        self.last_counter = None
        self._last_counter_received = None  # as sent, where last_counter is the reference the vote kept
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
        """Periods since the last accepted sample (≥ 1 accepted; DUPLICATE or OUT_OF_ORDER rejected).

        Counter, clock and arrival vote: where the sensor's two fields disagree, the one the arrival time agrees
        with wins (an arrival says little in a burst, so it votes only when it is not one); one outlier is one
        counted fault — its field is not taken as the new reference — not hundreds of fakes or discards."""
        if clock_s is None and counter is None:
            return self.arrivals.place(arrival_s)
        if self.last_arrival_s is None:
            self._last_counter_received = counter
            self._accept(counter, clock_s, arrival_s)
            return 1
        if clock_s is not None and self.clock_modulo_s is None:
            periods = self._periods_from_absolute_clock(clock_s, arrival_s)
            if periods <= 0:
                return periods
            self._accept(counter, self._clock_reference, arrival_s)
            return periods
        if clock_s is not None:
            periods = self._periods_from_clock(clock_s, arrival_s)
        else:
            periods = max(1, round((arrival_s - self.last_arrival_s) / self.period_s))
        if counter is not None and self.counter_modulo and periods > 0:
            periods = self._agree_with_counter(periods, counter, arrival_s)
        if periods <= 0:
            return periods
        self._accept(self._counter_reference if counter is not None else counter, clock_s, arrival_s)
        return periods

    def _arrival_periods(self, arrival_s: float) -> float | None:
        """Periods by arrival time, where the arrival says something: not inside a burst (a backlog read at once)."""
        periods = (arrival_s - self.last_arrival_s) / self.period_s
        return periods if periods >= 0.5 else None

    def _periods_from_absolute_clock(self, clock_s: float, arrival_s: float) -> int:
        """An absolute clock (MAVLink time_usec). A stamp further ahead of the last one than its arrival shows is
        suspect: the sample is taken as the next one and the stamp is kept aside. The next sample decides — its
        stamp continues the suspect one (the samples between were really lost: they are counted now) or the
        expected clock (one bad stamp: one counted fault, nothing filled, nothing discarded)."""
        self._clock_reference = clock_s
        suspect, self._suspect_clock_s = self._suspect_clock_s, None
        if suspect is not None and abs(clock_s - suspect - self.period_s) < _JITTER_FRACTION * self.period_s:
            return self._continues_the_suspect_stamp(clock_s, arrival_s)
        self._suspect_run = 0
        elapsed_s = clock_s - self.last_clock_s
        arrival_gap_s = arrival_s - self.last_arrival_s
        ahead_s = elapsed_s - max(arrival_gap_s, self.period_s)
        if RESYNC_S >= ahead_s > _AHEAD_TOLERANCE_PERIODS * self.period_s and elapsed_s > 0:
            self.health.fault("time_jump", detail=lambda: f"a stamp {ahead_s * 1e3:.1f} ms ahead of its arrival: taken as "
                                                          "the next sample, the next stamp decides")
            self._suspect_clock_s = clock_s
            self._clock_reference = self.last_clock_s + self.period_s
            return 1
        return self._periods_from_clock(clock_s, arrival_s)

    def _continues_the_suspect_stamp(self, clock_s: float, arrival_s: float) -> int:
        """This stamp continues the suspect one. Inside a burst (a backlog read at once: the arrival says nothing) the
        two stamps are the evidence: the samples the jump skipped were lost, placed now, one sample late (the suspect
        one stood in). Where the arrival says this sample came one period after the last, the arrival outvotes any
        number of stamps: this one is an outlier too, counted, taken as the next sample. Stamps that stay ahead by
        the same offset for ``CLOCK_STEP_SAMPLES`` samples arriving on time are a clock that stepped: resynchronised
        on, nothing lost."""
        by_arrival = self._arrival_periods(arrival_s)
        if by_arrival is None:
            return max(1, round((clock_s - self.last_clock_s) / self.period_s))
        self._suspect_run += 1
        if self._suspect_run >= CLOCK_STEP_SAMPLES:
            self._suspect_run = 0
            self.health.fault("time_jump", detail=lambda: f"the sensor clock stepped {(clock_s - self.last_clock_s) * 1e3:.1f} "
                                                          "ms with samples arriving on time: resynchronised on it, nothing lost")
            return 1
        self.health.fault("time_jump", detail="stamps ahead of their arrival again: taken as the next sample")
        self._suspect_clock_s = clock_s
        self._clock_reference = self.last_clock_s + self.period_s
        return 1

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

    def _agree_with_counter(self, periods: int, counter: int, arrival_s: float) -> int:
        self._counter_reference = counter
        received, self._last_counter_received = self._last_counter_received, counter
        advance = (counter - self.last_counter) % self.counter_modulo
        if periods % self.counter_modulo == advance:
            return periods
        if received is not None and (counter - received) % self.counter_modulo == periods % self.counter_modulo:
            # the counter moved on from the value it last sent as the clock did: it took a new phase (a restarted
            # sensor, or a counter that skipped once and kept counting from there), already counted when it
            # changed; the new phase is the reference from now on, not an outlier on every later sample
            return periods
        by_arrival = self._arrival_periods(arrival_s)
        if by_arrival is not None and abs(by_arrival - periods) <= _ARRIVAL_AGREES_PERIODS + 0.05 * periods:
            # clock and arrival agree, the counter does not: a counter outlier (a skip, or a restarted sensor's
            # counter after an outage the clock and the arrival both measured); the clock's count stands, and the
            # counter's reference moves on as the clock says, so the next sample's counter is judged against it
            self.health.fault("time_jump", detail=f"counter advanced {advance}, clock and arrival {periods} periods: "
                                                  "the counter is the outlier")
            self._counter_reference = (self.last_counter + periods) % self.counter_modulo
            return periods
        if by_arrival is not None and self.quiet_since_last and by_arrival * self.period_s > _OUTAGE_S:
            # the source was silent (the port seen empty) for longer than a rollover's worth of trust in either
            # field, and both disagree with it: a restarted sensor (counter and clock back to their start) — the
            # outage is what the arrival measured, so the gap policy resets the state and the index moves on by it
            self.health.fault("time_jump", detail=f"after {by_arrival * self.period_s:.2f} s of silence counter and clock "
                                                  "restarted: resynchronised on the arrival time")
            return max(1, round(by_arrival))
        if advance == 0:
            return DUPLICATE
        self.health.fault("time_jump", detail=f"counter advanced {advance}, clock {periods} periods")
        return advance  # the counter is the stronger evidence for a short step

    def _accept(self, counter, clock_s, arrival_s) -> None:
        self.last_counter, self.last_clock_s, self.last_arrival_s = counter, clock_s, arrival_s
        self.quiet_since_last = False
