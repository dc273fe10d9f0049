"""The compiled per-sample path (runtime/native/sample_path.c) against the pure-Python reference: the same slcan
bytes through a real pty, into ``VehicleLoop`` with ``sample_path: python`` and then ``native``, must give the same
bytes back on the port, the same health counts and the same recording — clean samples, every input fault the
decoder counts, and a few thousand random lines among them."""

from __future__ import annotations

import time

import numpy as np
import pytest

pytest.importorskip("onnxruntime")

from runtime_harness import SHIPPED_AUV_MODEL, auv_recording  # noqa: E402

from imuedge.core.recording_file import read_recording  # noqa: E402

DPI_MODEL = SHIPPED_AUV_MODEL.parents[1] / "dpi_lstm_stateful_sim_uav" / "onnx"
# depend on the machine, not on the bytes: a late step; a silence; a write pyserial finished after its 2-ms timeout
# while the process was descheduled (it counts tx_overflow though every byte went out: the bytes are compared)
TIMING_COUNTS = ("deadline_miss", "fallback_steps", "stale", "tx_overflow")


def _recording(model, seconds: float, seed: int):
    """A simulated recording at the model's rate: the AUV preset for UGDN, the racing quadrotor's for DPI-LSTM."""
    if model == SHIPPED_AUV_MODEL:
        return auv_recording(seconds, seed)
    from imuedge.firmware_sim.generate import simulate_sequence
    from imuedge.firmware_sim.imu_error_model import draw_unit
    from imuedge.firmware_sim.scenarios import scenario

    sc = scenario("uav")
    a, c = np.random.SeedSequence(seed).spawn(2)
    return simulate_sequence(sc, seconds / 60.0, c, draw_unit(sc.imu(), np.random.default_rng(a)), None, f"uav_{seed}")


_RANDOM_LINE_BYTES = np.frombuffer(b"0123456789ABCDEFabcdef-+ tTrRxXdDbBzZ\x07\r", dtype=np.uint8)


def with_random_lines(chunk: bytes, rng) -> bytes:
    """``chunk`` after one to five random runs of slcan-ish bytes, most of them ended as lines."""
    for _ in range(int(rng.integers(1, 6))):
        body = bytes(_RANDOM_LINE_BYTES[rng.integers(0, len(_RANDOM_LINE_BYTES), size=int(rng.integers(1, 40)))])
        chunk = (body if rng.random() < 0.1 else body.replace(b"\r", b"") + b"\r") + chunk
    return chunk


