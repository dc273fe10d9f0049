"""The source's own rate, measured at start: a source off the model's rate is refused naming both; within the
tolerance its measured period is what the attitude integrates — the runtime's attitude then equals offline
integration with the sensor's true stamps."""

import dataclasses
import math

import numpy as np
import pytest

from imuedge.runtime.health import Health
from imuedge.runtime.source_rate import SourceRate

pytest.importorskip("onnxruntime")

from runtime_harness import REPO, SHIPPED_AUV_MODEL, LoopThread, auv_recording, runtime_config  # noqa: E402


def _measure(true_hz, model_hz, stamp_step_s, modulo_s=None, seconds=3.0, tolerance=0.02):
    rate = SourceRate(1.0 / model_hz, modulo_s, tolerance, 2.0, Health())
    stamps = np.arange(int(seconds * true_hz)) / true_hz
    stamps = np.round(stamps / stamp_step_s) * stamp_step_s
    if modulo_s:
        stamps %= modulo_s
    for k, stamp in enumerate(stamps):
        if rate.add(float(stamp), k / model_hz, 1 if k else 0):
            return rate
    raise AssertionError("no verdict")


def test_a_source_off_the_models_rate_is_refused_naming_both_rates():
    refused = _measure(480.0, 500.0, 1e-6)
    assert refused.refused and "480.00 Hz" in refused.refused and "500.00 Hz" in refused.refused
    assert "(-4.0 %" in refused.refused  # the rate's offset, as the user reads the two rates
    slow = _measure(100.0, 285.7142857142857, 2.5e-4, modulo_s=1.024)  # CAN: 1/4-ms clock modulo 1024 ms
    assert slow.refused and "100.00 Hz" in slow.refused and "285.71 Hz" in slow.refused


@pytest.mark.parametrize("stamp_step_s, modulo_s, relative", [(1e-6, None, 1e-7), (2.5e-4, 1.024, 2e-5)])
def test_a_source_within_the_tolerance_is_measured_to_its_stamps_precision(stamp_step_s, modulo_s, relative):
    """TUM-VI's "200 Hz" IMU at 199.37 Hz: MAVLink's microsecond stamps give the period to ~1e-8, CAN's 1/4 ms to ~1e-5."""
    rate = _measure(199.37, 200.0, stamp_step_s, modulo_s)
    assert rate.refused is None and abs(rate.period_s * 199.37 - 1.0) < relative, rate.period_s * 199.37 - 1.0


def test_one_bad_stamp_and_lost_samples_in_the_window_do_not_move_the_measure():
    rate = SourceRate(0.005, None, 0.02, 2.0, Health())
    stamps = list(np.arange(600) / 199.4)
    stamps[100] += 0.3
    del stamps[300:310]
    verdict = None
    for k, stamp in enumerate(stamps):  # placed as the sequence does: the bad stamp as the next, the loss counted
        if rate.add(stamp, k * 0.005, 11 if k == 300 else 1):
            verdict = rate
            break
    assert verdict is not None and verdict.refused is None and abs(verdict.period_s * 199.4 - 1) < 1e-9



def _arrivals_with_a_late_start_and_stalls(true_hz: float, seconds: float, seed: int) -> np.ndarray:
    """A sensor sampling at ``true_hz`` read by a host that started late (its first 4 samples handed over 40 ms
    after the first was sampled) and stalls now and then (everything sampled meanwhile comes in one burst)."""
    rng = np.random.default_rng(seed)
    sampled_s = np.arange(int(seconds * true_hz)) / true_hz
    read_s = sampled_s + rng.uniform(20e-6, 80e-6, len(sampled_s))  # the link's own delay and jitter
    read_s[:4] = sampled_s[3] + 0.037
    for stall_at in rng.choice(len(sampled_s) - 30, 8, replace=False):
        stall_s = rng.uniform(0.02, 0.2)
        stalled = (sampled_s >= sampled_s[stall_at]) & (sampled_s < sampled_s[stall_at] + stall_s)
        read_s[stalled] = np.maximum(read_s[stalled], sampled_s[stall_at] + stall_s)
    read_s[-3:] += 0.03  # and the window's last samples come late too
    return np.maximum.accumulate(read_s)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_by_arrival_time_a_late_start_and_stalls_do_not_move_the_measure(seed):
    """J1939 sends no clock: the rate is measured by arrival. The span from first to last arrival would take the
    first's 40-ms delay, or a stall's, for the source's time (0.5-2.2 % off over 3 s: past the 1 % the arrival
    schedule can follow);
    the least-delayed arrivals are within the link's delay of their sampling times."""
    arrivals_s = _arrivals_with_a_late_start_and_stalls(100.4, 4.0, seed)
    rate = SourceRate(0.01, None, 0.02, 3.0, Health())
    verdict = next((rate for k, arrival_s in enumerate(arrivals_s) if rate.add(math.nan, float(arrival_s), 1 if k else 0)),
                   None)
    assert verdict is not None and verdict.by == "arrival time" and verdict.refused is None
    span_hz = (rate._n - 1) / (arrivals_s[rate._n - 1] - arrivals_s[0])
    assert abs(span_hz / 100.4 - 1) > 0.005  # what the span would have measured
    assert abs(verdict.period_s * 100.4 - 1) < 1e-4, verdict.period_s * 100.4 - 1


