"""J1939 over slcan on the compiled path: ARI + ACCS decoded and paired in C, placed by their arrival alone
(sample_loop.c's copy of ``ArrivalSchedule``), the rest of the sample as for the project's frames — against the
pure-Python reference: the same bytes through a real pty give the same bytes back, health counts, CAN log and
recording, on a clean stream and on one with every J1939 fault the decoder counts."""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest

pytest.importorskip("onnxruntime")

from runtime_harness import SHIPPED_AUV_MODEL, auv_recording  # noqa: E402
from test_native_sample_path import _assert_same_run, _run, with_random_lines  # noqa: E402


def _pin_source_period(loop) -> None:
    """J1939's rate is measured by arrival time, and these chunks arrive as fast as the loop reads them: that is the
    test machine's timing, not the bytes. Both paths are given the model's period at the verdict, and no drift window
    closes (the measurement itself is tests/test_source_rate.py's)."""
    rate = loop.source_rate

    def verdict() -> None:
        rate.period_s, rate._drift_start_s, rate._drift_periods = rate.model_period_s, math.inf, 0
    rate._verdict = verdict


def _j1939_chunks(recording, with_faults: bool, seed: int = 7) -> list[bytes]:
    """The node's bytes, one chunk per sample: ARI then ACCS as 'T' lines; with_faults, every J1939 fault the decoder
    counts, the project's frames among them (a half alone, a magnetometer reading), other extended frames, FD and
    remote forms, and random lines, in front of some."""
    from imuedge.firmware_sim.slcan_adapter import slcan_line
    from imuedge.firmware_sim.stream import CanSink

    sink, imuedge_sink = CanSink(None, protocol="j1939"), CanSink(None)
    rng = np.random.default_rng(seed)
    chunks = []
    for k in range(recording.n_samples):
        ari_msg, accs_msg = sink.sample_frames(k, recording.t_s[k], recording.gyr_rad_s[k], recording.acc_m_s2[k])
        ari, accs = slcan_line(ari_msg), slcan_line(accs_msg)
        chunk = ari + accs
        if with_faults and k > 1600:
            ari_id, accs_id = f"{ari_msg.arbitration_id:08X}".encode(), f"{accs_msg.arbitration_id:08X}".encode()
            gyro, accel = (slcan_line(f) for f in imuedge_sink.sample_frames(k, recording.t_s[k], recording.gyr_rad_s[k],
                                                                            recording.acc_m_s2[k]))
            faults = [b"T" + ari_id + b"8" + b"FF" * 8 + b"\r",  # ARI: not available
                      b"T" + accs_id + b"8" + b"00FB" * 4 + b"\r",  # ACCS: reserved values
                      b"T" + ari_id + b"7" + b"00" * 7 + b"\r",  # ARI: 7 bytes
                      b"R" + ari_id + b"8\r",  # ARI as a remote frame
                      b"T18FEF1808" + b"00" * 8 + b"\r",  # another PGN (CCVS)
                      b"T0CF02A338" + b"7D" * 8 + b"\r",  # an ARI from another source address: decoded as any
                      gyro, accel,  # the project's halves alone on the same bus
                      slcan_line(imuedge_sink.codec.encode_mag(k, (20.0, -5.0, 40.0))),
                      b"x" + accs_id + b"8" + accs[10:],  # ACCS in CANDapter's form
                      b"t7FF2ABCD\r", b"hello\r", b"\x07"]
            if k % 37 == 0:
                chunk = faults[(k // 37) % len(faults)] + chunk
            if k % 101 == 0:
                chunk = ari  # the ACCS lost: missing_half at the next ARI
            if k % 103 == 0:
                chunk = accs + ari + accs  # an ACCS without its ARI first
            if k % 211 == 0:
                chunk = b"D" + ari[1:] + accs  # the ARI as a CAN FD frame
            if k % 223 == 0:
                chunk = ari + b"B" + accs[1:]  # the ACCS as CAN FD with the bit-rate switch
            if k % 5 == 0:
                chunk = with_random_lines(chunk, rng)
        chunks.append(chunk)
    return chunks


# an IMU mounted turned: its signals to the body axes in another order, some flipped
TURNED_MOUNT = dict(j1939_gyro_axes=["pitch_rate", "roll_rate", "yaw_rate"], j1939_gyro_signs=[1.0, -1.0, -1.0],
                    j1939_accel_axes=["lateral_acc", "longitudinal_acc", "vertical_acc"], j1939_accel_signs=[-1.0, 1.0, -1.0])


def _same_run_both_paths(chunks, tmp_path, **mount) -> dict:
    common = dict(prepare=_pin_source_period, protocol="j1939", **mount)
    python_run = _run(SHIPPED_AUV_MODEL, chunks, "python", tmp_path / "python", **common)
    native_run = _run(SHIPPED_AUV_MODEL, chunks, "native", tmp_path / "native", **common)
    health = _assert_same_run(python_run, native_run)
    compiled = native_run[1]["compiled_loop"]
    return health, compiled


def test_a_clean_j1939_stream_takes_the_compiled_loop_with_the_same_bytes(native_library, tmp_path):
    chunks = _j1939_chunks(auv_recording(26.0, seed=51), with_faults=False)
    health, compiled = _same_run_both_paths(chunks, tmp_path)
    assert health["samples_ok"] == len(chunks)
    assert compiled["samples"] >= 0.9 * health["outputs_sent"], compiled  # all but the few after a hand-back
    assert set(compiled["events_handed_back_by_reason"]) <= {"chunk_full", "not_a_sample"}, compiled


def test_every_j1939_fault_and_random_lines_are_counted_as_python_counts_them(native_library, tmp_path):
    chunks = _j1939_chunks(auv_recording(40.0, seed=52), with_faults=True)
    health, compiled = _same_run_both_paths(chunks, tmp_path, **TURNED_MOUNT)
    for kind in ("malformed_line", "unknown_id", "bad_dlc", "missing_half", "non_finite", "mag_frames"):
        assert health[kind] > 0, (kind, health)
    assert compiled["samples"] >= 0.5 * health["outputs_sent"], compiled


def test_the_compiled_arrival_schedule_places_as_arrival_schedule_does(native_library):
    """``ie_arrival_next`` against ``ArrivalSchedule.place`` on arrivals with jitter, bursts (a stalled reader), lost
    samples and clock drift: it takes exactly the samples Python places as the next one, to the same state bit for
    bit, and leaves the others (a loss a window shows) unchanged for Python."""
    from imuedge.runtime.arrival_schedule import ArrivalSchedule
    from imuedge.runtime.native.library import load_library
    from imuedge.runtime.native.sample_loop import Arrivals

    lib, _ = load_library()
    period_s = 0.01
    rng = np.random.default_rng(53)
    k = np.arange(20000, dtype=float)
    lost = rng.random(k.size) < 0.003
    sampled_s = 1000.0 + k * period_s * (1 + 4e-5)  # a sensor clock 40 ppm off the host's
    arrival_s = sampled_s + rng.exponential(0.0004, k.size)
    for start in rng.integers(0, k.size - 50, 30):  # the reader stalls: a backlog read at once
        arrival_s[start:start + 20] = np.maximum(arrival_s[start:start + 20], arrival_s[start + 19])
    arrival_s = arrival_s[~lost]

    schedule, arrivals = ArrivalSchedule(period_s), Arrivals()
    arrivals.take_from(schedule)
    taken = placed_later = 0
    for a in arrival_s.tolist():
        took = lib.ie_arrival_next(ctypes.byref(arrivals), a, period_s)
        periods = schedule.place(a)
        if took:
            taken += 1
            assert periods == 1
            assert (arrivals.origin_s, arrivals.k, arrivals.window_start_s, arrivals.window_lowest_s) == (
                schedule._origin_s, schedule._k, schedule._window_start_s, schedule._window_lowest_s)
        else:
            placed_later += periods > 1
            arrivals.take_from(schedule)  # Python placed it; the next call starts from its state
    assert taken > 0.99 * arrival_s.size and placed_later >= 0.5 * lost.sum(), (taken, placed_later, lost.sum())
