"""Placing samples in sequence from an absolute sensor clock (MAVLink time_usec): a clock that is reset
(flight-controller reboot) or jumps is resynchronised on, counted once as time_jump, instead of stalling."""

from imuedge.runtime.health import Health
from imuedge.runtime.sample_sequence import DUPLICATE, OUT_OF_ORDER, SampleSequence

PERIOD_S = 0.002


def _feed(sequence, clocks_s, arrivals_s):
    return [sequence.place(None, c, a) for c, a in zip(clocks_s, arrivals_s)]


def test_a_clock_reset_backwards_resynchronises_instead_of_stalling():
    health = Health()
    seq = SampleSequence(PERIOD_S, None, None, health)
    clocks = [1000.0 + k * PERIOD_S for k in range(100)] + [5.0 + k * PERIOD_S for k in range(100)]
    arrivals = [k * PERIOD_S for k in range(200)]
    steps = _feed(seq, clocks, arrivals)
    assert steps == [1] * 200  # every sample accepted, none called late
    assert health.counts["time_jump"] == 1 and health.counts["out_of_order"] == 0


def test_a_clock_jumping_far_forwards_is_not_hours_of_lost_samples():
    health = Health()
    seq = SampleSequence(PERIOD_S, None, None, health)
    clocks = [k * PERIOD_S for k in range(50)] + [3600.0 + k * PERIOD_S for k in range(50)]
    steps = _feed(seq, clocks, [k * PERIOD_S for k in range(100)])
    assert steps == [1] * 100 and health.counts["time_jump"] == 1


def test_late_duplicate_and_lost_samples_are_still_told_apart():
    health = Health()
    seq = SampleSequence(PERIOD_S, None, None, health)
    assert _feed(seq, [0.0, 0.002, 0.010], [0.0, 0.002, 0.010]) == [1, 1, 4]  # three lost
    assert seq.place(None, 0.010, 0.0105) == DUPLICATE
    assert seq.place(None, 0.008, 0.011) == OUT_OF_ORDER
    assert health.counts["time_jump"] == 0


def test_a_modulo_clock_reset_backwards_resynchronises_instead_of_calling_samples_late():
    """CAN's clock is modulo 1024 ms: a sensor reboot 300 ms back must not make the next 150 samples 'late'."""
    health = Health()
    seq = SampleSequence(PERIOD_S, 16, 1.024, health)
    clocks = [(k * PERIOD_S) % 1.024 for k in range(100)] + [(0.2 - 0.3 + k * PERIOD_S) % 1.024 for k in range(100, 400)]
    counters = [k % 16 for k in range(400)]
    steps = [seq.place(c, t, k * PERIOD_S) for k, (c, t) in enumerate(zip(counters, clocks))]
    assert steps == [1] * 400
    assert health.counts["time_jump"] == 1 and health.counts["out_of_order"] == 0


# J1939 carries neither counter nor clock: the sequence is placed from arrival times alone (ArrivalSchedule)

def _j1939_steps(arrivals_s):
    health = Health()
    seq = SampleSequence(PERIOD_S, None, None, health)
    return [seq.place(None, None, a) for a in arrivals_s]


def _bursty_arrivals(n, every, delay_periods, drift_ppm=0.0):
    """Sample k taken at k·T·(1 + drift); every ``every`` samples the host stalls ``delay_periods`` and then
    reads the backlog at once (all with one arrival time)."""
    arrivals, stall_until = [], -1.0
    for k in range(n):
        taken = k * PERIOD_S * (1 + drift_ppm * 1e-6)
        if k % every == 0 and k:
            stall_until = taken + delay_periods * PERIOD_S
        arrivals.append(max(taken, stall_until))
    return arrivals


def test_j1939_bursts_after_stalls_are_not_lost_samples():
    # stalls of 20, 100 and 200 ms (the last as long as a rest catch-up), each drained in one read
    for delay in (10, 50, 100):
        steps = _j1939_steps(_bursty_arrivals(20_000, 700, delay))
        assert steps == [1] * 20_000, (delay, [s for s in steps if s != 1][:5])


def test_j1939_clock_drift_between_sensor_and_host_makes_no_phantom_loss():
    for ppm in (-300.0, 300.0):
        assert _j1939_steps(_bursty_arrivals(60_000, 900, 8, drift_ppm=ppm)) == [1] * 60_000  # 2 minutes