def uav_recording(seconds: float, seed: int):
    from imuedge.firmware_sim.generate import simulate_sequence
    from imuedge.firmware_sim.imu_error_model import draw_unit
    from imuedge.firmware_sim.scenarios import scenario

    sc = scenario("uav")
    a, c = np.random.SeedSequence(seed).spawn(2)
    return simulate_sequence(sc, seconds / 60.0, c, draw_unit(sc.imu(), np.random.default_rng(a)), None, f"uav_{seed}")


def test_a_rate_that_drifts_during_the_run_is_counted():
    """After the start-up verdict, a 10-s window whose period is 3 % off the one in use is one source_rate fault."""
    health = Health()
    rate = SourceRate(0.01, None, 0.02, 2.0, health)
    t_s, k = 0.0, 0
    while not rate.add(t_s, t_s, 1 if k else 0):
        t_s, k = t_s + 0.01, k + 1
    assert rate.refused is None and health.counts["source_rate"] == 0
    for _ in range(1200):  # 12 s at 100 Hz: no fault
        t_s += 0.01
        rate.add(t_s, t_s, 1)
    assert health.counts["source_rate"] == 0
    for _ in range(1200):  # then the sensor's clock runs 3 % slow per sample
        t_s += 0.0103
        rate.add(t_s, t_s, 1)
    assert health.counts["source_rate"] >= 1


def _relabelled(recording, rate_hz):
    """The same samples played at another rate: what a sensor set to ``rate_hz`` sends."""
    return dataclasses.replace(recording, rate_hz=rate_hz, t_s=np.arange(recording.n_samples) / rate_hz)


@pytest.mark.parametrize("model, true_hz", [("dpi_lstm_stateful_sim_uav", 480.0), ("ugdn_broad", 100.0)])
def test_the_runtime_refuses_a_source_at_another_rate_and_exits_non_zero(tmp_path, model, true_hz):
    import can

    from imuedge.firmware_sim.stream import CanSink, stream_recording
    from imuedge.runtime.vehicle_loop import run_failures

    recording = _relabelled(auv_recording(30.0, seed=7), true_hz)  # 3,000 samples: ≥ 6 s at either rate
    channel = f"rate-{model}"
    loop = LoopThread(runtime_config(REPO / "models" / model / "onnx", tmp_path, channel=channel, deadline_s=1.0)).start()
    bus = can.Bus(interface="virtual", channel=channel)
    stream_recording(recording, CanSink(bus), speed=0)
    summary = loop.join()
    bus.shutdown()
    model_hz = loop.loop.directory.sample_rate_hz
    refused = summary["source_rate"]["refused"]
    assert f"{true_hz:.2f} Hz" in refused and f"{model_hz:.2f} Hz" in refused, refused
    assert summary["health"]["source_rate"] == 1
    assert any(refused in failure for failure in run_failures(summary))


