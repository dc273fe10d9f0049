"""The PX4 ULog reader on logs made to the ULog specification and parsed by pyulog (PX4's parser): FRD/NED to the
project's FLU/ENU, µs timestamps, the EKF reference labelled as such; malformed logs are one clear DataError."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pyulog")

from ulog_files import (  # noqa: E402
    SENSOR_COMBINED,
    SENSOR_MAG,
    VEHICLE_ATTITUDE,
    VEHICLE_LOCAL_POSITION,
    VEHICLE_MAGNETOMETER,
    write_ulog,
)

from imuedge.core.errors import DataError  # noqa: E402
from imuedge.core.rotations import quat_rotate  # noqa: E402
from imuedge.train.datasets.load import find_recordings  # noqa: E402
from imuedge.train.datasets.px4_ulog import read_px4_ulog  # noqa: E402

BOOT_US = 12_000_000  # the log starts 12 s after boot
YAW_RATE = 0.3


def _topics(samples=500, stamps_us=None, drop=()):
    t_us = stamps_us if stamps_us is not None else BOOT_US + 4000 * np.arange(samples)  # 250 Hz
    n = len(t_us)
    gyro = np.tile([0.1, -0.2, YAW_RATE], (n, 1))  # FRD: yaw rate about down
    accel = np.tile([0.0, 0.0, -9.81], (n, 1))  # level at rest: specific force up = −z in FRD
    combined = {"timestamp": t_us, "gyro_rad": gyro, "gyro_integral_dt": np.full(n, 4000), "accelerometer_timestamp_relative": np.zeros(n),
                "accelerometer_m_s2": accel, "accelerometer_integral_dt": np.full(n, 4000), "accelerometer_clipping": np.zeros(n)}
    t_att = np.arange(t_us[0], t_us[-1] + 1, 10_000)  # 100 Hz
    yaw = YAW_RATE * (t_att - t_us[0]) * 1e-6
    attitude = {"timestamp": t_att, "timestamp_sample": t_att, "q": np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], 1)}
    t_pos = np.arange(t_us[0], t_us[-1] + 1, 20_000)  # 50 Hz
    local = {"timestamp": t_pos, "x": 3.0 + 0 * t_pos, "y": 4.0 + 0 * t_pos, "z": -10.0 + 0 * t_pos}  # 10 m up
    topics = {"sensor_combined": (SENSOR_COMBINED, combined), "vehicle_attitude": (VEHICLE_ATTITUDE, attitude),
              "vehicle_local_position": (VEHICLE_LOCAL_POSITION, local)}
    return {k: v for k, v in topics.items() if k not in drop}


def test_the_official_parser_reads_the_fixture(tmp_path):
    from pyulog import ULog

    ulog = ULog(str(write_ulog(tmp_path / "f.ulg", _topics())))
    combined = ulog.get_dataset("sensor_combined").data
    assert len(combined["timestamp"]) == 500 and combined["gyro_rad[2]"][0] == pytest.approx(YAW_RATE)
    assert not ulog.file_corruption


def test_px4_frames_and_times_become_the_projects(tmp_path):
    path = write_ulog(tmp_path / "flight.ulg", _topics())
    recording = read_px4_ulog(path)
    assert recording.n_samples == 500 and recording.rate_hz == 250.0
    np.testing.assert_allclose(recording.t_s, np.arange(500) * 0.004, atol=1e-12)
    np.testing.assert_allclose(recording.gyr_rad_s[0], [0.1, 0.2, -YAW_RATE], rtol=1e-6)  # FRD → FLU
    np.testing.assert_allclose(recording.acc_m_s2[0], [0.0, 0.0, 9.81], rtol=1e-6)
    valid = recording.ref_valid
    assert valid[:-2].all()  # the last two IMU samples come after the last 100-Hz attitude
    inside = recording.t_s <= 1.98  # the last 50-Hz position: not extrapolated (NaN after it)
    np.testing.assert_allclose(recording.pos_ref_m[inside], np.tile([4.0, 3.0, 10.0], (inside.sum(), 1)), atol=1e-5)  # NED → ENU
    assert np.isnan(recording.pos_ref_m[~inside]).all()
    k = 300
    yaw = YAW_RATE * recording.t_s[k]  # from north toward east
    np.testing.assert_allclose(quat_rotate(recording.quat_ref[k], np.array([1.0, 0, 0])), [np.sin(yaw), np.cos(yaw), 0], atol=1e-6)
    assert "not ground truth" in recording.meta["reference"]
    assert [p for p, _ in find_recordings(path)] == [path]


@pytest.mark.parametrize("case,message", [
    ("no_imu", r"no 'sensor_combined' messages in the log \(logged here: vehicle_attitude, vehicle_local_position\)"),
    ("truncated", r"not a readable PX4 ULog|'sensor_combined' timestamps|no 'sensor_combined'"),
    ("not_ulog", r"not a readable PX4 ULog"),
    ("non_monotonic", r"'sensor_combined' timestamps do not increase at message 201"),
])
def test_malformed_logs_are_one_clear_error(case, message, tmp_path):
    stamps = None
    if case == "non_monotonic":
        stamps = BOOT_US + 4000 * np.arange(500)
        stamps[201] = stamps[200]
    path = write_ulog(tmp_path / "bad.ulg", _topics(stamps_us=stamps, drop=("sensor_combined",) if case == "no_imu" else ()))
    if case == "truncated":
        path.write_bytes(path.read_bytes()[:300])  # inside the definitions
    if case == "not_ulog":
        path.write_bytes(b"PK\x03\x04 not a log at all" * 10)
    with pytest.raises(DataError, match=message):
        read_px4_ulog(path)


@pytest.mark.parametrize("topic", ["vehicle_magnetometer", "sensor_mag"])
def test_the_magnetometer_comes_in_microtesla_flu_at_its_own_rate(tmp_path, topic):
    """The calibrated vehicle_magnetometer (else the driver's sensor_mag, said in the meta), gauss FRD at 50 Hz under
    a 250 Hz IMU: µT FLU on the IMU sample at or after each reading, NaN between."""
    topics = _topics()
    t_mag = BOOT_US + 20_000 * np.arange(100) + 1000  # 50 Hz, 1 ms after an IMU sample
    n = len(t_mag)
    field_frd_ga = np.tile([0.22, 0.035, 0.41], (n, 1))
    if topic == "vehicle_magnetometer":
        topics[topic] = (VEHICLE_MAGNETOMETER, {"timestamp": t_mag, "timestamp_sample": t_mag, "device_id": np.zeros(n),
                                                "magnetometer_ga": field_frd_ga})
    else:
        topics[topic] = (SENSOR_MAG, {"timestamp": t_mag, "timestamp_sample": t_mag, "device_id": np.zeros(n),
                                      "x": field_frd_ga[:, 0], "y": field_frd_ga[:, 1], "z": field_frd_ga[:, 2]})
    rec = read_px4_ulog(write_ulog(tmp_path / "mag.ulg", topics))
    readings = np.flatnonzero(np.isfinite(rec.mag_uT).all(axis=1))
    assert np.array_equal(readings, 5 * np.arange(100) + 1)  # the IMU sample after each reading
    np.testing.assert_allclose(rec.mag_uT[readings[0]], [22.0, -3.5, -41.0], rtol=1e-6)
    assert rec.meta["magnetometer"].startswith(topic) and ("not calibrated" in rec.meta["magnetometer"]) == (topic == "sensor_mag")
