"""The compiled MAVLink path (runtime/native/mavlink_path.c) against the pure-Python reference (pymavlink): the same
bytes through a real pty, into ``VehicleLoop`` with ``sample_path: python`` and then ``native``, must give the same
bytes back on the port, the same health counts and the same recording — clean samples with the magnetometer, and
a hostile stream: every fault the decoder counts, MAVLink 1 and signed frames, other messages, bad CRCs, cut and
padded payloads, values beyond float32, and random bytes with start markers among them."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("onnxruntime")
pytest.importorskip("pymavlink")

from runtime_harness import SHIPPED_AUV_MODEL  # noqa: E402
from test_native_sample_path import TIMING_COUNTS, assert_same_counts_and_recording, feed_chunks  # noqa: E402

from imuedge.core.recording_file import read_recording  # noqa: E402

DPI_MODEL = SHIPPED_AUV_MODEL.parents[1] / "dpi_lstm_stateful_sim_uav" / "onnx"


class _Bytes:
    def __init__(self):
        self.data = bytearray()

    def write(self, data: bytes) -> None:
        self.data += data


def _uav_recording(seconds: float, seed: int):
    from imuedge.firmware_sim.generate import simulate_sequence
    from imuedge.firmware_sim.imu_error_model import draw_unit
    from imuedge.firmware_sim.scenarios import scenario

    sc = scenario("uav")
    a, c = np.random.SeedSequence(seed).spawn(2)
    return simulate_sequence(sc, seconds / 60.0, c, draw_unit(sc.imu(), np.random.default_rng(a)), None, f"uav_{seed}")


def _hostile(mav, out: _Bytes, rng, k: int, t_usec: int, gyr, acc) -> None:
    """One of the inputs a broken or foreign node sends, before sample ``k``'s own HIGHRES_IMU."""
    from imuedge.core.protocol.mavlink_frames import send_imu

    kind = k % 13
    if kind == 0:  # random bytes, start markers among them
        data = rng.integers(0, 256, size=int(rng.integers(1, 80)), dtype=np.uint8)
        data[rng.random(len(data)) < 0.08] = 0xFD
        out.write(data.tobytes())
    elif kind == 1:  # a HIGHRES_IMU whose CRC is wrong
        send_imu(mav, t_usec, gyr, acc)
        out.data[-1] ^= 0x5A
    elif kind == 2:  # another IMU on the link, and our own corrected rate echoed back
        send_imu(mav, t_usec, gyr, acc, imu_id=2)
        send_imu(mav, t_usec, gyr, acc, imu_id=1)
    elif kind == 3:  # fields_updated without every gyro and accel axis
        send_imu(mav, t_usec, gyr, acc, fields_updated=0x07)
    elif kind == 4:  # values no sensor gives: NaN, beyond the range, beyond float32
        send_imu(mav, t_usec, [np.nan, 0.0, 0.0], acc)
        send_imu(mav, t_usec, [40.0, 0.0, 0.0], acc)
        send_imu(mav, t_usec, gyr, [3.4e38, 0.0, np.inf])
    elif kind == 5:  # the sample twice, and one from the past
        send_imu(mav, t_usec, gyr, acc)
        send_imu(mav, max(0, t_usec - 10_000), gyr, acc)
    elif kind == 6:  # other messages: a heartbeat, an unknown id (a frame of it by hand)
        mav.heartbeat_send(6, 8, 0, 0, 4)
        out.write(bytes([0xFD, 3, 0, 0, 7, 1, 1, 0x39, 0x30, 0x00, 1, 2, 3, 0xAA, 0xBB]))
    elif kind == 7:  # a MAVLink 1 HIGHRES_IMU (pymavlink decodes it: the Python decoder takes it)
        mav.send(mav.highres_imu_encode(t_usec + 1, *acc, *gyr, 0, 0, 0, 0, 0, 0, 0, 0x3F, 0), force_mavlink1=True)
    elif kind == 8:  # a signed frame (incompat flag 1, 13 signature bytes)
        start = len(out.data)
        send_imu(mav, t_usec, gyr, acc)
        out.data[start + 2] |= 0x01
        out.write(bytes(range(13)))
    elif kind == 9:  # a frame cut short by a lost byte, then a frame with a bad incompat flag
        send_imu(mav, t_usec, gyr, acc)
        del out.data[-5]
        start = len(out.data)
        send_imu(mav, t_usec, gyr, acc)
        out.data[start + 2] = 0x04
    elif kind == 10:  # the magnetometer fields marked, one of them NaN
        send_imu(mav, t_usec, gyr, acc, mag_flu_uT=np.array([20.0, np.nan, -40.0]))
    elif kind == 11:  # a payload longer than HIGHRES_IMU's (pymavlink cuts it): length byte raised, CRC kept wrong
        start = len(out.data)
        send_imu(mav, t_usec, gyr, acc)
        out.data[start + 1] += 2
        out.write(b"\x00\x00")


