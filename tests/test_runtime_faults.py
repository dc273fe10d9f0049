"""Each fault the runtime must survive, injected by the firmware node: the runtime keeps running, counts
the fault where the health frame and the log show it, and once the input is clean again its corrected
rates match a clean run's (after the receptive field has refilled)."""

import threading
import time

import numpy as np
import pytest

pytest.importorskip("onnxruntime")

from runtime_harness import SHIPPED_AUV_MODEL, LoopThread, auv_recording, loop_on_slcan_pty, runtime_config  # noqa: E402

FAULT_START_S, FAULT_END_S = 25.0, 30.0
RECOVERED_FROM_S = FAULT_END_S + 4.0  # receptive field (1.33 s) plus time for the LSTM's memory to fade
RECOVERY_TOLERANCE_RAD_S = 1e-5


@pytest.fixture(scope="module")
def recording():
    return auv_recording(45.0, seed=11)


def _run_can(recording, tmp_path, faults: str, channel: str, speed: float = 0, window=(FAULT_START_S, FAULT_END_S),
             idle_exit_s: float = 1.0, protocol: str = "imuedge", **estimator):
    import can

    from imuedge.firmware_sim.faults import FaultConfig
    from imuedge.firmware_sim.stream import CanSink, stream_recording

    estimator.setdefault("deadline_s", 1.0)  # node and runtime share this process: the GIL sets step times
    config = runtime_config(SHIPPED_AUV_MODEL, tmp_path, channel=channel, idle_exit_s=idle_exit_s, **estimator)
    config.source.can.protocol = protocol
    loop = LoopThread(config).start()
    bus = can.Bus(interface="virtual", channel=channel)
    cfg = FaultConfig.parse(faults) if faults else FaultConfig()
    cfg.start_s, cfg.end_s = window
    stats = stream_recording(recording, CanSink(bus, protocol), speed=speed, faults=cfg)
    summary = loop.join()
    bus.shutdown()
    return summary, loop.recording(), stats


@pytest.fixture(scope="module")
def clean_run(recording, tmp_path_factory):
    summary, out, _ = _run_can(recording, tmp_path_factory.mktemp("clean"), "", "faults-clean")
    return out


def _rates_by_index(out):
    return dict(zip(out.extras["sample_index"].astype(int), out.extras["rate_out_rad_s"]))


def _assert_recovered(out, clean, rate_hz=100.0, recovered_from_s=RECOVERED_FROM_S):
    faulty, reference = _rates_by_index(out), _rates_by_index(clean)
    tail = [k for k in reference if k >= recovered_from_s * rate_hz]
    assert all(k in faulty for k in tail), "samples after recovery are missing"
    error = max(np.max(np.abs(faulty[k] - reference[k])) for k in tail)
    assert error <= RECOVERY_TOLERANCE_RAD_S, error


END_OF_STREAM_STALE = 1  # every run ends with the node going quiet: one more "stale" than was injected