def _chunks(recording, with_faults: bool, seed: int = 5) -> list[bytes]:
    """The node's bytes, one chunk per sample: its two frames as the simulated adapter writes them, and (with_faults)
    every fault kind the decoder counts, and random lines, in front of some."""
    from imuedge.firmware_sim.slcan_adapter import slcan_line
    from imuedge.firmware_sim.stream import CanSink

    sink = CanSink(None)
    rng = np.random.default_rng(seed)
    faults = [b"hello\r", b"t10181234\r", b"t1G18" + b"0" * 16 + b"\r", b"Z" * 300, b"\x07", b"\r", b"z\r",
              b"t7FF2ABCD\r", b"t2018" + b"1" * 16 + b"\r", b"r1018\r", b"T0CF02A808" + b"7D" * 8 + b"\r",
              b"t1014ABCDEF01\r", b"t1108" + b"00" * 8 + b"\r", b"t1" + bytes([0xC3, 0xA9]) + b"8\r",
              b"x0CF02D80" + b"8" + b"00" * 8 + b"\r"]
    chunks = []
    for k in range(recording.n_samples):
        gyro, accel = (slcan_line(f) for f in sink.sample_frames(k, recording.t_s[k], recording.gyr_rad_s[k], recording.acc_m_s2[k]))
        chunk = gyro + accel
        if with_faults and k > 1600:
            if k % 37 == 0:
                chunk = faults[(k // 37) % len(faults)] + chunk
            if k % 101 == 0:
                chunk = gyro  # the accel half lost: missing_half on the next gyro
            if k % 103 == 0:
                chunk = accel + gyro + accel  # an accel without its gyro first
            if k % 211 == 0:
                chunk = b"d1018" + gyro[5:]  # the gyro as a CAN FD frame
            if k % 307 == 0:
                chunk = chunk + chunk  # the sample twice: a duplicate
            if k % 5 == 0:
                chunk = with_random_lines(chunk, rng)
        chunks.append(chunk)
    return chunks


def _run(model, chunks, sample_path: str, tmp_path, prepare=None, **can_fields):
    """(bytes the loop wrote, its summary, its recording, its CAN log) for ``chunks`` written one at a time, each read
    to the end; ``prepare(loop)`` before the first; ``can_fields``: more of the source's ``CanSourceConfig``."""
    from imuedge.firmware_sim.slcan_adapter import SlcanAdapter
    from imuedge.runtime.runtime_config import CanSourceConfig, EstimatorConfig, LogConfig, RuntimeConfig, SourceConfig
    from imuedge.runtime.vehicle_loop import VehicleLoop

    tmp_path.mkdir(parents=True, exist_ok=True)
    adapter = SlcanAdapter(tmp_path / "slcan")
    can = CanSourceConfig(interface="slcan", channel=str(tmp_path / "slcan"),
                          options={"sleep_after_open": 0, "tty_baudrate": 3_000_000}, **can_fields)
    loop = VehicleLoop(RuntimeConfig(model=str(model), source=SourceConfig(transport="can", can=can), sample_path=sample_path,
                                     estimator=EstimatorConfig(deadline_s=5.0),
                                     log=LogConfig(recording=str(tmp_path / "r.imurec.npz"), can_log=str(tmp_path / "frames.blf"))))
    assert loop.link.sample_path["used"] == sample_path, loop.link.sample_path
    if prepare is not None:
        prepare(loop)
    loop.link.recv(0.0)
    assert adapter.wait_open(5.0)
    adapter.link.read_available()  # the host's open commands
    wrote = feed_chunks(loop, adapter.link, chunks)
    summary = loop.finish()
    adapter.close()
    return wrote, summary, read_recording(tmp_path / "r.imurec.npz"), tmp_path / "frames.blf"


def feed_chunks(loop, port, chunks) -> bytes:
    """``chunks`` written to the node's end of ``port`` one at a time, the loop run on each until it has read all of
    it; what the loop wrote back meanwhile."""
    wrote = bytearray()
    for chunk in chunks:
        port.write(chunk)
        deadline = time.monotonic() + 1.0
        while port.waiting_at_reader() < len(chunk) and time.monotonic() < deadline:
            time.sleep(0.0001)  # the whole chunk readable at once, as it is on both paths' first read
        while True:
            item = loop._receive(0.002)
            if item is None:
                if not loop.link.has_buffered() or time.monotonic() > deadline:
                    break
                continue
            loop._handle(item, time.perf_counter())
        wrote += port.read_available()
    return bytes(wrote)


def _assert_same_run(python_run, native_run):
    wrote_python, summary_python, rec_python, can_log_python = python_run
    wrote_native, summary_native, rec_native, can_log_native = native_run
    lines_python, lines_native = wrote_python.split(b"\r"), wrote_native.split(b"\r")
    output_lines = [line for line in lines_python if line[:4] in (b"t201", b"t202", b"t203")]
    assert len(output_lines) > 1000
    assert [x for x in lines_python if x[:4] != b"t210"] == [x for x in lines_native if x[:4] != b"t210"]  # health frames: timed
    assert_same_can_log(can_log_python, can_log_native, len(output_lines))
    return assert_same_counts_and_recording(summary_python, rec_python, summary_native, rec_native)


def assert_same_can_log(path_python, path_native, outputs_sent: int) -> None:
    """The two paths' CAN logs hold the same frames in the same order (but the health frames, which go out on a
    timer), each as python-can's bus gave it, stamped by the wall clock in order."""
    import can

    from imuedge.core.protocol.can_frames import CanCodec

    health_id = CanCodec().health.frame_id

    def frames(path):
        logged = list(can.LogReader(path))
        stamps = np.array([m.timestamp for m in logged])
        assert np.all(np.diff(stamps) >= -1e-3), path  # in the order they came and went (BLF keeps 10 µs)
        return [(m.arbitration_id, m.is_extended_id, m.is_remote_frame, m.is_fd, m.bitrate_switch, m.dlc, bytes(m.data),
                 m.is_rx) for m in logged if m.arbitration_id != health_id]

    python, native = frames(path_python), frames(path_native)
    assert sum(1 for f in python if not f[-1]) == outputs_sent
    assert python == native


def assert_same_counts_and_recording(summary_python, rec_python, summary_native, rec_native) -> dict:
    """The two paths' health counts (but those that depend on the machine's timing) and recordings are equal; the
    Python path's health."""
    counts_python = {k: v for k, v in summary_python["health"].items() if k not in (*TIMING_COUNTS, "total_faults", "mode")}
    counts_native = {k: v for k, v in summary_native["health"].items() if k not in (*TIMING_COUNTS, "total_faults", "mode")}
    assert counts_python == counts_native
    # the compiled loop took the usual samples on the native side (the Python path has none)
    assert summary_python["compiled_loop"] is None
    assert summary_native["compiled_loop"]["samples"] >= 0.2 * summary_native["health"]["outputs_sent"], summary_native
    assert rec_python.n_samples == rec_native.n_samples > 1000
    np.testing.assert_array_equal(rec_python.gyr_rad_s, rec_native.gyr_rad_s)
    np.testing.assert_array_equal(rec_python.acc_m_s2, rec_native.acc_m_s2)
    np.testing.assert_array_equal(rec_python.t_s, rec_native.t_s)
    for key in rec_python.extras:
        if "latency" not in key:
            np.testing.assert_array_equal(rec_python.extras[key], rec_native.extras[key], err_msg=key)
    return summary_python["health"]


@pytest.mark.parametrize("model", [SHIPPED_AUV_MODEL, DPI_MODEL], ids=["ugdn_auv", "dpi_lstm_position"])
def test_the_compiled_path_writes_the_same_bytes_counts_and_recording_as_python(native_library, model, tmp_path):
    recording = _recording(model, 26.0 if model == SHIPPED_AUV_MODEL else 12.0, seed=41)
    chunks = _chunks(recording, with_faults=False)
    _assert_same_run(_run(model, chunks, "python", tmp_path / "python"), _run(model, chunks, "native", tmp_path / "native"))


def test_every_input_fault_and_random_lines_are_counted_as_python_counts_them(native_library, tmp_path):
    recording = auv_recording(40.0, seed=43)
    chunks = _chunks(recording, with_faults=True)
    health = _assert_same_run(_run(SHIPPED_AUV_MODEL, chunks, "python", tmp_path / "python"),
                              _run(SHIPPED_AUV_MODEL, chunks, "native", tmp_path / "native"))
    for kind in ("malformed_line", "unknown_id", "bad_dlc", "missing_half", "duplicate", "ignored_output_frames"):
        assert health[kind] > 0, (kind, health)


def test_a_run_whose_start_up_rest_is_rejected_takes_the_compiled_loop_with_the_same_bytes(native_library, tmp_path):
    """The vehicle rocks while it powers up (a boat at the quay): the rest calibration is refused, the run goes on
    in mode uncalibrated — on the compiled loop, with the pure-Python path's bytes, counts, CAN log and recording."""
    recording = auv_recording(40.0, seed=44)
    rocking = recording.t_s < recording.t_s[0] + 10.0
    recording.gyr_rad_s[rocking, 0] += 0.3 * np.sin(2 * np.pi * 0.5 * recording.t_s[rocking])
    chunks = _chunks(recording, with_faults=False)
    health = _assert_same_run(_run(SHIPPED_AUV_MODEL, chunks, "python", tmp_path / "python"),
                              _run(SHIPPED_AUV_MODEL, chunks, "native", tmp_path / "native"))
    assert health["rest_rejected"] == 1, health


def test_sample_path_native_without_the_library_is_a_config_error_naming_it(tmp_path, monkeypatch):
    from imuedge.core.errors import ConfigError
    from imuedge.runtime.health import Health
    from imuedge.runtime.links import open_link
    from imuedge.runtime.runtime_config import CanSourceConfig, RuntimeConfig, SourceConfig

    monkeypatch.setenv("IMUEDGE_SAMPLE_PATH_LIB", str(tmp_path / "absent.so"))
    monkeypatch.setattr("imuedge.runtime.native.library.candidate_paths", lambda: [tmp_path / "absent.so"])
    can = CanSourceConfig(interface="slcan", channel=str(tmp_path / "slcan"))
    cfg = RuntimeConfig(model=str(SHIPPED_AUV_MODEL), source=SourceConfig(transport="can", can=can), sample_path="native")
    with pytest.raises(ConfigError, match="sample_path: native cannot run: no compiled sample path"):
        open_link(cfg, Health(), 0.01)
    cfg.sample_path = "auto"
    link = open_link(cfg, Health(), 0.01)
    assert link.sample_path["used"] == "python" and "imuedge build-native" in link.sample_path["why"]
