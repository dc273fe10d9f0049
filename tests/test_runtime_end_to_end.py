"""The firmware node streams a recording to the runtime — over virtual CAN, slcan on a pty (another
process) and MAVLink on a pty (another process) — and the runtime's corrected rates equal the offline
PyTorch model's on the same wire-quantised inputs, with no sample lost at 500 Hz."""

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("onnx")

from runtime_harness import SHIPPED_AUV_MODEL, LoopThread, auv_recording, offline_rates, runtime_config, save, start_node, wired  # noqa: E402

RATE_TOLERANCE_RAD_S = 1e-5
CROSS_PROCESS_DEADLINE_S = 0.05  # these tests check the wire, not the step's speed (see _assert_matches_offline)


@pytest.fixture(scope="module")
def uav_model_500hz(tiny_uav_dir, tmp_path_factory):
    """A UGDN trained here for a few steps on 500 Hz quadrotor data, exported."""
    from imuedge.export.export_model_dir import export_model_dir
    from imuedge.train.config_schema import DataConfig, GyroModelConfig, GyroTrainConfig, OptimConfig
    from imuedge.train.gyro.training import train_gyro

    root = tmp_path_factory.mktemp("uav_model")
    train_gyro(GyroTrainConfig(task="gyro", name="t", data=DataConfig(path=str(tiny_uav_dir)), model=GyroModelConfig(kind="ugdn"),
                               out=str(root / "m"), optim=OptimConfig(steps=3, batch_sequences=2, sequence_frames=1024)),
               progress=False)
    export_model_dir(root / "m", root / "onnx", (1,), allow_worse=True)  # 3 training steps
    return root / "onnx"


@pytest.fixture(scope="module")
def uav_recording_10s(tiny_uav_dir):
    from imuedge.train.datasets.load import iter_recordings

    return next(iter(iter_recordings(tiny_uav_dir))).head(5000)


def _assert_matches_offline(rec_runtime, reference_rates, expected_samples):
    """Every sample is there, in order; every model output equals the offline one. A step that missed its
    deadline carries the flagged fallback instead: at most 1 % of samples. The cross-process tests give the
    step a 50-ms deadline: they check that nothing is lost or changed on the wire, not how fast the step is
    (at 500 Hz's own 1.6-ms deadline a loaded 2-core CI machine missed 1.4 % once; the miss rate is a benchmark
    number, ``imuedge bench``, and the deadline path has its own fault test)."""
    rates = rec_runtime.extras["rate_out_rad_s"]
    index = rec_runtime.extras["sample_index"].astype(int)
    assert len(rates) == expected_samples and np.array_equal(index, np.arange(expected_samples))
    model_rows = ~rec_runtime.extras["fallback"]
    assert model_rows.mean() >= 0.99, f"{(~model_rows).sum()} fallback samples"
    error = np.max(np.abs(rates[model_rows] - reference_rates[model_rows]))
    print(f"runtime vs offline: max {error:.2e} rad/s over {model_rows.sum()} samples, {(~model_rows).sum()} fallback")
    assert error <= RATE_TOLERANCE_RAD_S, error


def test_virtual_can_runtime_equals_offline_model_with_dvl_position(tmp_path):
    import can

    from imuedge.firmware_sim.stream import CanSink, stream_recording

    recording = auv_recording(40.0)
    # node and runtime share this process (virtual CAN): the GIL, not the model, sets step times here
    loop = LoopThread(runtime_config(SHIPPED_AUV_MODEL, tmp_path, channel="e2e-virtual", deadline_s=1.0)).start()
    bus = can.Bus(interface="virtual", channel="e2e-virtual")
    stats = stream_recording(recording, CanSink(bus), speed=0)
    summary = loop.join()
    bus.shutdown()
    assert stats.samples == recording.n_samples
    health = summary["health"]
    assert health["samples_ok"] == recording.n_samples and health["total_faults"] == health["stale"] == 1  # stale: the end
    assert summary["rest_applied"] and health["dvl_frames"] > 0
    out = loop.recording()
    _assert_matches_offline(out, offline_rates(SHIPPED_AUV_MODEL, wired(recording, "can")), recording.n_samples)
    sent = out.extras["sent"]
    assert sent.sum() == health["outputs_sent"] == recording.n_samples - loop.loop.estimator.rest.window_frames
    assert np.all(np.isfinite(out.extras["position_out_m"][-1])) and np.any(out.extras["position_out_m"][-1] != 0)