# (faults, the runtime's counter, the injections it must equal, how many the counter may fall short):
# each injected fault is exactly one count, but a dropped frame is a missing half only when it is an IMU
# half (not DVL) and its pair got through, so "drop" bounds the count from above.
@pytest.mark.slow
@pytest.mark.parametrize("faults, counter, injected_as, exact", [
    ("corrupt=0.02", "bad_dlc", "corrupt", True),
    ("unknown_id=0.05", "unknown_id", "unknown_id", True),
    ("drop=0.02", "missing_half", "drop", False),
    ("burst=0.01,burst_samples=5", "lost_samples", "burst", True),
    ("duplicate=0.05", "duplicate", "duplicate", True),
    ("reorder=0.02", "out_of_order", "reorder", True),
    ("time_jump_at_s=27,time_jump_ms=4", "time_jump", "time_jump", True),
    ("time_jump_at_s=27,time_jump_ms=-300", "time_jump", "time_jump", True),  # a sensor reboot: its clock back
    ("missing_accel=0.02", "missing_half", "missing_accel", True),
    ("saturate=0.002", "saturated", "saturate", True),
    # paced (2× real time): flooded as fast as it can send, the runtime may still be draining the backlog during
    # the node's pause and never see it fall silent (seen on CI), so the silence would not be a silence on its side
    ("silence_at_s=27,silence_s=0.5", "stale", "silence", True),
])
def test_fault_is_counted_survived_and_recovered_from(recording, clean_run, tmp_path, faults, counter, injected_as, exact):
    speed = 2.0 if injected_as == "silence" else 0
    summary, out, stats = _run_can(recording, tmp_path, faults, f"faults-{counter}-{len(faults)}", speed=speed)
    injected = stats.injected[injected_as]
    assert injected > 0, stats.injected
    from imuedge.firmware_sim.faults import FaultConfig

    per_injection = FaultConfig.parse(faults).burst_samples if injected_as == "burst" else 1  # a burst loses that many
    expected = injected * per_injection + (END_OF_STREAM_STALE if counter == "stale" else 0)
    health = summary["health"]
    if exact:
        assert health[counter] == expected, (health, stats.injected)
    else:
        assert 0 < health[counter] <= expected, (health, stats.injected)
    assert health["samples_ok"] > 0.9 * recording.n_samples
    _assert_recovered(out, clean_run)


@pytest.mark.slow
def test_j1939_adapter_bursts_are_neither_lost_samples_nor_fakes(tmp_path):
    """J1939 carries no counter or clock: the node stalls 150 ms now and then and sends its backlog at once
    (a USB adapter, a busy bridge). Real time, because only arrival times place the samples. No sample may be
    counted lost or held-filled, and the outputs equal a clean J1939 run's sample for sample."""
    recording = auv_recording(12.0, seed=14)
    common = dict(speed=1.0, window=(2.0, 11.0), rest_calibration="off", idle_exit_s=2.0, protocol="j1939")
    _, clean, _ = _run_can(recording, tmp_path / "clean", "", "j1939-clean", **common)
    summary, out, stats = _run_can(recording, tmp_path / "bursts", "stall=0.02,stall_ms=150", "j1939-bursts", **common)
    health = summary["health"]
    assert stats.injected["stall"] >= 5, stats.injected
    assert health["lost_samples"] == 0 and health["samples_filled"] == 0, health
    assert health["samples_ok"] == recording.n_samples == out.n_samples
    _assert_recovered(out, clean, recovered_from_s=0.0)


@pytest.mark.slow
def test_a_gap_longer_than_the_receptive_field_resets_the_state_cleanly(tmp_path):
    """3 s of lost samples (300 > the 133-sample receptive field): counted, the model state reset, the
    attitude carried across, and the outputs from then on match a clean run's. Real time, because a gap
    longer than the sensor clock's 1.024-s rollover is measured by arrival time."""
    recording = auv_recording(14.0, seed=13)
    common = dict(speed=1.0, window=(3.0, 3.005), rest_calibration="off", idle_exit_s=5.0)
    _, clean, _ = _run_can(recording, tmp_path / "clean", "", "gap-clean", **common)
    summary, out, stats = _run_can(recording, tmp_path / "gap", "burst=1.0,burst_samples=300", "gap-faulty", **common)
    health = summary["health"]
    assert stats.injected["burst"] == 1 and health["state_reset"] == 1 and health["lost_samples"] == 300, health
    assert np.all(np.isfinite(out.extras["quat_out"]))
    _assert_recovered(out, clean, recovered_from_s=3.0 + 3.0 + 4.0)


