"""Fuzzing each transport through the real loop: ≥ 100,000 random inputs per transport (fixed seeds) in the
middle of a clean stream. No exception escapes the loop, nothing is counted as a contained error (every
random input is a counted *input* fault), every input is counted, and once the clean stream resumes the
outputs equal a clean run's (the last 15 s, to 1e-5 rad/s)."""

import os
import threading

import numpy as np
import pytest

pytest.importorskip("onnxruntime")

from runtime_harness import SHIPPED_AUV_MODEL, LoopThread, auv_recording, loop_on_slcan_pty, runtime_config  # noqa: E402

# CI: 100,000 per transport with the fixed seeds below. A longer campaign: IMUEDGE_FUZZ_INPUTS=350000
# IMUEDGE_FUZZ_SEED_OFFSET=1 (other inputs than CI's) — the same assertions hold for any count and seed.
FUZZ_INPUTS = int(os.environ.get("IMUEDGE_FUZZ_INPUTS", "100000"))
SEED_OFFSET = int(os.environ.get("IMUEDGE_FUZZ_SEED_OFFSET", "0"))
FUZZ_FROM_SAMPLE, FUZZ_SAMPLES = 1600, 500  # after the 15-s rest; 200 random inputs before each of ~500 samples
COMPARED_TAIL_SAMPLES = 1500
CONTAINED = ("decode_error", "estimate_error", "send_error", "log_error")


@pytest.fixture(scope="module")
def recording():
    return auv_recording(45.0, seed=31)


def _tail_rates(out):
    return out.extras["rate_out_rad_s"][-COMPARED_TAIL_SAMPLES:]


def _random_can_frame(rng):
    import can

    kind = rng.integers(0, 4)
    if kind == 0:  # our own ids, random length and payload
        arbitration_id, extended = int(rng.choice([0x101, 0x102, 0x110, 0x201, 0x210])), False
    elif kind == 1:  # any standard id
        arbitration_id, extended = int(rng.integers(0, 0x800)), False
    elif kind == 2:  # any extended id, J1939 PGNs among them
        arbitration_id, extended = int(rng.choice([0x0CF02A00, 0x08F02D00, int(rng.integers(0, 1 << 29))])), True
    else:  # a remote frame
        return can.Message(arbitration_id=int(rng.integers(0, 0x800)), is_remote_frame=True, dlc=int(rng.integers(0, 9)),
                           is_extended_id=False)
    data = rng.integers(0, 256, size=int(rng.integers(0, 9)), dtype=np.uint8).tobytes()
    return can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=extended)


class _FuzzingPort:
    """Passes the node's frames through; from sample FUZZ_FROM_SAMPLE on, ``per_sample`` random inputs before each
    gyro frame until FUZZ_INPUTS have gone out."""

    def __init__(self, send_real, send_random, per_sample: int):
        self.send_real, self.send_random, self.per_sample = send_real, send_random, per_sample
        self.real_frames = 0
        self.samples = 0  # gyro frames sent: the node's samples (the magnetometer and DVL frames come between)
        self.random_inputs = 0

    def send(self, msg, block=True):
        if msg.arbitration_id == 0x101:
            if self.samples >= FUZZ_FROM_SAMPLE and self.random_inputs < FUZZ_INPUTS:
                for _ in range(self.per_sample):
                    self.send_random()
                    self.random_inputs += 1
            self.samples += 1
        self.real_frames += 1
        return self.send_real(msg)