@pytest.mark.slow
def test_slcan_on_a_pty_across_processes_at_500_hz_loses_nothing(uav_model_500hz, uav_recording_10s, tmp_path):
    link = tmp_path / "slcan"
    replay = save(uav_recording_10s, tmp_path / "uav.imurec.npz")
    node = start_node(["--replay", str(replay), "--transport", "can", "--interface", "slcan-pty", "--link", str(link),
                       "--speed", "1", "--linger-s", "1.5"], link)
    loop = LoopThread(runtime_config(uav_model_500hz, tmp_path, interface="slcan", channel=link,
                                     deadline_s=CROSS_PROCESS_DEADLINE_S)).start()
    summary = loop.join()
    out, err = node.communicate(timeout=30)
    assert node.returncode == 0, err
    health = summary["health"]
    assert health["samples_ok"] == uav_recording_10s.n_samples
    assert health["lost_samples"] == health["missing_half"] == health["bad_dlc"] == 0
    _assert_matches_offline(loop.recording(), offline_rates(uav_model_500hz, wired(uav_recording_10s, "can")),
                            uav_recording_10s.n_samples)
    print("500 Hz slcan latency (µs):", summary["latency_us"])


@pytest.mark.slow
def test_mavlink_on_a_pty_across_processes(uav_model_500hz, uav_recording_10s, tmp_path):
    link = tmp_path / "mavlink"
    replay = save(uav_recording_10s, tmp_path / "uav.imurec.npz")
    node = start_node(["--replay", str(replay), "--transport", "serial", "--link", str(link), "--speed", "1",
                       "--linger-s", "1.5"], link)
    loop = LoopThread(runtime_config(uav_model_500hz, tmp_path, transport="mavlink", channel=link,
                                     deadline_s=CROSS_PROCESS_DEADLINE_S)).start()
    summary = loop.join()
    out, err = node.communicate(timeout=30)
    assert node.returncode == 0, err
    health = summary["health"]
    assert health["samples_ok"] == uav_recording_10s.n_samples and health["lost_samples"] == 0
    _assert_matches_offline(loop.recording(), offline_rates(uav_model_500hz, wired(uav_recording_10s, "serial")),
                            uav_recording_10s.n_samples)


@pytest.mark.slow
def test_python_can_log_replayed_by_can_player_into_slcan_is_processed(tmp_path):
    """A log written by python-can's writer, replayed with ``python -m can.player`` into slcan on a pty."""
    import subprocess
    import sys

    import can

    from imuedge.core.protocol.can_frames import CanCodec
    from imuedge.firmware_sim.slcan_bridge import SlcanBridge

    recording = auv_recording(25.0, seed=5)
    codec = CanCodec()
    log_file = tmp_path / "imu.asc"
    with can.Logger(str(log_file)) as writer:
        for k in range(recording.n_samples):
            for frame in codec.encode_imu(k, recording.gyr_rad_s[k], recording.acc_m_s2[k], recording.t_s[k]):
                frame.timestamp = float(recording.t_s[k])
                writer(frame)
    bridge = SlcanBridge(tmp_path / "player", tmp_path / "runtime").start()
    loop = LoopThread(runtime_config(SHIPPED_AUV_MODEL, tmp_path, interface="slcan", channel=tmp_path / "runtime",
                                     idle_exit_s=2.0, deadline_s=CROSS_PROCESS_DEADLINE_S)).start()
    player = subprocess.run([sys.executable, "-m", "can.player", "-i", "slcan", "-c", str(tmp_path / "player"),
                             "--bus-kwargs", "sleep_after_open=0", "--ignore-timestamps", "-g", "0.001", str(log_file)],
                            capture_output=True, text=True, timeout=120)
    summary = loop.join()
    bridge.stop()
    assert player.returncode == 0, player.stderr
    assert bridge.overflowed["b"] == 0  # nothing meant for the runtime was dropped (the player never reads its side)
    health = summary["health"]
    assert health["samples_ok"] == recording.n_samples and health["lost_samples"] == 0
    _assert_matches_offline(loop.recording(), offline_rates(SHIPPED_AUV_MODEL, wired(recording, "can")), recording.n_samples)