@pytest.mark.slow
def test_after_a_gap_that_resets_the_state_every_output_is_stamped_with_its_own_sample_time(tmp_path, monkeypatch):
    """The time an output goes out with (MAVLink ``time_usec``, the CAN outputs' sample time) is its sample's index
    × period — before a gap that resets the model state, and after it, where the lost samples still count."""
    from imuedge.runtime.links.can_link import CanLink

    sent = []  # (sample time handed to the link, the output's sample index)
    real_send_output = CanLink.send_output

    def spy(self, counter, sample_time_s, output):
        sent.append((sample_time_s, output.sample_index))
        return real_send_output(self, counter, sample_time_s, output)

    monkeypatch.setattr(CanLink, "send_output", spy)
    recording = auv_recording(8.0, seed=23)
    summary, out, stats = _run_can(recording, tmp_path, "burst=1.0,burst_samples=300", "gap-stamps", speed=1.0,
                                   window=(3.0, 3.005), rest_calibration="off", idle_exit_s=3.0)
    assert stats.injected["burst"] == 1 and summary["health"]["state_reset"] == 1, summary["health"]
    times_s, indices = np.array(sent).T
    assert indices.max() > 300 + 3.0 * 100  # outputs from after the gap are among them
    assert np.any(np.diff(indices) == 301)  # the gap: 300 lost samples between two outputs
    np.testing.assert_allclose(times_s, indices * 0.01, rtol=0, atol=1e-9)
    # and the recording's sent rows are the same samples
    np.testing.assert_array_equal(out.extras["sample_index"][out.extras["sent"]], indices)


def test_failing_and_slow_model_steps_fall_back_to_the_calibrated_gyro(recording, clean_run, tmp_path, monkeypatch):
    """A step that raises, and one that misses its deadline: that sample carries the rest-calibrated raw
    gyro, flagged; the stream goes on and later outputs are the model's again. The slow step is told by the
    estimator's clock (the step "took" a second), not by a sleep racing a deadline on a shared machine."""
    from time import perf_counter_ns

    from imuedge.runtime import estimator as estimator_module
    from imuedge.runtime.model_stepper import ModelStepper

    calls = {"n": 0}
    clock_ahead_ns = {"ns": 0}
    real_step = ModelStepper.step

    def flaky_step(self, gyr, acc):
        calls["n"] += 1  # T = 1 steps: the live samples from 15 s (the rest window is caught up in T = 10 chunks)
        if calls["n"] == 1100:  # t ≈ 26 s
            raise RuntimeError("injected step failure")
        outputs = real_step(self, gyr, acc)
        if calls["n"] == 1200:  # t ≈ 27 s: this step took a second on the estimator's clock
            clock_ahead_ns["ns"] += 1_000_000_000
        return outputs

    monkeypatch.setattr(ModelStepper, "step", flaky_step)
    monkeypatch.setattr(estimator_module, "perf_counter_ns", lambda: perf_counter_ns() + clock_ahead_ns["ns"])
    summary, out, _ = _run_can(recording, tmp_path, "", "faults-step", deadline_s=0.1)
    health = summary["health"]
    assert health["step_failed"] == 1 and health["deadline_miss"] >= 1 and health["fallback_steps"] >= 2
    fallback = out.extras["fallback"]
    index = out.extras["sample_index"][fallback]
    assert np.all((index >= FAULT_START_S * 100) & (index < FAULT_END_S * 100)), index
    raw_calibrated = out.gyr_rad_s[fallback] - np.asarray(summary["rest_bias_rad_s"])
    np.testing.assert_allclose(out.extras["rate_out_rad_s"][fallback], raw_calibrated, atol=1e-12)
    _assert_recovered(out, clean_run)


