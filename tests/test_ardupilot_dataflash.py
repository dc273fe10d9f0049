"""The ArduPilot DataFlash reader on .bin logs made to AP_Logger's format and parsed by pymavlink's DFReader:
FRD/NED to FLU/ENU, degrees to a quaternion, the first IMU only, the EKF reference labelled; bad logs are one DataError."""

from __future__ import annotations

import numpy as np
import pytest
from dataflash_files import ATT, IMU, MAG, PARM, XKF1, write_dataflash

from imuedge.core.errors import DataError
from imuedge.core.rotations import quat_rotate
from imuedge.train.datasets.ardupilot_dataflash import read_ardupilot_dataflash
from imuedge.train.datasets.load import find_recordings

BOOT_US = 30_000_000
YAW_RATE_DEG_S = 20.0


def _messages(samples=400, imu_times=None):
    t = imu_times if imu_times is not None else BOOT_US + 2500 * np.arange(samples)  # 400 Hz
    imu = [(int(ti), 0, 0.01, -0.02, np.radians(YAW_RATE_DEG_S), 0.0, 0.0, -9.81) for ti in t]
    imu += [(int(ti) + 1, 1, 9.0, 9.0, 9.0, 9.0, 9.0, 9.0) for ti in t]  # a second IMU: not read
    t_att = np.arange(t[0], t[-1] + 1, 40_000)  # 25 Hz
    att = [(int(ti), 0.0, 5.0, 0.0, 0.0, 0.0, YAW_RATE_DEG_S * (ti - t[0]) * 1e-6) for ti in t_att]
    xkf = [(int(ti), 0, 0.0, 0.0, 0.0, 7.0, -2.0, -3.0) for ti in t_att]
    return {"IMU": (*IMU, imu), "ATT": (*ATT, att), "XKF1": (*XKF1, xkf)}


def test_the_official_parser_reads_the_fixture(tmp_path):
    from pymavlink.DFReader import DFReader_binary

    log = DFReader_binary(str(write_dataflash(tmp_path / "f.bin", _messages())))
    first = log.recv_match(type="IMU")
    assert first.TimeUS == BOOT_US and first.I == 0 and first.GyrZ == pytest.approx(np.radians(YAW_RATE_DEG_S))


def test_ardupilot_frames_units_and_times_become_the_projects(tmp_path):
    path = write_dataflash(tmp_path / "00000042.bin", _messages())
    recording = read_ardupilot_dataflash(path)
    assert recording.n_samples == 400 and recording.rate_hz == 400.0
    np.testing.assert_allclose(recording.t_s, np.arange(400) * 0.0025, atol=1e-12)
    np.testing.assert_allclose(recording.gyr_rad_s[0], [0.01, 0.02, -np.radians(YAW_RATE_DEG_S)], rtol=1e-6)  # FRD → FLU
    np.testing.assert_allclose(recording.acc_m_s2[0], [0.0, 0.0, 9.81], rtol=1e-6)
    inside = recording.t_s <= 0.96  # the last 25-Hz ATT
    assert recording.ref_valid[inside].all()
    np.testing.assert_allclose(recording.pos_ref_m[inside], np.tile([-2.0, 7.0, 3.0], (inside.sum(), 1)), atol=1e-5)  # NED → ENU
    k = 200
    yaw = np.radians(YAW_RATE_DEG_S * recording.t_s[k])
    roll = np.radians(5.0)
    # body left (FLU y) is FRD −y; rolled 5° right wing down, it points west-ish and 5° up: check the nose instead
    np.testing.assert_allclose(quat_rotate(recording.quat_ref[k], np.array([1.0, 0, 0])), [np.sin(yaw), np.cos(yaw), 0], atol=1e-6)
    up_of_body = quat_rotate(recording.quat_ref[k], np.array([0, 0, 1.0]))
    assert up_of_body[2] == pytest.approx(np.cos(roll), abs=1e-6)
    assert "not ground truth" in recording.meta["reference"]
    assert [p for p, _ in find_recordings(path)] == [path]


@pytest.mark.parametrize("case,message", [
    ("no_imu", r"fewer than 2 IMU messages"),
    ("truncated", r"fewer than 2 IMU messages|not a readable ArduPilot DataFlash log"),
    ("non_monotonic", r"IMU TimeUS does not increase at message 101"),
])
def test_malformed_logs_are_one_clear_error(case, message, tmp_path):
    times = None
    if case == "non_monotonic":
        times = BOOT_US + 2500 * np.arange(400)
        times[101] = times[100]  # the same TimeUS twice (the fixture writes in TimeUS order)
    messages = _messages(imu_times=times)
    if case == "no_imu":
        del messages["IMU"]
    path = write_dataflash(tmp_path / "bad.bin", messages)
    if case == "truncated":
        path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(DataError, match=message):
        read_ardupilot_dataflash(path)


def test_the_compass_comes_in_microtesla_flu_at_its_own_rate_with_the_declination(tmp_path):
    """MAG of compass 0 (milligauss, FRD) at 100 Hz under a 400 Hz IMU: µT FLU on every fourth sample, NaN between;
    a second compass is not read; COMPASS_DEC (rad) becomes the recording's declination in degrees."""
    messages = _messages()
    t = BOOT_US + 2500 * np.arange(400)
    mag = [(int(ti), 0, 220.0, 35.0, 410.0) for ti in t[::4]]  # x forward, y right, z down (FRD)
    mag += [(int(ti) + 2, 1, 999.0, 999.0, 999.0) for ti in t[::4]]
    messages.update(MAG=(*MAG, mag), PARM=(*PARM, [(BOOT_US - 1, b"COMPASS_DEC", 0.1)]))
    rec = read_ardupilot_dataflash(write_dataflash(tmp_path / "mag.bin", messages))
    readings = np.isfinite(rec.mag_uT).all(axis=1)
    assert readings.sum() == 100 and np.array_equal(np.flatnonzero(readings), np.arange(0, 400, 4))
    np.testing.assert_allclose(rec.mag_uT[0], [22.0, -3.5, -41.0], rtol=1e-6)  # FLU, µT
    assert rec.meta["magnetic_declination_deg"] == pytest.approx(np.degrees(0.1), rel=1e-6)
    assert rec.meta["magnetometer_readings_merged"] == 0