def _stream(recording, hostile: bool, seed: int = 3) -> list[bytes]:
    """One chunk per sample as the node writes it: HIGHRES_IMU with the magnetometer every 5th sample (and, with
    ``hostile``, one hostile input before most samples after the rest window)."""
    from imuedge.core.protocol.mavlink_frames import new_mavlink, send_imu

    out = _Bytes()
    mav = new_mavlink(out, 1, 1)
    rng = np.random.default_rng(seed)
    chunks = []
    for k in range(recording.n_samples):
        t_usec = int(round(recording.t_s[k] * 1e6))
        gyr, acc = recording.gyr_rad_s[k], recording.acc_m_s2[k]
        if hostile and k > 1600 and k % 4:
            _hostile(mav, out, rng, k, t_usec, gyr, acc)
        if not (hostile and k > 1600 and k % 97 == 0):  # a lost sample now and then
            send_imu(mav, t_usec, gyr, acc, mag_flu_uT=np.array([21.0, -3.0, -40.0]) if k % 5 == 0 else None)
        chunks.append(bytes(out.data))
        out.data.clear()
    return chunks


def _run(model, chunks, sample_path: str, tmp_path, prepare=None):
    """(bytes the loop wrote, its summary, its recording) for ``chunks`` written one at a time, each read to the end;
    ``prepare(loop)`` before the first."""
    from imuedge.firmware_sim.pty_link import PtyLink
    from imuedge.runtime.runtime_config import EstimatorConfig, LogConfig, MavlinkSourceConfig, RuntimeConfig, SourceConfig
    from imuedge.runtime.vehicle_loop import VehicleLoop

    tmp_path.mkdir(parents=True, exist_ok=True)
    link = PtyLink(tmp_path / "mav")
    source = SourceConfig(transport="mavlink", mavlink=MavlinkSourceConfig(device=str(tmp_path / "mav")))
    loop = VehicleLoop(RuntimeConfig(model=str(model), source=source, sample_path=sample_path,
                                     estimator=EstimatorConfig(deadline_s=5.0), log=LogConfig(recording=str(tmp_path / "r.imurec.npz"))))
    assert loop.link.sample_path["used"] == sample_path, loop.link.sample_path
    loop.link.recv(0.0)
    assert loop.link.connected
    if prepare is not None:
        prepare(loop)
    wrote = feed_chunks(loop, link, chunks)
    summary = loop.finish()
    wrote += link.read_available()  # the closing heartbeat
    link.close()
    return wrote, summary, read_recording(tmp_path / "r.imurec.npz")


def _messages(wrote: bytes) -> dict[str, int]:
    from imuedge.core.protocol.mavlink_frames import new_mavlink

    counts: dict[str, int] = {}
    for msg in new_mavlink(_Bytes(), 1, 1).parse_buffer(wrote) or []:
        counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
    return counts


def _assert_same_run(python_run, native_run) -> dict:
    wrote_python, summary_python, rec_python = python_run
    wrote_native, summary_native, rec_native = native_run
    sent = _messages(wrote_python)
    assert sent.get("ATTITUDE_QUATERNION", 0) > 1000 and "BAD_DATA" not in sent, sent
    assert wrote_python == wrote_native  # every output message, its sequence number and the closing heartbeat
    return assert_same_counts_and_recording(summary_python, rec_python, summary_native, rec_native)


def test_the_compiled_mavlink_path_writes_the_same_bytes_counts_and_recording_as_pymavlink(native_library, tmp_path):
    chunks = _stream(_uav_recording(8.0, seed=41), hostile=False)
    health = _assert_same_run(_run(DPI_MODEL, chunks, "python", tmp_path / "python"),
                              _run(DPI_MODEL, chunks, "native", tmp_path / "native"))
    from imuedge.runtime.health import FAULT_CODES

    faults = {k: health[k] for k in FAULT_CODES if health[k] and k not in TIMING_COUNTS}
    assert health["mag_frames"] > 0 and not faults, health


def test_a_hostile_mavlink_stream_is_counted_as_pymavlink_counts_it(native_library, tmp_path):
    chunks = _stream(_uav_recording(10.0, seed=43), hostile=True)
    health = _assert_same_run(_run(DPI_MODEL, chunks, "python", tmp_path / "python"),
                              _run(DPI_MODEL, chunks, "native", tmp_path / "native"))
    for kind in ("bad_dlc", "not_updated", "non_finite", "saturated", "duplicate", "other_imu_frames",
                 "ignored_output_frames", "lost_samples"):
        assert health[kind] > 0, (kind, health)


def test_the_compiled_mavlink_path_is_chosen_for_a_device_and_not_for_a_url_port(native_library):
    from imuedge.runtime.native.selection import choose_sample_path
    from imuedge.runtime.runtime_config import MavlinkSourceConfig, RuntimeConfig, SourceConfig

    cfg = RuntimeConfig(model=str(DPI_MODEL), source=SourceConfig(transport="mavlink", mavlink=MavlinkSourceConfig(device="/dev/ttyAMA0")))
    assert choose_sample_path(cfg)[1] == "native"
    cfg.source.mavlink.device = "socket://localhost:5760"
    library, used, why = choose_sample_path(cfg)
    assert library is None and used == "python" and "URL port" in why