@pytest.mark.slow
def test_nan_and_garbage_over_mavlink_are_counted_and_skipped(tmp_path):
    """MAVLink carries floats: NaN samples and corrupt bytes are rejected and counted, the stream goes on."""
    from imuedge.firmware_sim.faults import FaultConfig
    from imuedge.firmware_sim.pty_link import PtyLink
    from imuedge.firmware_sim.stream import MavlinkSink, stream_recording

    recording = auv_recording(30.0, seed=12)
    link_path = tmp_path / "mav"
    link = PtyLink(link_path)
    loop = LoopThread(runtime_config(SHIPPED_AUV_MODEL, tmp_path, transport="mavlink", channel=link_path)).start()
    cfg = FaultConfig(nan=0.01, corrupt=0.01, start_s=FAULT_START_S, seed=3)
    node = threading.Thread(target=lambda: stream_recording(recording, MavlinkSink(link), speed=4.0, faults=cfg))
    node.start()
    node.join()
    summary = loop.join()
    link.close()
    health = summary["health"]
    assert health["non_finite"] > 0 and health["samples_ok"] > 0.95 * recording.n_samples
    assert np.all(np.isfinite(loop.recording().extras["rate_out_rad_s"]))


def _run_mavlink(recording, tmp_path, name: str, faults, speed: float):
    """The node streams ``recording`` over MAVLink on a pty to the runtime (in this process): (summary, recording, stats)."""
    from imuedge.firmware_sim.pty_link import PtyLink
    from imuedge.firmware_sim.stream import MavlinkSink, stream_recording

    link_path = tmp_path / f"{name}.pty"
    link = PtyLink(link_path)
    loop = LoopThread(runtime_config(SHIPPED_AUV_MODEL, tmp_path / name, transport="mavlink", channel=link_path,
                                     deadline_s=1.0)).start()
    stats = stream_recording(recording, MavlinkSink(link), speed=speed, faults=faults)
    summary = loop.join()
    link.close()
    return summary, loop.recording(), stats


@pytest.mark.slow
def test_over_mavlink_a_second_imu_and_samples_not_updated_never_reach_the_estimator(tmp_path):
    """A second IMU on the link (another HIGHRES_IMU id, spinning at 5 rad/s) and samples whose fields_updated marks
    no gyro or accel axis: each counted, none integrated; our samples keep their index (the second IMU's do not
    shift it), and once the faults stop the outputs equal a clean run's."""
    from imuedge.firmware_sim.faults import FaultConfig

    recording = auv_recording(40.0, seed=31)
    _, clean, _ = _run_mavlink(recording, tmp_path, "clean", FaultConfig(), speed=2.0)
    summary, out, stats = _run_mavlink(recording, tmp_path, "faulty", FaultConfig(
        unknown_id=0.05, not_updated=0.01, start_s=FAULT_START_S, end_s=FAULT_END_S, seed=5), speed=2.0)
    health = summary["health"]
    assert stats.injected["unknown_id"] > 0 and stats.injected["not_updated"] > 0, stats.injected
    assert health["other_imu_frames"] == stats.injected["unknown_id"], health
    assert health["not_updated"] == stats.injected["not_updated"], health
    assert health["lost_samples"] == stats.injected["not_updated"]  # each one a sample missing, bridged
    assert np.max(np.abs(out.extras["rate_out_rad_s"])) < 1.0  # the 5 rad/s IMU never got in
    np.testing.assert_array_equal(out.extras["sample_index"], np.arange(out.n_samples))  # no index shifted
    _assert_recovered(out, clean)


@pytest.mark.slow
def test_stamps_in_the_future_over_mavlink_are_counted_faults_and_the_outputs_stay_a_clean_runs(tmp_path):
    """One, then two consecutive HIGHRES_IMU stamped 0.4 s ahead, below the resync threshold, arriving on time: one
    time_jump each, nothing lost, hold-filled or discarded as late, and every output equals a clean run's to 1e-5
    rad/s from the sample after them on — two stamps do not outvote the arrival clock."""
    from imuedge.firmware_sim.faults import FaultConfig

    recording = auv_recording(35.0, seed=41)
    _, clean, _ = _run_mavlink(recording, tmp_path, "clean", FaultConfig(), speed=1.0)
    for outliers in (1, 2):
        summary, out, stats = _run_mavlink(recording, tmp_path, f"outlier{outliers}",
                                           FaultConfig(outlier_at_s=27.0, outlier_ms=400.0, outlier_samples=outliers), speed=1.0)
        health = summary["health"]
        assert stats.injected["outlier"] == outliers
        assert health["time_jump"] == outliers and health["samples_filled"] == 0 and health["lost_samples"] == 0, health
        assert health["out_of_order"] == 0 and health["duplicate"] == 0, health
        assert out.n_samples == clean.n_samples
        _assert_recovered(out, clean, recovered_from_s=27.0 + 0.01 * outliers + 0.01)