def test_a_199_4_hz_source_under_a_200_hz_model_integrates_the_sensors_period(tmp_path):
    """MAVLink stamps at 199.4 Hz into the 200 Hz TUM-VI model: the measured period is integrated, and the
    runtime's attitude equals offline integration of its own rates with the true stamps to 1e-6 rad."""
    from imuedge.core.attitude_filter import AttitudeConfig, fused_attitude
    from imuedge.core.rotations import quat_angle_rad, quat_conjugate, quat_multiply
    from imuedge.firmware_sim.pty_link import PtyLink
    from imuedge.firmware_sim.stream import MavlinkSink, stream_recording

    true_hz = 199.4
    recording = _relabelled(uav_recording(12.0, seed=9), true_hz)  # a quadrotor's turns, 30 s at 199.4 Hz
    link_path = tmp_path / "mavlink.pty"
    link = PtyLink(link_path)
    cfg = runtime_config(REPO / "models" / "ugdn_tumvi" / "onnx", tmp_path, transport="mavlink", channel=link_path,
                         deadline_s=1.0, attitude=AttitudeConfig(filter="integrate"))
    loop = LoopThread(cfg).start()
    stream_recording(recording, MavlinkSink(link), speed=2.0)
    summary = loop.join()
    link.close()
    rate = summary["source_rate"]
    assert "refused" not in rate and abs(rate["measured_hz"] / true_hz - 1) < 1e-7, rate
    out = loop.recording()
    assert out.meta["source_rate"] == rate  # the recording says which period its attitude was integrated with
    assert summary["health"]["lost_samples"] == 0 and summary["health"]["time_jump"] == 0, summary["health"]
    k0 = int(np.ceil(2.0 * true_hz))  # the sample that completed the 2-s measurement: integrated with it from there
    rates, quats = out.extras["rate_out_rad_s"][k0:], out.extras["quat_out"][k0:]
    offline = fused_attitude(AttitudeConfig(filter="integrate"), rates, out.acc_m_s2[k0:], 1.0 / true_hz, quats[0])
    angle = quat_angle_rad(quat_multiply(quat_conjugate(offline), quats))
    turned = np.sum(np.linalg.norm(rates, axis=1)) / true_hz
    print(f"199.4 Hz source: runtime vs offline attitude max {np.max(angle):.2e} rad over {len(angle)} samples "
          f"({turned:.2f} rad turned; at the model's period it would be {turned * 0.003:.1e})")
    assert np.max(angle) <= 1e-6
    assert turned * (1 - true_hz / 200.0) > 1e-3  # the model's period would have been 1,000 times further off


def test_shipped_auv_model_at_its_own_rate_is_measured_as_its_own(tmp_path):
    import can

    from imuedge.firmware_sim.stream import CanSink, stream_recording

    loop = LoopThread(runtime_config(SHIPPED_AUV_MODEL, tmp_path, channel="rate-own", deadline_s=1.0)).start()
    bus = can.Bus(interface="virtual", channel="rate-own")
    stream_recording(auv_recording(6.0, seed=2), CanSink(bus), speed=0)
    summary = loop.join()
    bus.shutdown()
    assert summary["source_rate"]["period_used_s"] == 0.01 and "refused" not in summary["source_rate"]


@pytest.mark.slow
def test_tumvi_room1_replayed_over_mavlink_is_measured_at_its_own_rate(tumvi_dir, tmp_path):
    """The real TUM-VI IMU ("200 Hz") replayed with its own stamps: the runtime measures the rate its first 2 s of
    stamps fit, ~199.36 Hz, and runs it (within the tolerance) with that period, no sample lost."""
    from imuedge.firmware_sim.pty_link import PtyLink
    from imuedge.firmware_sim.stream import MavlinkSink, stream_recording
    from imuedge.train.datasets.load import find_recordings

    ((path, reader),) = find_recordings(tumvi_dir / "dataset-room1_512_16.csv")
    recording = reader(path)
    first_2s = recording.t_s[recording.t_s - recording.t_s[0] <= 2.0]
    fitted_hz = 1.0 / np.polyfit(np.arange(len(first_2s)), first_2s - first_2s[0], 1)[0]
    link = PtyLink(tmp_path / "mavlink.pty")
    loop = LoopThread(runtime_config(REPO / "models" / "ugdn_tumvi" / "onnx", tmp_path, transport="mavlink",
                                     channel=tmp_path / "mavlink.pty", deadline_s=1.0)).start()
    stream_recording(recording, MavlinkSink(link), speed=4.0)
    summary = loop.join()
    link.close()
    rate = summary["source_rate"]
    print(f"TUM-VI room1: measured {rate['measured_hz']:.4f} Hz (its first 2 s of stamps fit {fitted_hz:.4f} Hz), "
          f"model {rate['model_hz']:g} Hz")
    assert "refused" not in rate and abs(rate["measured_hz"] / fitted_hz - 1) < 1e-5, rate
    assert 199.2 < rate["measured_hz"] < 199.5
    assert summary["health"]["lost_samples"] == 0 and summary["health"]["source_rate"] == 0