def _run_virtual(recording, tmp_path, channel, fuzz: bool):
    import can

    from imuedge.firmware_sim.stream import CanSink, stream_recording

    loop = LoopThread(runtime_config(SHIPPED_AUV_MODEL, tmp_path, channel=channel, deadline_s=1.0)).start()
    bus = can.Bus(interface="virtual", channel=channel)
    rng = np.random.default_rng(2026 + SEED_OFFSET)
    port = _FuzzingPort(bus.send, lambda: bus.send(_random_can_frame(rng)), FUZZ_INPUTS // FUZZ_SAMPLES if fuzz else 0)
    stream_recording(recording, CanSink(port), speed=0)
    summary = loop.join(timeout_s=600)
    bus.shutdown()
    return summary, loop.recording(), port


@pytest.fixture(scope="module")
def clean_can(recording, tmp_path_factory):
    return _run_virtual(recording, tmp_path_factory.mktemp("clean"), "fuzz-clean", fuzz=False)


@pytest.mark.slow
def test_fuzzed_can_frames_through_the_loop(recording, clean_can, tmp_path):
    summary, out, port = _run_virtual(recording, tmp_path, "fuzz-can", fuzz=True)
    health = summary["health"]
    print(f"CAN fuzz: {port.random_inputs} random frames; " + ", ".join(f"{k} {v}" for k, v in health.items() if v))
    assert port.random_inputs >= FUZZ_INPUTS
    assert health["frames_in"] == port.real_frames + port.random_inputs  # every frame in is counted once
    assert all(health[k] == 0 for k in CONTAINED), health
    np.testing.assert_allclose(_tail_rates(out), _tail_rates(clean_can[1]), atol=1e-5, rtol=0)


@pytest.mark.slow
def test_fuzzed_slcan_lines_through_the_loop(recording, clean_can, tmp_path):
    """Random lines and bytes from the adapter (frame-like lines with random ids, DLCs and digits, random
    printable runs, lines with no terminator) between the good frames, over a real pty."""
    from imuedge.firmware_sim.stream import CanSink, stream_recording

    adapter, loop = loop_on_slcan_pty(SHIPPED_AUV_MODEL, tmp_path, deadline_s=1.0)
    rng = np.random.default_rng(7 + SEED_OFFSET)
    alphabet = np.frombuffer(b"0123456789ABCDEFabcdef-+ tTrRxXdDbBzZ\x07\r", dtype=np.uint8)

    def random_line():
        n = int(rng.integers(1, 40))
        body = bytes(alphabet[rng.integers(0, len(alphabet), size=n)])
        adapter.send_raw(body if rng.random() < 0.1 else body.replace(b"\r", b"") + b"\r")

    port = _FuzzingPort(adapter.send, random_line, FUZZ_INPUTS // FUZZ_SAMPLES)
    stream_recording(recording, CanSink(port), speed=0)
    summary = loop.join(timeout_s=600)
    adapter.close()
    health = summary["health"]
    print(f"slcan fuzz: {port.random_inputs} random lines; " + ", ".join(f"{k} {v}" for k, v in health.items() if v))
    assert port.random_inputs >= FUZZ_INPUTS
    assert health["bus_error"] == 0 and health["reconnects"] == 0, health  # the port was never closed
    assert all(health[k] == 0 for k in CONTAINED), health
    np.testing.assert_allclose(_tail_rates(loop.recording()), _tail_rates(clean_can[1]), atol=1e-5, rtol=0)


def _run_mavlink(recording, tmp_path, fuzz: bool):
    """The node over MAVLink on a pty; with ``fuzz``, random inputs before each HIGHRES_IMU of the fuzz window:
    random byte runs (start bytes among them) and well-framed HIGHRES_IMU with extreme or random values and
    times (3.4e38, ±inf, NaN, a clock thrown hours either way)."""
    from imuedge.firmware_sim.pty_link import PtyLink
    from imuedge.firmware_sim.stream import MavlinkSink, stream_recording

    tmp_path.mkdir(parents=True, exist_ok=True)
    link_path = tmp_path / "mav"
    link = PtyLink(link_path)
    loop = LoopThread(runtime_config(SHIPPED_AUV_MODEL, tmp_path, transport="mavlink", channel=link_path, deadline_s=1.0))
    loop.start()
    rng = np.random.default_rng(11 + SEED_OFFSET)
    extremes = np.array([3.4e38, -3.4e38, np.inf, -np.inf, np.nan, 0.0, 1e-45, 40.0, -200.0])

    class FuzzingSink(MavlinkSink):
        samples, random_inputs = 0, 0

        def send(self, frame):
            if not isinstance(frame, bytes):
                self.samples += 1
                while fuzz and self.samples > FUZZ_FROM_SAMPLE and self.random_inputs < FUZZ_INPUTS and \
                        self.random_inputs < (self.samples - FUZZ_FROM_SAMPLE) * (FUZZ_INPUTS // FUZZ_SAMPLES):
                    self._random_input(frame[0])
            super().send(frame)

        def _random_input(self, t_usec):
            from imuedge.core.protocol.mavlink_frames import send_imu

            self.random_inputs += 1
            if rng.random() < 0.7:
                data = rng.integers(0, 256, size=int(rng.integers(1, 80)), dtype=np.uint8)
                data[rng.random(len(data)) < 0.05] = 0xFD  # MAVLink 2 start bytes inside the noise
                self.port.write(data.tobytes())
                return
            values = np.where(rng.random(6) < 0.5, rng.choice(extremes, 6), rng.normal(0, 10, 6))
            jump = int(rng.choice([0, -3_600_000_000, 3_600_000_000, int(rng.integers(-10_000, 10_000))]))
            send_imu(self.mav, max(0, t_usec + jump), values[:3], values[3:])

    sink = FuzzingSink(link)
    node = threading.Thread(target=lambda: stream_recording(recording, sink, speed=0))
    node.start()
    node.join()
    summary = loop.join(timeout_s=600)
    link.close()
    return summary, loop.recording(), sink


@pytest.mark.slow
def test_fuzzed_mavlink_bytes_through_the_loop(recording, tmp_path):
    _, clean, _ = _run_mavlink(recording, tmp_path / "clean", fuzz=False)
    summary, out, sink = _run_mavlink(recording, tmp_path / "fuzz", fuzz=True)
    health = summary["health"]
    print(f"MAVLink fuzz: {sink.random_inputs} random inputs; " + ", ".join(f"{k} {v}" for k, v in health.items() if v))
    assert sink.random_inputs >= FUZZ_INPUTS
    assert all(health[k] == 0 for k in CONTAINED), health
    np.testing.assert_allclose(_tail_rates(out), _tail_rates(clean), atol=1e-5, rtol=0)
