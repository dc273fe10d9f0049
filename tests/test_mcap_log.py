"""MCAP out, read back by the ``mcap`` library's own reader: the runtime's streamed MCAP (a real run over virtual
CAN) holds every channel with the same values as the project recording; ``imuedge convert`` writes MCAP and
``.imurec.npz`` from a simulated recording and from a ROS bag."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("mcap")

from runtime_harness import SHIPPED_AUV_MODEL, LoopThread, auv_recording, runtime_config  # noqa: E402

from imuedge.cli import main  # noqa: E402
from imuedge.core.mcap_log import CHANNELS, POSE_EVERY  # noqa: E402
from imuedge.core.recording_file import read_recording, write_recording  # noqa: E402


def read_mcap(path) -> dict[str, list[tuple[int, dict]]]:
    """topic → [(log_time ns, decoded JSON message)], checking each channel's schema name and encoding."""
    from mcap.reader import make_reader

    out: dict[str, list] = {}
    with open(path, "rb") as fh:
        for schema, channel, message in make_reader(fh).iter_messages():
            assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
            expected = (f"imuedge.CanSignals.{channel.topic[5:]}" if channel.topic.startswith("/can/") and channel.topic != "/can/frames"
                        else CHANNELS.get(channel.topic, "foxglove.PoseInFrame"))  # /eval/METHOD/pose: poses
            assert schema.name == expected
            out.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
    return out


def _xyz(messages, key=None):
    return np.array([[(m[key] if key else m)[a] for a in "xyz"] for _, m in messages])