@pytest.mark.slow
def test_a_counter_skip_over_can_is_one_fault_and_the_timeline_stays_the_sensors(tmp_path):
    """One frame whose counter skips 5 while its clock is on time: one time_jump, no filled samples, every sample
    at its own index (the timeline not 160 ms ahead), outputs a clean run's. Real time, so arrivals vote."""
    recording = auv_recording(12.0, seed=42)
    common = dict(speed=1.0, window=(2.0, 11.0), rest_calibration="off", idle_exit_s=2.0)
    _, clean, _ = _run_can(recording, tmp_path / "clean", "", "skip-clean", **common)
    summary, out, stats = _run_can(recording, tmp_path / "skip", "outlier_at_s=5,outlier_counter=5", "skip-faulty",
                                   **common)
    health = summary["health"]
    assert stats.injected["outlier"] == 1
    assert health["time_jump"] == 1 and health["samples_filled"] == 0 and health["lost_samples"] == 0, health
    np.testing.assert_array_equal(out.extras["sample_index"], clean.extras["sample_index"])
    _assert_recovered(out, clean, recovered_from_s=5.0 + 0.02)


def _part(recording, start_s: float, end_s: float):
    import dataclasses

    keep = (recording.t_s >= start_s) & (recording.t_s < end_s)
    fields = {f: getattr(recording, f)[keep] for f in ("t_s", "gyr_rad_s", "acc_m_s2", "mag_uT", "quat_ref", "pos_ref_m",
                                                        "vel_ref_m_s", "ref_valid", "eval_mask") if getattr(recording, f) is not None}
    return dataclasses.replace(recording, **fields, extras={k: v[keep] for k, v in recording.extras.items()})


@pytest.mark.slow
def test_the_adapter_going_away_is_a_counted_bus_error_and_the_runtime_reconnects(tmp_path):
    """slcan across processes: the node (the USB-CAN adapter) exits mid-stream; the runtime counts the bus
    error, retries with back-off, and picks the stream up again when a new adapter appears at the same path."""
    from runtime_harness import save, start_node

    recording = auv_recording(12.0, seed=14)
    link = tmp_path / "slcan"
    first = save(_part(recording, 0.0, 4.0), tmp_path / "first.imurec.npz")
    second = save(_part(recording, 7.0, 12.0), tmp_path / "second.imurec.npz")  # the sensor sampled on meanwhile
    node = start_node(["--replay", str(first), "--interface", "slcan-pty", "--link", str(link), "--linger-s", "0"], link)
    loop = LoopThread(runtime_config(SHIPPED_AUV_MODEL, tmp_path, interface="slcan", channel=link, idle_exit_s=6.0,
                                     rest_calibration="off")).start()
    node.communicate(timeout=60)
    node = start_node(["--replay", str(second), "--interface", "slcan-pty", "--link", str(link), "--linger-s", "1"], link)
    node.communicate(timeout=60)
    summary = loop.join()
    health = summary["health"]
    assert health["bus_error"] >= 1 and health["reconnects"] >= 1, health
    assert health["samples_ok"] >= 0.95 * (400 + 500), health
    # the 3 s of samples the sensor took meanwhile are noticed (how they are counted depends on how long the
    # restart took in wall time, which this test does not control: lost, a reset, or a clock jump)
    assert health["stale"] >= 1 and (health["lost_samples"] + health["state_reset"] + health["time_jump"]) >= 1
    assert np.all(np.isfinite(loop.recording().extras["rate_out_rad_s"]))