@pytest.mark.slow
def test_dpi_lstm_runtime_composes_a_pose_from_its_increments(uav_recording_10s, tmp_path):
    """The shipped stateful DPI-LSTM at 500 Hz over virtual CAN: a position comes out, finite, composed every
    40 frames from the model's increments, and follows the flight (not the origin)."""
    import can
    from runtime_harness import REPO

    from imuedge.firmware_sim.stream import CanSink, stream_recording

    model = REPO / "models" / "dpi_lstm_stateful_sim_uav" / "onnx"
    loop = LoopThread(runtime_config(model, tmp_path, channel="e2e-dpi", deadline_s=1.0)).start()
    bus = can.Bus(interface="virtual", channel="e2e-dpi")
    stream_recording(uav_recording_10s, CanSink(bus), speed=0)
    summary = loop.join()
    bus.shutdown()
    assert summary["health"]["samples_ok"] == uav_recording_10s.n_samples
    out = loop.recording()
    position = out.extras["position_out_m"][out.extras["sent"]]
    assert np.all(np.isfinite(position)) and np.linalg.norm(position[-1]) > 1.0
    steps = np.linalg.norm(np.diff(position, axis=0), axis=1) > 0
    assert 0.02 <= steps.mean() <= 0.03  # the pose moves once per 40-frame increment (1/40 = 0.025 of samples)


def _vqf_available() -> bool:
    try:
        import vqf  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.mark.parametrize("attitude_filter", ["mahony", *[pytest.param(name, marks=pytest.mark.skipif(
    not _vqf_available(), reason="the vqf package is not installed (workstation extra)")) for name in ("vqf", "vqf9d")]])
def test_runtime_fused_attitude_equals_offline_fused_attitude(tmp_path, attitude_filter):
    """The attitude stage fed by the model's rates: the runtime's attitude frames equal the offline stage
    (``core.attitude_filter.fused_attitude``, as ``imuedge eval`` runs it, through the ``vqf`` package) on the same
    wire-quantised inputs — the magnetometer too, at its own rate, for VQF 9D (the runtime's VQF: the native
    library's where it is built)."""
    import can

    from imuedge.core.attitude_filter import AttitudeConfig, fused_attitude
    from imuedge.core.rest_calibration import check_rest
    from imuedge.core.rotations import level_from_accelerometer, quat_angle_rad, quat_conjugate, quat_multiply
    from imuedge.firmware_sim.stream import CanSink, stream_recording

    recording = auv_recording(30.0, seed=5)
    cfg = AttitudeConfig(filter=attitude_filter)
    channel = f"e2e-fused-{attitude_filter}"
    loop = LoopThread(runtime_config(SHIPPED_AUV_MODEL, tmp_path, channel=channel, deadline_s=1.0, attitude=cfg)).start()
    bus = can.Bus(interface="virtual", channel=channel)
    stream_recording(recording, CanSink(bus), speed=0)
    loop.join()
    bus.shutdown()
    out = loop.recording()
    wire = wired(recording, "can")
    window_s = loop.loop.estimator.coefficients.rest_window_s
    q0 = level_from_accelerometer(check_rest(wire, window_s).acc_mean_m_s2)
    offline = fused_attitude(cfg, offline_rates(SHIPPED_AUV_MODEL, wire), wire.acc_m_s2, 1.0 / wire.rate_hz, q0, wire.mag_uT)
    assert not np.any(out.extras["fallback"])
    angle = quat_angle_rad(quat_multiply(quat_conjugate(offline), out.extras["quat_out"]))
    print(f"{attitude_filter}: runtime vs offline fused attitude max {np.max(angle):.2e} rad over {len(angle)} samples")
    assert len(angle) == recording.n_samples and np.max(angle) <= 1e-6


