"""Placing samples in sequence from an absolute sensor clock (MAVLink time_usec): a clock that is reset
(flight-controller reboot) or jumps is resynchronised on, counted once as time_jump, instead of stalling."""

from imuedge.runtime.health import Health
from imuedge.runtime.sample_sequence import DUPLICATE, OUT_OF_ORDER, SampleSequence

PERIOD_S = 0.002


def _feed(sequence, clocks_s, arrivals_s):
    return [sequence.step(None, c, a) for c, a in zip(clocks_s, arrivals_s)]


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
    assert seq.step(None, 0.010, 0.0105) == DUPLICATE
    assert seq.step(None, 0.008, 0.011) == OUT_OF_ORDER
    assert health.counts["time_jump"] == 0