@pytest.mark.slow
def test_a_node_killed_and_restarted_is_an_outage_the_index_moves_on_by(tmp_path):
    """slcan across processes: the node is SIGKILLed mid-stream and a fresh one (counter and sensor clock back at
    zero, as after a power cycle) comes up 3 s later on the same path. The silence is measured by arrival time:
    one counted resynchronisation, a state reset, and ``sample_index`` advanced by the elapsed periods — not one
    lost sample with the index running straight through the outage."""
    import dataclasses
    import signal

    from runtime_harness import save, start_node

    recording = auv_recording(14.0, seed=15)
    link = tmp_path / "slcan"
    first = save(_part(recording, 0.0, 6.0), tmp_path / "first.imurec.npz")
    second_part = _part(recording, 6.0, 11.0)
    second = save(dataclasses.replace(second_part, t_s=second_part.t_s - second_part.t_s[0]), tmp_path / "second.imurec.npz")
    node = start_node(["--replay", str(first), "--interface", "slcan-pty", "--link", str(link), "--linger-s", "0"], link)
    loop = LoopThread(runtime_config(SHIPPED_AUV_MODEL, tmp_path, interface="slcan", channel=link, idle_exit_s=8.0,
                                     rest_calibration="off")).start()
    time.sleep(3.0)
    node.send_signal(signal.SIGKILL)
    node.communicate(timeout=30)
    killed_at_s = time.monotonic()
    time.sleep(3.0)
    node = start_node(["--replay", str(second), "--interface", "slcan-pty", "--link", str(link), "--linger-s", "1"], link)
    restarted_at_s = time.monotonic()
    node.communicate(timeout=60)
    health = loop.join()["health"]
    index = loop.recording().extras["sample_index"]
    steps = np.diff(index)
    jump = int(np.argmax(steps))
    outage_s = steps[jump] * 0.01
    silent_s = restarted_at_s - killed_at_s  # at least this long without a frame
    # at most that, plus the reconnect back-off still to run when the new port appears (≤ reconnect_max_s) and the
    # new node's start-up to its first frame (~1 s)
    most_s = silent_s + loop.cfg.reconnect_max_s + 1.0
    assert silent_s <= outage_s <= most_s, (outage_s, silent_s, health)
    assert np.sum(steps > 1) == 1 or np.sort(steps)[-2] <= 20, np.sort(steps)[-5:]  # one outage, not a drift of gaps
    assert health["state_reset"] >= 1 and 1 <= health["time_jump"] <= 3 and health["reconnects"] >= 1, health
    assert np.all(np.diff(index[jump + 1:]) >= 1)
    assert len(index) - jump - 1 >= 0.95 * 500, len(index) - jump - 1  # the fresh node's samples are all taken


def _fail_once_at(call: int, real, exc: BaseException, counter: dict):
    """``real`` wrapped so that its ``call``-th call raises ``exc`` (once); counts calls in ``counter``."""
    def wrapped(*args, **kwargs):
        counter["n"] += 1
        if counter["n"] == call:
            raise exc
        return real(*args, **kwargs)
    return wrapped