def test_j1939_lost_samples_are_counted_within_a_window_despite_bursts():
    arrivals = _bursty_arrivals(20_000, 700, 30)
    sent = [a for k, a in enumerate(arrivals) if not 5000 <= k < 5007 and not 12_000 <= k < 12_030]  # 7 and 30 lost
    steps = _j1939_steps(sent)
    losses = [(i, s - 1) for i, s in enumerate(steps) if s != 1]
    assert [lost for _, lost in losses] == [7, 30]
    for (i, _), lost_at in zip(losses, (5000, 12_000 - 7)):  # placed within three windows (3 × 0.5 s) of the loss
        assert 0 <= i - lost_at <= 3 * 0.5 / PERIOD_S
    assert sum(steps) == 20_000  # the timeline ends where the sensor's does


def _slowly_drained_arrivals(n, stall_at, stall_s, take_s):
    """The host stalls ``stall_s`` at sample ``stall_at`` (a first model step under load) and then takes the
    backlog one sample every ``take_s`` (its per-sample work), not all at once, until it has caught up."""
    arrivals, free_at = [], 0.0
    for k in range(n):
        taken = k * PERIOD_S
        free_at = max(taken, free_at + take_s)
        if k == stall_at:
            free_at = taken + stall_s
        arrivals.append(free_at)
    return arrivals


def test_j1939_a_backlog_drained_slowly_over_several_windows_is_not_lost_samples():
    # a 1.2-s stall drained at 1.5 ms a sample (at 2 ms a period): the backlog lasts ~4.8 s, each 0.5-s window
    # wholly late, each less late than the last
    arrivals = _slowly_drained_arrivals(20_000, 3000, 1.2, 0.0015)
    assert arrivals[3000 + int(3.0 / PERIOD_S)] - (3000 * PERIOD_S + 3.0) > 0.1  # still backlogged 3 s on
    assert _j1939_steps(arrivals) == [1] * 20_000
    sent = [a for k, a in enumerate(arrivals) if not 4000 <= k < 4012]  # and 12 lost while it drains: counted
    steps = _j1939_steps(sent)
    assert [s - 1 for s in steps if s != 1] == [12] and sum(steps) == 20_000


def test_a_backlog_read_after_the_loop_stalled_is_not_a_silence_of_whole_clock_rollovers():
    """slcan frames carry no receive time: a loop descheduled for 3 s reads the backlog with read times 3 s
    late. Without having seen the port empty meanwhile, that is not a 3-s silence (6144 phantom samples), it is
    the next sample; a real 3-s silence, with the loop waiting on an empty port, still counts its rollovers."""
    health = Health()
    seq = SampleSequence(PERIOD_S, 16, 1.024, health)
    for k in range(10):
        seq.place(k % 16, (k * PERIOD_S) % 1.024, k * PERIOD_S)
    assert seq.place(10 % 16, (10 * PERIOD_S) % 1.024, 3.0) == 1  # stalled reader: the very next sample
    k_after = 10 + 1500  # a real silence of 1500 samples (3 s): clock and counter moved on, the port was empty
    seq.note_quiet()
    assert seq.place(k_after % 16, (k_after * PERIOD_S) % 1.024, 3.0 + 1500 * PERIOD_S) == 1500


# One bad field is outvoted: counter, clock and arrival, the majority wins

def test_one_stamp_in_the_future_is_one_fault_not_fakes_then_discards():
    """MAVLink: one HIGHRES_IMU stamped 0.4 s ahead (below the resync threshold), the rest on time: the sample is
    taken as the next one and the stamps after it are judged against the expected clock — one time_jump, every
    sample one period, none out of order."""
    health = Health()
    seq = SampleSequence(PERIOD_S, None, None, health)
    clocks = [k * PERIOD_S for k in range(300)]
    clocks[150] += 0.4
    steps = _feed(seq, clocks, [k * PERIOD_S for k in range(300)])
    assert steps == [1] * 300
    assert health.counts["time_jump"] == 1 and health.counts["out_of_order"] == 0


def test_two_consecutive_stamps_in_the_future_cannot_outvote_the_arrival_clock():
    """Two HIGHRES_IMU in a row stamped 0.4 s ahead, arriving on time: the second continues the first, but the arrival
    says one period each — two time_jumps, every sample one period, nothing lost, filled or late."""
    health = Health()
    seq = SampleSequence(PERIOD_S, None, None, health)
    clocks = [k * PERIOD_S for k in range(300)]
    clocks[150] += 0.4
    clocks[151] += 0.4
    steps = _feed(seq, clocks, [k * PERIOD_S for k in range(300)])
    assert steps == [1] * 300
    assert health.counts["time_jump"] == 2 and health.counts["out_of_order"] == 0 and health.counts["duplicate"] == 0