@pytest.fixture(scope="module")
def residual_dpi_model(tiny_uav_dir, tmp_path_factory):
    """A residual DPI-LSTM (stateful) trained here for a few steps on 500 Hz quadrotor data, exported."""
    from imuedge.export.export_model_dir import export_model_dir
    from imuedge.train.config_schema import DataConfig, DpiModelConfig, DpiOptimConfig, DpiTrainConfig
    from imuedge.train.dpi.training import train_dpi

    root = tmp_path_factory.mktemp("residual_dpi")
    train_dpi(DpiTrainConfig(task="dpi", name="r", data=DataConfig(path=str(tiny_uav_dir)), out=str(root / "m"),
                             model=DpiModelConfig(hidden=32, branch_hidden=16, form="stateful", residual=True),
                             optim=DpiOptimConfig(steps=20, lr=3e-3, tbptt_frames=50)), progress=False)
    export_model_dir(root / "m", root / "onnx", (1, 10), allow_worse=True)  # 20 training steps
    return root / "onnx"


@pytest.mark.slow
def test_residual_dpi_runtime_pose_equals_offline_composition(residual_dpi_model, uav_recording_10s, tmp_path):
    """The runtime preintegrates the model's input sample by sample, applies the residual model's corrections
    every 40 frames and composes: its positions equal the offline composition (PyTorch corrections on the same
    wire-quantised inputs, plain preintegration of whole windows, the navigation equations)."""
    import can
    import torch

    from imuedge.core.dpi_pose import DpiPose
    from imuedge.core.model_directory import open_model_directory
    from imuedge.core.rest_calibration import check_rest
    from imuedge.core.rotations import level_from_accelerometer
    from imuedge.core.window_increments import apply_corrections
    from imuedge.export.parity import source_checkpoint
    from imuedge.firmware_sim.stream import CanSink, stream_recording
    from imuedge.train.checkpoint import load_model
    from imuedge.train.evaluation.preintegration import imu_increments
    from imuedge.train.training_data import model_input

    loop = LoopThread(runtime_config(residual_dpi_model, tmp_path, channel="e2e-residual", deadline_s=1.0)).start()
    bus = can.Bus(interface="virtual", channel="e2e-residual")
    stream_recording(uav_recording_10s, CanSink(bus), speed=0)
    loop.join()
    bus.shutdown()
    out = loop.recording()
    assert not np.any(out.extras["fallback"])

    directory = open_model_directory(residual_dpi_model)
    assert directory.manifest.is_residual
    model, _ = load_model(source_checkpoint(directory))
    wire = wired(uav_recording_10s, "can")
    window_s = directory.manifest.input_conventions.rest_window_s
    given = model_input(wire, True, window_s)
    with torch.no_grad():
        translation, rotation, _, _ = model.forward_sequence(torch.from_numpy(given.imu.astype(np.float32))[None])
    w, n, period = model.window_frames, wire.n_samples, 1.0 / wire.rate_hz
    ends = np.arange(w, n + 1, w)
    t = np.arange(n + 1) * period
    imu = np.vstack([given.imu, given.imu[-1:]])  # imu_increments reads frames s … k − 1 of each window
    plain = imu_increments(t, imu[:, :3], imu[:, 3:] - given.specific_force_bias_m_s2, ends - w, ends)
    rows = ends - 1
    tr, rot = translation[0, rows].double().numpy(), rotation[0, rows].double().numpy()
    dq, dv, dp = apply_corrections(plain.dq, plain.dv_m_s, plain.dp_m, tr[:, :3], tr[:, 3:], rot)
    pose = DpiPose(level_from_accelerometer(check_rest(wire, window_s).acc_mean_m_s2))
    offline = []
    for i in range(len(ends)):
        pose.compose(dq[i], dv[i], dp[i], w * period)
        offline.append(pose.position_m.copy())
    index = out.extras["sample_index"].astype(int)
    runtime = out.extras["position_out_m"][np.searchsorted(index, rows)]
    error = np.max(np.abs(runtime - np.array(offline)))
    print(f"residual DPI-LSTM runtime vs offline position: max {error:.2e} m over {len(ends)} windows, "
          f"{np.linalg.norm(offline[-1]):.1f} m travelled")
    assert np.linalg.norm(offline[-1]) > 1.0 and error <= 1e-3