@pytest.mark.parametrize("stage, fault", [
    ("decode", "decode_error"),
    ("estimate", "estimate_error"),
    ("send", "send_error"),
    ("can_log", "log_error"),
])
def test_an_exception_in_one_stage_is_contained_counted_and_the_loop_goes_on(recording, clean_run, tmp_path, monkeypatch,
                                                                            stage, fault):
    """One frame whose decoding, estimation or sending raises (a bug), or a CAN log on a disk that is full:
    counted as that stage's fault, the run ends with its summary and recording, and the outputs after it equal a
    clean run's."""
    from imuedge.runtime.estimator import Estimator
    from imuedge.runtime.imu_decoders import CanImuDecoder
    from imuedge.runtime.links.can_link import CanLink

    counter = {"n": 0}
    at = 2 * 2700  # about t = 27 s (two IMU frames a sample)
    if stage == "decode":
        monkeypatch.setattr(CanImuDecoder, "on_frame", _fail_once_at(at, CanImuDecoder.on_frame, KeyError("x"), counter))
    elif stage == "estimate":  # inside the estimator, as attitude_step's "math domain error" on an inf rate was
        monkeypatch.setattr(Estimator, "_advance_attitude_and_position",
                            _fail_once_at(2700, Estimator._advance_attitude_and_position, ValueError("math domain error"), counter))
    elif stage == "send":
        monkeypatch.setattr(CanLink, "send_output", _fail_once_at(1200, CanLink.send_output, OverflowError("encode"), counter))
    else:  # the BLF writer's process writes to a disk that is full: it ends, the log only
        (tmp_path / "runtime.blf").symlink_to("/dev/full")
    summary, out, _ = _run_can(recording, tmp_path, "", f"contained-{stage}")
    health = summary["health"]
    assert health[fault] == 1, health
    assert health["samples_ok"] >= recording.n_samples - 1
    if stage == "can_log":
        assert summary["can_log_dropped_frames"] == 0 and "can_log_writer_cpu_s" in summary
    _assert_recovered(out, clean_run)


def test_a_failing_recording_is_dropped_and_outputs_go_on(recording, clean_run, tmp_path, monkeypatch):
    from imuedge.runtime.run_recorder import RunRecorder

    counter = {"n": 0}
    monkeypatch.setattr(RunRecorder, "add", _fail_once_at(2000, RunRecorder.add, MemoryError(), counter))
    summary, _, _ = _run_can_no_recording_read(recording, tmp_path, "contained-recorder")
    health = summary["health"]
    assert health["log_error"] == 1 and health["outputs_sent"] == int(clean_run.extras["sent"].sum()), health


def _run_can_no_recording_read(recording, tmp_path, channel):
    import can

    from imuedge.firmware_sim.stream import CanSink, stream_recording

    loop = LoopThread(runtime_config(SHIPPED_AUV_MODEL, tmp_path, channel=channel, deadline_s=1.0)).start()
    bus = can.Bus(interface="virtual", channel=channel)
    stream_recording(recording, CanSink(bus), speed=0)
    summary = loop.join()
    bus.shutdown()
    return summary, None, None


def test_a_non_finite_model_output_falls_back_and_resets_the_state(recording, clean_run, tmp_path, monkeypatch):
    """The model returns NaN once (an input it cannot take, a poisoned state): that sample carries the flagged
    fallback, the state is reset, nothing non-finite reaches the attitude, and the outputs recover."""
    from imuedge.core.stateful_step import StatefulStep

    real_run = StatefulStep.run
    calls = {"n": 0}

    def nan_once(self, frames=None):
        result = real_run(self, frames)
        if self.chunk_frames == 1:
            calls["n"] += 1
            if calls["n"] == 1100:
                result[0][...] = np.nan  # the step's own output buffer: what the runtime reads
        return result

    monkeypatch.setattr(StatefulStep, "run", nan_once)
    summary, out, _ = _run_can(recording, tmp_path, "", "contained-nan")
    health = summary["health"]
    assert health["output_non_finite"] == 1 and health["state_reset"] == 1, health
    assert np.all(np.isfinite(out.extras["rate_out_rad_s"])) and np.all(np.isfinite(out.extras["quat_out"]))
    assert out.extras["fallback"].sum() == 1
    _assert_recovered(out, clean_run)