def test_the_runtime_mcap_holds_every_channel_with_the_recordings_values(tmp_path):
    import can

    from imuedge.firmware_sim.stream import CanSink, stream_recording

    cfg = runtime_config(SHIPPED_AUV_MODEL, tmp_path, channel="mcap-virtual", deadline_s=1.0)
    cfg.log.mcap = str(tmp_path / "run.mcap")
    loop = LoopThread(cfg).start()
    bus = can.Bus(interface="virtual", channel="mcap-virtual")
    stream_recording(auv_recording(20.0), CanSink(bus), speed=0)
    summary = loop.join()
    bus.shutdown()
    recorded = loop.recording()
    assert summary["mcap_dropped_rows"] == 0  # streamed as fast as the node can: the MCAP kept up
    # written by its own process, whose CPU the summary adds: one thread's CPU, so within the run's wall time
    assert summary["mcap_writer_cpu_s"] <= summary["loop_wall_s"] + 1.0
    assert summary["health"]["log_error"] == 0
    topics = read_mcap(tmp_path / "run.mcap")
    assert set(topics) == {"/imuedge/sample", "/imuedge/pose", "/imuedge/health"}
    n = recorded.n_samples
    samples = [m for _, m in topics["/imuedge/sample"]]
    assert len(samples) == n
    assert len(topics["/imuedge/health"]) >= 2  # at the health rate (10 Hz) while frames came
    np.testing.assert_allclose(_xyz(topics["/imuedge/sample"], "gyr_in"), recorded.gyr_rad_s, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(_xyz(topics["/imuedge/sample"], "acc_in"), recorded.acc_m_s2, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(_xyz(topics["/imuedge/sample"], "rate_corrected"), recorded.extras["rate_out_rad_s"], rtol=1e-8,
                               atol=1e-12)
    quat = np.array([[m["orientation"][a] for a in "wxyz"] for m in samples])
    np.testing.assert_allclose(quat, recorded.extras["quat_out"], rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(_xyz(topics["/imuedge/sample"], "position"), recorded.extras["position_out_m"], rtol=1e-8, atol=1e-9)
    np.testing.assert_array_equal([s["sent"] for s in samples], recorded.extras["sent"])
    np.testing.assert_array_equal([s["sample_index"] for s in samples], recorded.extras["sample_index"])
    np.testing.assert_array_equal([s["fallback"] for s in samples], recorded.extras["fallback"])
    stamps = np.array([t for t, _ in topics["/imuedge/sample"]])
    np.testing.assert_allclose(np.diff(stamps), np.diff(recorded.extras["sample_index"]) * 10_000_000, atol=1)  # 100 Hz
    # the 3D panel's pose: every POSE_EVERY-th sample, the same attitude
    every = recorded.extras["sample_index"] % POSE_EVERY == 0
    poses = [m["pose"] for _, m in topics["/imuedge/pose"]]
    assert len(poses) == every.sum()
    np.testing.assert_allclose([[p["orientation"][a] for a in "wxyz"] for p in poses], recorded.extras["quat_out"][every], atol=1e-12)
    # and read back as a recording (--data, convert): the project recording's rows and times
    from imuedge.train.datasets.load import iter_recordings

    (back,) = iter_recordings(tmp_path / "run.mcap")
    assert back.n_samples == n and back.rate_hz == pytest.approx(recorded.rate_hz, rel=1e-9)
    np.testing.assert_allclose(back.t_s, recorded.t_s, atol=1e-9)
    np.testing.assert_allclose(back.gyr_rad_s, recorded.gyr_rad_s, rtol=1e-8, atol=1e-12)
    for key in ("rate_out_rad_s", "quat_out", "sample_index", "sent", "fallback", "filled_or_catch_up"):
        np.testing.assert_allclose(back.extras[key], recorded.extras[key], rtol=1e-8, atol=1e-9, err_msg=key)
    last_health = topics["/imuedge/health"][-1][1]
    assert last_health["counts"]["dvl_frames"] > 0 and last_health["mode"] in ("running", "stale")
    # the same run's CAN log (.blf, python-can's writer) as MCAP: every frame raw, the DBC's frames decoded
    assert main(["convert", cfg.log.can_log, "--out", str(tmp_path / "can.mcap")]) == 0
    can_topics = read_mcap(tmp_path / "can.mcap")
    assert len(can_topics["/can/frames"]) == sum(1 for _ in can.LogReader(cfg.log.can_log))
    gyro = _xyz([(t, {a: m[f"gyr_{a}"] for a in "xyz"}) for t, m in can_topics["/can/IMU_GYRO"]])
    np.testing.assert_allclose(gyro, recorded.gyr_rad_s, atol=1e-9)  # the runtime read what the node sent
    assert {"/can/IMU_ACCEL", "/can/DVL_VELOCITY", "/can/IMUEDGE_RATE"} <= set(can_topics)
    # the log says which frames were ours (sent, stamped when they went) and which the bus brought
    from imuedge.core.protocol.can_frames import CanCodec

    codec = CanCodec()
    logged = list(can.LogReader(cfg.log.can_log))
    ours = {codec.rate.frame_id, codec.attitude.frame_id, codec.position.frame_id, codec.health.frame_id}
    sent, received = [m for m in logged if m.arbitration_id in ours], [m for m in logged if m.arbitration_id not in ours]
    assert sent and received and not any(m.is_rx for m in sent) and all(m.is_rx for m in received)
    first, last = min(m.timestamp for m in received), max(m.timestamp for m in received)
    assert all(first - 1.0 <= m.timestamp <= last + 10.0 for m in sent), (first, last, sent[0].timestamp)


def _columns():
    from imuedge.runtime.run_recorder import _COLUMN, ROW_WIDTH

    return _COLUMN, ROW_WIDTH


def _rows(n: int, start: int = 0) -> np.ndarray:
    columns, width = _columns()
    rows = np.random.default_rng(start).normal(size=(n, width))
    rows[:, columns["sample_index"]] = np.arange(start, start + n)[:, None]
    for flag in ("sent", "fallback", "filled_or_catch_up"):
        rows[:, columns[flag]] = 1.0
    return rows


def test_the_mcap_writer_completes_the_file_when_the_runtime_dies_mid_run(tmp_path):
    """The runtime killed (its end of the pipe closes, no end frame): the writer still finishes a valid MCAP
    with every row it was sent."""
    import os
    import subprocess
    import sys

    from imuedge.runtime.mcap_writer_process import HEADER, ROWS, frame

    columns, width = _columns()
    fd = os.open(tmp_path / "cut.mcap", os.O_WRONLY | os.O_CREAT, 0o644)
    child = subprocess.Popen([sys.executable, "-m", "imuedge.runtime.mcap_writer_process", str(fd)], stdin=subprocess.PIPE,
                             pass_fds=(fd,))
    os.close(fd)
    header = {"period_s": 0.002, "start_ns": 10**18, "row_width": width, "columns": {k: [c.start, c.stop] for k, c in columns.items()}}
    child.stdin.write(frame(HEADER, json.dumps(header).encode()))
    rows = _rows(700)
    child.stdin.write(frame(ROWS, rows[:500].tobytes()) + frame(ROWS, rows[500:].tobytes()))
    child.stdin.write(frame(ROWS, rows[:10].tobytes())[:-7])  # cut mid-frame, as a killed process leaves it
    child.stdin.close()
    assert child.wait(timeout=30) == 0
    samples = read_mcap(tmp_path / "cut.mcap")["/imuedge/sample"]
    assert [m["sample_index"] for _, m in samples] == list(range(700))
    assert samples[1][0] - samples[0][0] == 2_000_000 and samples[0][0] == 10**18
    np.testing.assert_allclose(_xyz(samples, "rate_corrected"), rows[:, columns["rate_out_rad_s"]], rtol=1e-8)


def test_a_full_disk_ends_the_mcap_only_counted_as_a_log_error(tmp_path):
    """log.mcap on a device that is always full: the run and its recording go on, the failure is one log_error
    with the writer's reason."""
    from imuedge.runtime.mcap_stream import McapStream

    stream = McapStream("/dev/full", 0.002, *_columns()[:1], start_ns=0)
    for k in range(4):
        stream.add_chunk(_rows(500, 500 * k))
    stream.close()
    assert "No space left on device" in str(stream.error)

    import can

    from imuedge.firmware_sim.stream import CanSink, stream_recording

    cfg = runtime_config(SHIPPED_AUV_MODEL, tmp_path, channel="mcap-full", deadline_s=1.0)
    cfg.log.mcap = "/dev/full"
    loop = LoopThread(cfg).start()
    bus = can.Bus(interface="virtual", channel="mcap-full")
    stream_recording(auv_recording(20.0), CanSink(bus), speed=0)
    summary = loop.join()
    bus.shutdown()
    assert summary["health"]["log_error"] == 1
    assert loop.recording().n_samples == summary["samples_recorded"] > 0


def test_a_writer_that_stops_reading_is_killed_at_close_and_the_run_still_ends(tmp_path, monkeypatch):
    """A stalled writer (SIGSTOP: as a hung disk leaves it) with a full pipe and queue: the chunks beyond the
    backlog are counted as left out, and close() gives up after its timeout instead of hanging the exit."""
    import os
    import signal
    import time

    from imuedge.runtime import mcap_stream

    monkeypatch.setattr(mcap_stream, "CLOSE_TIMEOUT_S", 2.0)
    stream = mcap_stream.McapStream(tmp_path / "x.mcap", 0.002, _columns()[0], start_ns=0)
    os.kill(stream._child.pid, signal.SIGSTOP)
    for k in range(40):  # 40 chunks of 500 rows: far more than the pipe and the 8-chunk backlog hold
        stream.add_chunk(_rows(500, 500 * k))
    time.sleep(0.5)
    assert stream.dropped_rows > 0
    started = time.monotonic()
    stream.close()
    assert time.monotonic() - started < 20
    assert "did not finish within 2 s" in str(stream.error)


def test_the_mcap_writer_keeps_off_the_loops_pinned_core(tmp_path):
    """The loop pinned to one core (its child, the writer, inherits the pin): the writer moves to the others."""
    import os

    from imuedge.runtime.mcap_stream import McapStream

    everything = os.sched_getaffinity(0)
    if len(everything) < 2 or everything != set(range(os.cpu_count())):
        pytest.skip("needs two cores and every online core usable here")
    core = min(everything)
    os.sched_setaffinity(0, {core})
    try:
        stream = McapStream(tmp_path / "x.mcap", 0.002, _columns()[0], start_ns=0)
        assert os.sched_getaffinity(stream._child.pid) == {core}  # inherited
        stream.keep_off_loop_cores()
        assert os.sched_getaffinity(stream._child.pid) == everything - {core}
    finally:
        os.sched_setaffinity(0, everything)
    stream.close()
    assert stream.error is None and read_mcap(tmp_path / "x.mcap") == {}


def test_convert_writes_mcap_and_imurec_from_a_simulated_recording(tmp_path):
    source = write_recording(auv_recording(5.0), tmp_path / "dive.imurec.npz")
    assert main(["convert", str(source), "--out", str(tmp_path / "dive.mcap")]) == 0
    topics = read_mcap(tmp_path / "dive.mcap")
    recording = read_recording(source)
    assert set(topics) == {"/imu", "/imu/mag", "/reference/pose"}  # the simulated AHRS has a magnetometer
    np.testing.assert_allclose(_xyz(topics["/imu"], "angular_velocity"), recording.gyr_rad_s, rtol=1e-8, atol=1e-12)
    valid = recording.ref_valid
    quat = np.array([[m["pose"]["orientation"][a] for a in "wxyz"] for _, m in topics["/reference/pose"]])
    np.testing.assert_allclose(quat, recording.quat_ref[valid], rtol=1e-8, atol=1e-12)
    assert main(["convert", str(tmp_path / "dive.imurec.npz"), "--out", str(tmp_path / "again.imurec.npz")]) == 0
    np.testing.assert_array_equal(read_recording(tmp_path / "again.imurec.npz").gyr_rad_s, recording.gyr_rad_s)
    # the MCAP back to a recording: IMU and reference on the samples it was valid on
    assert main(["convert", str(tmp_path / "dive.mcap"), "--out", str(tmp_path / "back.imurec.npz")]) == 0
    back = read_recording(tmp_path / "back.imurec.npz")
    np.testing.assert_allclose(back.t_s, recording.t_s - recording.t_s[0], atol=1e-9)
    np.testing.assert_allclose(back.gyr_rad_s, recording.gyr_rad_s, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(back.acc_m_s2, recording.acc_m_s2, rtol=1e-8, atol=1e-12)
    np.testing.assert_array_equal(back.ref_valid, valid)
    np.testing.assert_allclose(back.quat_ref[valid], recording.quat_ref[valid], rtol=1e-8, atol=1e-12)
    assert back.rate_hz == recording.rate_hz


def test_a_cut_or_empty_imuedge_mcap_is_a_clear_error(tmp_path):
    from imuedge.core.errors import DataError
    from imuedge.core.mcap_log import McapLog
    from imuedge.train.datasets.load import iter_recordings

    source = write_recording(auv_recording(5.0), tmp_path / "dive.imurec.npz")
    assert main(["convert", str(source), "--out", str(tmp_path / "dive.mcap")]) == 0
    data = (tmp_path / "dive.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 5])  # inside its one chunk: nothing whole to read
    with pytest.raises(DataError, match="cut.mcap: cannot read this MCAP: it ends mid-write before its first whole chunk"):
        list(iter_recordings(tmp_path / "cut.mcap"))
    log = McapLog(tmp_path / "empty.mcap")
    log.health(0, "running", {})
    log.close()
    with pytest.raises(DataError, match="neither /imuedge/sample nor /imu"):
        list(iter_recordings(tmp_path / "empty.mcap"))


def test_convert_takes_a_ros_bag_and_its_topics(tmp_path):
    pytest.importorskip("rosbags")
    from bag_files import typestore, write_bag
    from test_rosbag_reader import _topics

    from imuedge.train.datasets.rosbag import BagTopics, read_ros_bag

    topics, _, _ = _topics(typestore(), extra_imu=True)
    bag = write_bag(tmp_path / "two.bag", 1, topics)
    assert main(["convert", str(bag), "--out", str(tmp_path / "x.imurec.npz")]) == 2  # two Imu topics: the error lists them
    assert main(["convert", str(bag), "--out", str(tmp_path / "x.imurec.npz"), "--imu-topic", "/imu/raw"]) == 0
    converted = read_recording(tmp_path / "x.imurec.npz")
    direct = read_ros_bag(bag, BagTopics(imu="/imu/raw"))
    np.testing.assert_array_equal(converted.gyr_rad_s, direct.gyr_rad_s)
    np.testing.assert_array_equal(converted.extras["dvl_valid"], direct.extras["dvl_valid"])
    assert main(["convert", str(bag), "--out", str(tmp_path / "x.parquet"), "--imu-topic", "/imu/raw"]) == 2  # unknown format


def test_log_mcap_without_a_recording_is_refused():
    from imuedge.core.errors import ConfigError
    from imuedge.runtime.runtime_config import LogConfig

    with pytest.raises(ConfigError, match="mcap needs log.recording"):
        LogConfig(mcap="run.mcap")


@pytest.mark.slow
def test_eval_writes_each_methods_attitude_as_mcap(tiny_auv_dir, tmp_path, capsys):
    pytest.importorskip("torch")
    from imuedge.train.datasets.load import iter_recordings

    model = SHIPPED_AUV_MODEL.parent
    assert main(["eval", "--model", str(model), "--data", str(tiny_auv_dir), "--split", "all", "--mcap", str(tmp_path / "m"),
                 "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    recording = next(iter(iter_recordings(tiny_auv_dir)))
    topics = read_mcap(tmp_path / "m" / f"{recording.name}.mcap")
    methods = {m for m, row in report["recordings"][0]["attitude"].items() if "note" not in row}
    assert {f"/eval/{m}/pose" for m in methods} <= set(topics) and "/reference/pose" in topics
    assert all(len(topics[f"/eval/{m}/pose"]) == recording.n_samples for m in methods)
    assert "/eval/ugdn/pose" in topics


@pytest.mark.slow
def test_eval_of_a_dpi_model_writes_each_methods_pose_at_the_window_ends(tiny_uav_dir, tmp_path, capsys):
    pytest.importorskip("torch")
    from imuedge.train.datasets.load import iter_recordings

    model = SHIPPED_AUV_MODEL.parents[1] / "dpi_lstm_stateful_sim_uav"
    assert main(["eval", "--model", str(model), "--data", str(tiny_uav_dir), "--split", "all", "--mcap", str(tmp_path / "m"),
                 "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    first = report["recordings"][0]
    recording = next(r for r in iter_recordings(tiny_uav_dir) if r.name == first["recording"])
    topics = read_mcap(tmp_path / "m" / f"{recording.name}.mcap")
    methods = {m for m, row in first["attitude"].items() if "note" not in row}
    assert {"direct_ins", "mahony_ins"} <= methods and any("dpi_lstm" in m for m in methods)
    assert {f"/eval/{m}/pose" for m in methods} <= set(topics) and "/reference/pose" in topics
    stamps = {t for t, _ in topics["/imu"]}
    for m in methods:  # one pose a window end (40 samples apart), on the IMU's stamps, finite
        poses = topics[f"/eval/{m}/pose"]
        assert 0.5 * first["n_windows"] <= len(poses) <= recording.n_samples // 40
        assert all(t in stamps for t, _ in poses)
        gaps = np.diff([t for t, _ in poses])
        assert np.min(gaps) == pytest.approx(40 / recording.rate_hz * 1e9, abs=10)
        assert all(np.isfinite(p["pose"]["position"]["x"]) for _, p in poses)


def test_an_mcap_cut_by_a_killed_writer_is_read_up_to_its_last_whole_chunk(tmp_path, caplog):
    """No summary, the last chunk torn (the writer was SIGKILLed): the indexed reader refuses it; imuedge reads every
    message of the chunks that were whole, says so, and `imuedge convert` takes the file."""
    import logging

    import numpy as np

    from imuedge.cli import main
    from imuedge.core.mcap_log import McapLog
    from imuedge.core.recording_file import read_recording
    from imuedge.train.datasets.imuedge_mcap import read_imuedge_mcap

    n = 3000
    stamps = (np.arange(n) * 1e7).astype(np.int64)  # 100 Hz
    gyr = np.column_stack([np.arange(n) * 1e-4, np.zeros(n), np.zeros(n)])
    path = tmp_path / "whole.mcap"
    log = McapLog(path, chunk_size=16_384)
    log.imu(stamps, gyr, np.tile([0.0, 0.0, 9.81], (n, 1)))
    log.close()
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.7)])
    with caplog.at_level(logging.WARNING, logger="imuedge.datasets"):
        recording = read_imuedge_mcap(cut)
    assert "ends mid-write" in caplog.text
    assert 0.5 * n < recording.n_samples < 0.75 * n
    np.testing.assert_allclose(recording.gyr_rad_s[:, 0], np.arange(recording.n_samples) * 1e-4, atol=1e-12)
    assert main(["convert", str(cut), "--out", str(tmp_path / "back.imurec.npz")]) == 0
    assert read_recording(tmp_path / "back.imurec.npz").n_samples == recording.n_samples


def test_a_recordings_magnetometer_travels_through_mcap_at_its_own_rate(tmp_path):
    """/imu/mag holds the rows with a reading (50 Hz under the 100 Hz IMU), in µT, and reads back onto the same IMU
    samples: convert → MCAP → a recording again."""
    from imuedge.train.datasets.imuedge_mcap import read_imuedge_mcap

    recording = auv_recording(20.0, seed=3)
    source = write_recording(recording, tmp_path / "auv.imurec.npz")
    assert main(["convert", str(source), "--out", str(tmp_path / "auv.mcap")]) == 0
    back = read_imuedge_mcap(tmp_path / "auv.mcap")
    sent, read = np.isfinite(recording.mag_uT).all(axis=1), np.isfinite(back.mag_uT).all(axis=1)
    assert sent.sum() == recording.n_samples // 2 and np.array_equal(sent, read)
    np.testing.assert_allclose(back.mag_uT[read], recording.mag_uT[sent], atol=1e-9)
    assert "/imu/mag" in CHANNELS
