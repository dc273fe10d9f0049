"""Reader for ArduPilot DataFlash logs (``.bin``) through pymavlink's DataFlash reader (``DFReader_binary``).

- **IMU**: ``IMU`` messages of the first IMU (instance ``I`` = 0; logs before 4.1 have no ``I`` and a separate
  ``IMU2``): GyrX/Y/Z (rad/s) and AccX/Y/Z (m/s²) in ArduPilot's body frame, FRD, turned to the project's FLU.
  Time is ``TimeUS`` (µs since boot). Logged at the IMU rate where INS_LOG_BAT_OPT / the fast-IMU log bit say so,
  else at the main loop rate (25–400 Hz): ``rate_hz`` is what the times say.
- **Magnetometer** (where logged): ``MAG`` of compass 0 (``I`` = 0): MagX/Y/Z (milligauss, body FRD, with
  the compass calibration's offsets applied) → µT FLU, at its own rate on the IMU grid; the declination the
  autopilot used (parameter ``COMPASS_DEC``, rad) in ``meta['magnetic_declination_deg']``.
- **Reference**: ``ATT`` Roll/Pitch/Yaw (deg, Z-Y-X Euler of FRD → NED) and ``XKF1`` (core 0) PN/PE/PD (m,
  NED), turned to FLU/ENU. This is the autopilot's EKF estimate, not ground truth (``meta['reference']``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from imuedge.core.errors import DataError
from imuedge.core.frame_conventions import frd_to_flu, ned_to_enu, quat_frd_ned_to_flu_enu
from imuedge.core.recording import Recording
from imuedge.core.rotations import euler_rpy_to_quat
from imuedge.train.datasets.magnetometer_grid import readings_on_grid
from imuedge.train.datasets.nominal_rate import nominal_rate_hz
from imuedge.train.datasets.reference_interp import interpolate_inside, interpolate_reference

REFERENCE_MAX_GAP_S = 0.1  # ATT at 10–50 Hz in default logs
REFERENCE_NOTE = "ArduPilot EKF estimate (ATT, XKF1), not ground truth"
_IMU_FIELDS = ("GyrX", "GyrY", "GyrZ", "AccX", "AccY", "AccZ")
UT_PER_MILLIGAUSS = 0.1


def _messages(path: Path) -> dict[str, list]:
    """IMU, ATT and XKF1 rows (TimeUS first) of the log, read with pymavlink's DataFlash parser."""
    from pymavlink.DFReader import DFReader_binary

    rows: dict[str, list] = {"IMU": [], "ATT": [], "XKF1": [], "MAG": [], "PARM": []}
    try:
        log = DFReader_binary(str(path))
        while (m := log.recv_match(type=list(rows))) is not None:
            kind = m.get_type()
            if kind == "IMU" and getattr(m, "I", 0) == 0:
                rows[kind].append([m.TimeUS, *(getattr(m, f) for f in _IMU_FIELDS)])
            elif kind == "ATT":
                rows[kind].append([m.TimeUS, m.Roll, m.Pitch, m.Yaw])
            elif kind == "XKF1" and getattr(m, "C", 0) == 0:
                rows[kind].append([m.TimeUS, m.PN, m.PE, m.PD])
            elif kind == "MAG" and getattr(m, "I", 0) == 0:
                rows[kind].append([m.TimeUS, m.MagX, m.MagY, m.MagZ])
            elif kind == "PARM" and m.Name == "COMPASS_DEC":
                rows[kind].append([m.TimeUS, m.Value])
    except (ValueError, OSError, EOFError, IndexError, KeyError, AttributeError, UnicodeDecodeError, TypeError) as exc:
        raise DataError(f"{path}: not a readable ArduPilot DataFlash log: {type(exc).__name__}: {exc}") from None
    return rows


def _times_s(path: Path, kind: str, rows: np.ndarray) -> np.ndarray:
    t = rows[:, 0].astype(np.int64)
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        raise DataError(f"{path}: {kind} TimeUS does not increase at message {int(bad[0]) + 1}")
    return t * 1e-6


def read_ardupilot_dataflash(path: str | Path, max_gap_s: float = REFERENCE_MAX_GAP_S) -> Recording:
    path = Path(path)
    rows = _messages(path)
    if len(rows["IMU"]) < 2:
        raise DataError(f"{path}: fewer than 2 IMU messages of IMU 0 (is the IMU log bit set in LOG_BITMASK?)")
    imu = np.array(rows["IMU"], float)
    t = _times_s(path, "IMU", imu)
    t0 = t[0]
    fields = {}
    if len(rows["ATT"]) >= 2:
        att = np.array(rows["ATT"], float)
        t_att = _times_s(path, "ATT", att)
        quat = quat_frd_ned_to_flu_enu(euler_rpy_to_quat(np.radians(att[:, 1:4])))
        position = None
        if len(rows["XKF1"]) >= 2:
            xkf = np.array(rows["XKF1"], float)
            t_pos = _times_s(path, "XKF1", xkf)
            position = ned_to_enu(interpolate_inside(t_att, t_pos, xkf[:, 1:4]))
        q, p, valid = interpolate_reference(t_att - t0, quat, position, t - t0, max_gap_s)
        fields = {"quat_ref": q, "pos_ref_m": p, "ref_valid": valid, "eval_mask": valid.copy()}
    mag, mag_meta = None, {}
    if rows["MAG"]:
        readings = np.array(rows["MAG"], float)
        mag, merged = readings_on_grid(t, _times_s(path, "MAG", readings), frd_to_flu(readings[:, 1:4]) * UT_PER_MILLIGAUSS)
        mag_meta = {"magnetometer": "MAG, compass 0", "magnetometer_readings_merged": merged}
        if rows["PARM"]:
            mag_meta["magnetic_declination_deg"] = float(np.degrees(rows["PARM"][-1][1]))
    recording = Recording(name=path.stem, source="ardupilot_dataflash", rate_hz=nominal_rate_hz(t - t0), t_s=t - t0,
                          gyr_rad_s=frd_to_flu(imu[:, 1:4]), acc_m_s2=frd_to_flu(imu[:, 4:7]), mag_uT=mag,
                          world_frame="ENU (from ArduPilot NED)",
                          meta={"file": path.name, "t0_boot_s": float(t0), "reference": REFERENCE_NOTE if fields else "none",
                                "rest_at_start": False, "body_frame": "FLU (from ArduPilot FRD)", **mag_meta}, **fields)
    return recording.validate(origin=str(path))
