"""Reader for PX4 flight logs (``.ulg``) through ``pyulog``, PX4's own parser.

- **IMU**: ``sensor_combined`` — gyro_rad (rad/s) and accelerometer_m_s2 (m/s²) in PX4's body frame, FRD,
  turned to the project's FLU (``core/frame_conventions``); time is the gyro's ``timestamp`` (µs since boot).
  The accelerometer sample is ``accelerometer_timestamp_relative`` µs off it; it is interpolated onto the gyro
  times (both at the logged rate: 100–250 Hz with PX4's default SDLOG_PROFILE; a log with the high-rate
  profile has the full-rate ``sensor_gyro`` / ``sensor_accel`` too, read with ``imu: raw``).
- **Magnetometer** (where logged): ``vehicle_magnetometer`` (``magnetometer_ga``, calibrated), else ``sensor_mag``
  (x/y/z, the driver's, uncalibrated: ``meta['magnetometer']`` says which), gauss FRD → µT FLU, at its own rate on
  the IMU grid; the declination PX4's EKF used (``EKF2_MAG_DECL``, deg) in ``meta['magnetic_declination_deg']``.
- **Reference**: ``vehicle_attitude`` (q, FRD → NED) and ``vehicle_local_position`` (x, y, z NED, m), turned to
  FLU/ENU. This is PX4's EKF2 estimate, not ground truth: it is what the autopilot believed, good to a few
  degrees in flight; ``meta['reference']`` says so and every table made from it should too.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from imuedge.core.errors import DataError
from imuedge.core.frame_conventions import frd_to_flu, ned_to_enu, quat_frd_ned_to_flu_enu
from imuedge.core.recording import Recording
from imuedge.train.datasets.magnetometer_grid import readings_on_grid
from imuedge.train.datasets.nominal_rate import nominal_rate_hz
from imuedge.train.datasets.reference_interp import interpolate_inside, interpolate_reference

TOPICS = ["sensor_combined", "sensor_gyro", "sensor_accel", "vehicle_attitude", "vehicle_local_position",
          "vehicle_magnetometer", "sensor_mag"]
UT_PER_GAUSS = 100.0
REFERENCE_MAX_GAP_S = 0.05  # EKF outputs at 50–100 Hz in logs: a gap over 50 ms is a dropout
REFERENCE_NOTE = "PX4 EKF2 estimate (vehicle_attitude, vehicle_local_position), not ground truth"


def _load(path: Path):
    from pyulog import ULog
    from pyulog.exceptions import ULogException

    try:
        ulog = ULog(str(path), TOPICS)
    except (ULogException, ValueError, OSError, EOFError, IndexError, KeyError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: not a readable PX4 ULog: {type(exc).__name__}: {exc}") from None
    return ulog


def _dataset(ulog, path: Path, name: str):
    found = [d for d in ulog.data_list if d.name == name]
    if not found:
        present = sorted({d.name for d in ulog.data_list}) or ["none of " + ", ".join(TOPICS)]
        raise DataError(f"{path}: no '{name}' messages in the log (logged here: {', '.join(present)})")
    return min(found, key=lambda d: d.multi_id).data


def _vectors(data, path: Path, topic: str, stem: str) -> np.ndarray:
    try:
        return np.stack([np.asarray(data[f"{stem}[{i}]"], float) for i in range(3)], axis=1)
    except KeyError:
        raise DataError(f"{path}: '{topic}' has no field {stem}[0..2] (fields: {sorted(data)})") from None


def _times_s(data, path: Path, topic: str) -> np.ndarray:
    t = np.asarray(data["timestamp"], np.int64)
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        raise DataError(f"{path}: '{topic}' timestamps do not increase at message {int(bad[0]) + 1}")
    return t * 1e-6


def _imu(ulog, path: Path, raw: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if raw:
        gyro, accel = _dataset(ulog, path, "sensor_gyro"), _dataset(ulog, path, "sensor_accel")
        t = _times_s(gyro, path, "sensor_gyro")
        g = np.stack([np.asarray(gyro[a], float) for a in "xyz"], 1)
        t_acc = _times_s(accel, path, "sensor_accel")
        a = np.stack([np.interp(t, t_acc, np.asarray(accel[axis], float)) for axis in "xyz"], 1)
        return t, g, a
    data = _dataset(ulog, path, "sensor_combined")
    t = _times_s(data, path, "sensor_combined")
    g = _vectors(data, path, "sensor_combined", "gyro_rad")
    a = _vectors(data, path, "sensor_combined", "accelerometer_m_s2")
    t_acc = t + np.asarray(data.get("accelerometer_timestamp_relative", np.zeros(len(t))), float) * 1e-6
    order = np.argsort(t_acc, kind="stable")
    return t, g, np.stack([np.interp(t, t_acc[order], a[order, i]) for i in range(3)], 1)


def _magnetometer(ulog, path: Path, t_imu_s: np.ndarray) -> tuple[np.ndarray | None, dict]:
    """(µT FLU on the IMU grid, meta) of the calibrated magnetometer topic, else the raw one; (None, {}) if neither."""
    for topic, stem, note in (("vehicle_magnetometer", "magnetometer_ga", "vehicle_magnetometer (calibrated)"),
                              ("sensor_mag", None, "sensor_mag (the driver's reading, not calibrated)")):
        if any(d.name == topic for d in ulog.data_list):
            data = _dataset(ulog, path, topic)
            t = _times_s(data, path, topic)
            values = (_vectors(data, path, topic, stem) if stem
                      else np.stack([np.asarray(data[a], float) for a in "xyz"], 1))
            mag, merged = readings_on_grid(t_imu_s, t, frd_to_flu(values) * UT_PER_GAUSS)
            meta = {"magnetometer": note, "magnetometer_readings_merged": merged}
            declination = ulog.initial_parameters.get("EKF2_MAG_DECL")
            if declination is not None:
                meta["magnetic_declination_deg"] = float(declination)
            return mag, meta
    return None, {}


def read_px4_ulog(path: str | Path, raw_imu: bool = False, max_gap_s: float = REFERENCE_MAX_GAP_S) -> Recording:
    path = Path(path)
    ulog = _load(path)
    t, gyr, acc = _imu(ulog, path, raw_imu)
    t0 = t[0]
    fields = {}
    if any(d.name == "vehicle_attitude" for d in ulog.data_list):
        att = _dataset(ulog, path, "vehicle_attitude")
        t_att = _times_s(att, path, "vehicle_attitude")
        quat = quat_frd_ned_to_flu_enu(np.stack([np.asarray(att[f"q[{i}]"], float) for i in range(4)], 1))
        position = None
        if any(d.name == "vehicle_local_position" for d in ulog.data_list):
            lpos = _dataset(ulog, path, "vehicle_local_position")
            t_pos = _times_s(lpos, path, "vehicle_local_position")
            position = ned_to_enu(interpolate_inside(t_att, t_pos, np.stack([np.asarray(lpos[a], float) for a in "xyz"], 1)))
        q, p, valid = interpolate_reference(t_att - t0, quat, position, t - t0, max_gap_s)
        fields = {"quat_ref": q, "pos_ref_m": p, "ref_valid": valid, "eval_mask": valid.copy()}
    mag, mag_meta = _magnetometer(ulog, path, t)
    recording = Recording(name=path.stem, source="px4_ulog", rate_hz=nominal_rate_hz(t - t0), t_s=t - t0,
                          gyr_rad_s=frd_to_flu(gyr), acc_m_s2=frd_to_flu(acc), mag_uT=mag, world_frame="ENU (from PX4 NED)",
                          meta={"file": path.name, "t0_boot_s": float(t0), "imu_topic": "sensor_gyro/sensor_accel" if raw_imu
                                else "sensor_combined", "reference": REFERENCE_NOTE if fields else "none", "rest_at_start": False,
                                "body_frame": "FLU (from PX4 FRD)", **mag_meta}, **fields)
    return recording.validate(origin=str(path))