def test_a_clock_that_steps_ahead_with_samples_on_time_is_resynchronised_without_losses():
    """The stamps jump 0.3 s ahead for good while samples keep arriving every period: a handful of outliers, then the
    step is taken as the clock's (resynchronised), and every later sample is the next one."""
    from imuedge.runtime.sample_sequence import CLOCK_STEP_SAMPLES

    health = Health()
    seq = SampleSequence(PERIOD_S, None, None, health)
    clocks = [k * PERIOD_S + (0.3 if k >= 100 else 0.0) for k in range(400)]
    steps = _feed(seq, clocks, [k * PERIOD_S for k in range(400)])
    assert steps == [1] * 400
    assert health.counts["time_jump"] == CLOCK_STEP_SAMPLES + 1 and health.counts["out_of_order"] == 0


def test_a_real_jump_of_the_stamps_is_confirmed_by_the_next_sample_and_its_losses_placed():
    """The host read a backlog (arrivals together) in which 40 samples had been lost in transit: the first stamp
    after the loss is suspect, the next one continues it, so the 40 are counted there and the timeline catches up."""
    health = Health()
    seq = SampleSequence(PERIOD_S, None, None, health)
    clocks = [k * PERIOD_S for k in range(100)] + [(k + 40) * PERIOD_S for k in range(100, 200)]
    arrivals = [k * PERIOD_S for k in range(100)] + [100 * PERIOD_S + 1e-5 * k for k in range(100)]
    steps = _feed(seq, clocks, arrivals)
    assert sum(steps) == (199 + 40) + 1  # every period of the sensor's timeline, the lost ones included
    assert steps[100] == 1 and steps[101] == 41 and health.counts["time_jump"] == 1


def test_a_counter_skip_with_clock_and_arrival_on_time_is_one_fault():
    """CAN: one frame whose counter skips 5 while its clock and arrival say one period: the counter is the
    outlier — no filled samples, and the counters after it are judged against the expected one."""
    health = Health()
    seq = SampleSequence(PERIOD_S, 16, 1.024, health)
    counters = [k % 16 for k in range(100)]
    counters[50] = (counters[50] + 5) % 16
    steps = [seq.place(c, (k * PERIOD_S) % 1.024, k * PERIOD_S) for k, c in enumerate(counters)]
    assert steps == [1] * 100
    assert health.counts["time_jump"] == 1  # the skip alone: the counter after it is judged against the expected one


def test_a_restarted_sensor_after_an_outage_is_the_outage_not_one_lost_sample():
    """The node killed and restarted 4.5 s later: clock (with its rollovers, the port seen empty) and arrival
    both say 2,250 periods; the restarted counter says 2. The outage is counted whole."""
    health = Health()
    seq = SampleSequence(PERIOD_S, 16, 1.024, health)
    for k in range(100):
        seq.place(k % 16, (k * PERIOD_S) % 1.024, k * PERIOD_S)
    seq.note_quiet()
    gap = 2250
    k = 99 + gap
    assert seq.place(1, (k * PERIOD_S) % 1.024, k * PERIOD_S) == gap  # counter restarted: 0, 1, …
    later = [seq.place((2 + j) % 16, ((k + 1 + j) * PERIOD_S) % 1.024, (k + 1 + j) * PERIOD_S) for j in range(300)]
    assert later == [1] * 300
    assert health.counts["time_jump"] == 1  # the restart once: the counter's new phase is not an outlier on every sample


def test_a_counter_that_skips_once_and_counts_on_from_there_is_one_fault():
    """The counter jumps 5 and keeps that phase (a firmware that skipped a slot) while clock and arrival run on:
    one fault at the jump, then the new phase is the reference — no fault on every later sample."""
    health = Health()
    seq = SampleSequence(PERIOD_S, 16, 1.024, health)
    counters = [k % 16 if k < 50 else (k + 5) % 16 for k in range(400)]
    steps = [seq.place(c, (k * PERIOD_S) % 1.024, k * PERIOD_S) for k, c in enumerate(counters)]
    assert steps == [1] * 400
    assert health.counts["time_jump"] == 1


def test_an_outage_neither_field_accounts_for_is_measured_by_arrival_time():
    """Counter and clock both restarted (the node power-cycled): after 3 s of silence on an empty port neither says
    anything sensible; the outage is what the arrival measured, counted once as a resync."""
    health = Health()
    seq = SampleSequence(PERIOD_S, 16, 1.024, health)
    for k in range(100):
        seq.place(k % 16, (k * PERIOD_S) % 1.024 + 0.5, k * PERIOD_S)  # the clock started at 0.5 s
    seq.note_quiet()
    arrival = 99 * PERIOD_S + 3.0
    assert seq.place(0, 0.0, arrival) == 1500  # restarted: counter 0, clock 0; 3 s = 1500 periods by arrival
    assert seq.place(1, PERIOD_S, arrival + PERIOD_S) == 1
    assert health.counts["time_jump"] == 1