def test_a_saturated_sample_is_held_not_integrated(recording, tmp_path):
    """A value at the DBC's range limit is the sensor clipping: counted, and the previous sample is used."""
    from imuedge.core.protocol.can_frames import CanCodec

    summary, out, stats = _run_can(recording, tmp_path, "saturate=0.01", "held-saturated")
    codec = CanCodec()
    assert summary["health"]["saturated"] == stats.injected["saturate"] > 0
    assert np.max(np.abs(out.gyr_rad_s)) < codec.gyro_limit_rad_s - codec.gyro_step_rad_s
    assert np.max(np.abs(out.acc_m_s2)) < codec.accel_limit_m_s2 - codec.accel_step_m_s2


@pytest.mark.slow
def test_malformed_slcan_lines_are_counted_and_skipped_without_reopening_the_port(recording, clean_run, tmp_path):
    """An adapter that sends malformed lines between good frames (``GARBAGE_SLCAN_LINES``: a sign in the id,
    non-hex digits, a DLC over 8, data shorter than its DLC, an unknown command, binary noise): each is one
    malformed_line, the port is never closed, no sample is lost, and every output equals the clean run's —
    the BLF log included in the run (python-can took t-108… as id −16 and its BLF writer raised)."""
    from imuedge.firmware_sim.faults import FaultConfig
    from imuedge.firmware_sim.stream import GARBAGE_SLCAN_LINES, CanSink, stream_recording

    adapter, loop = loop_on_slcan_pty(SHIPPED_AUV_MODEL, tmp_path, deadline_s=1.0)

    stats = stream_recording(recording, CanSink(adapter), speed=4.0, faults=FaultConfig(garbage=0.02, seed=5))
    summary = loop.join()
    adapter.close()
    health = summary["health"]
    injected = stats.injected["garbage"]
    assert injected > 5 * len(GARBAGE_SLCAN_LINES) and health["malformed_line"] == injected, health
    assert health["bus_error"] == 0 and health["reconnects"] == 0 and health["lost_samples"] == 0, health
    assert health["samples_ok"] == recording.n_samples
    _assert_recovered(out := loop.recording(), clean_run, recovered_from_s=15.0)
    assert out.n_samples == clean_run.n_samples


def test_a_bump_in_the_rest_window_is_reported_loudly_not_silently_dropped(tmp_path):
    """One accelerometer bump during the dock rest: the calibration cannot be trusted, so it is not applied —
    and the runtime says so (a rest_rejected fault, mode 'uncalibrated'), instead of running as if calibrated."""
    import dataclasses

    recording = auv_recording(22.0, seed=15)
    acc = recording.acc_m_s2.copy()
    bump = (recording.t_s >= 5.0) & (recording.t_s < 5.5)  # someone steps onto the dock
    acc[bump] += [0.0, 0.0, 3.0]
    summary, out, _ = _run_can(dataclasses.replace(recording, acc_m_s2=acc), tmp_path, "", "rest-bump")
    health = summary["health"]
    assert health["rest_rejected"] == 1 and health["mode"] in ("uncalibrated", "stale"), health
    assert not summary["rest_applied"] and summary["rest_bias_rad_s"] == [0.0, 0.0, 0.0]
    assert np.all(np.isfinite(out.extras["quat_out"]))


def test_samples_lost_during_the_rest_window_keep_their_place_in_time(tmp_path):
    """Bursts of lost samples while calibrating: held like a live gap, so the recording has a row for every
    sample period (sample_index 0 … N−1, no hole) and the rest window spans its configured time."""
    recording = auv_recording(22.0, seed=16)
    summary, out, stats = _run_can(recording, tmp_path, "burst=0.01,burst_samples=5", "rest-burst", window=(2.0, 12.0))
    health = summary["health"]
    lost = stats.injected["burst"] * 5
    assert lost > 0 and health["lost_samples"] == lost and health["samples_filled"] == lost, health
    index = out.extras["sample_index"].astype(int)
    assert np.array_equal(index, np.arange(recording.n_samples)), (index[:5], len(index))
