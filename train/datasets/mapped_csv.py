"""Any IMU CSV, through a column map: ``NAME.columns.yaml`` beside ``NAME.csv`` says which columns hold what,
in which units and frames — for the logs no other reader knows.

```yaml
time: {column: timestamp_us, unit: us}          # s, ms, us or ns
gyr: {columns: [gx, gy, gz], unit: deg/s}        # rad/s or deg/s
acc: {columns: [ax, ay, az], unit: g}            # m/s^2 or g (9.80665 m/s²)
quat_ref: {columns: [qw, qx, qy, qz]}            # optional reference attitude, body → world, listed w x y z
pos_ref: {columns: [px, py, pz], unit: m}        # optional reference position (m or mm)
mag: {columns: [mx, my, mz], unit: uT}           # optional magnetometer, body frame (uT, nT, gauss, mgauss, T)
declination_deg: 4.5                              # optional: the site's declination (magnetic north east of true)
frames: {body: FRD, world: NED}                  # optional: FLU/ENU (default) or FRD/NED (PX4, ArduPilot)
eval_mask: {column: movement}                     # optional: rows errors are computed over (1 or 0)
rest_at_start: true                               # optional: the log starts at rest (rest calibration may use it)
rate_hz: 200                                      # optional: the IMU's nominal rate (default: measured from the times)
limits: {gyro_rad_s: 34.9, accel_m_s2: 156.9}     # optional: the sensor's full scale (here 2,000 °/s, 16 g)
```

The reference is slerped onto the IMU rows where it is given on its own rows (NaN elsewhere: a CSV that
merges streams), and masked where the nearest reference row is farther than ``max_gap_s``. The magnetometer's
rows (on IMU rows or its own) go to the IMU row at or after their time, NaN between: at its own rate.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from imuedge.core.config import safe_load_yaml
from imuedge.core.errors import ConfigError, DataError
from imuedge.core.frame_conventions import frd_to_flu, ned_to_enu, quat_frd_ned_to_flu_enu
from imuedge.core.recording import Recording
from imuedge.core.sensor_limits import WIDEST_IMU, SensorLimits
from imuedge.train.datasets.csv_table import check_finite_rows, check_increasing, read_csv_columns
from imuedge.train.datasets.magnetometer_grid import readings_on_grid
from imuedge.train.datasets.nominal_rate import nominal_rate_hz
from imuedge.train.datasets.reference_interp import DEFAULT_MAX_GAP_S, interpolate_reference

MAP_SUFFIX = ".columns.yaml"
TIME_UNITS_S = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
GYR_UNITS = {"rad/s": 1.0, "deg/s": np.pi / 180.0}
ACC_UNITS = {"m/s^2": 1.0, "g": 9.80665}
POS_UNITS = {"m": 1.0, "mm": 1e-3}
MAG_UNITS = {"uT": 1.0, "nT": 1e-3, "gauss": 100.0, "mgauss": 0.1, "T": 1e6}
_KEYS = {"time", "gyr", "acc", "quat_ref", "pos_ref", "mag", "declination_deg", "frames", "rate_hz", "limits",
         "eval_mask", "rest_at_start"}


def column_map_for(csv_path: Path) -> Path:
    return csv_path.with_name(csv_path.stem + MAP_SUFFIX)


def _entry(where: Path, spec: dict, key: str, width: int, units: dict | None, required: bool = True):
    """(column names, scale) of one map entry, checked."""
    entry = spec.get(key)
    if entry is None:
        if required:
            raise DataError(f"{where}: '{key}' is required")
        return None, 1.0
    if not isinstance(entry, dict):
        raise DataError(f"{where}: '{key}' must be a mapping with columns (and unit)")
    columns = [entry["column"]] if width == 1 and "column" in entry else entry.get("columns")
    if not isinstance(columns, list) or len(columns) != width or not all(isinstance(c, str) for c in columns):
        raise DataError(f"{where}: '{key}' needs {width} column name{'s' if width > 1 else ''}, got {columns!r}")
    if units is None:
        return columns, 1.0
    unit = entry.get("unit", next(iter(units)))
    if unit not in units:
        raise DataError(f"{where}: '{key}.unit' is {unit!r}; one of {list(units)}")
    return columns, units[unit]


def _sensor_limits(map_path: Path, spec: dict) -> SensorLimits:
    limits = spec.get("limits") or {}
    if not isinstance(limits, dict) or set(limits) - {"gyro_rad_s", "accel_m_s2"}:
        raise DataError(f"{map_path}: limits is {limits!r}; a mapping {{gyro_rad_s: N, accel_m_s2: N}} (the sensor's full scale)")
    return SensorLimits(limits.get("gyro_rad_s", WIDEST_IMU.gyro_rad_s), limits.get("accel_m_s2", WIDEST_IMU.accel_m_s2))


def _read_map(map_path: Path) -> dict:
    if not map_path.is_file():
        raise DataError(f"{map_path}: no column map (see train/datasets/mapped_csv.py for its keys)")
    try:
        spec = safe_load_yaml(map_path.read_text(encoding="utf-8"), str(map_path))
    except (ConfigError, UnicodeDecodeError) as exc:
        raise DataError(f"{map_path}: not a YAML column map: {exc}") from None
    if not isinstance(spec, dict):
        raise DataError(f"{map_path}: must be a mapping of {sorted(_KEYS)}")
    unknown = set(spec) - _KEYS
    if unknown:
        raise DataError(f"{map_path}: unknown keys {sorted(unknown)} (keys: {sorted(_KEYS)})")
    return spec


def read_mapped_csv(csv_path: str | Path, max_gap_s: float = DEFAULT_MAX_GAP_S) -> Recording:
    path = Path(csv_path)
    map_path = column_map_for(path)
    spec = _read_map(map_path)
    time_col, time_scale = _entry(map_path, spec, "time", 1, TIME_UNITS_S)
    gyr_cols, gyr_scale = _entry(map_path, spec, "gyr", 3, GYR_UNITS)
    acc_cols, acc_scale = _entry(map_path, spec, "acc", 3, ACC_UNITS)
    quat_cols, _ = _entry(map_path, spec, "quat_ref", 4, None, required=False)
    pos_cols, pos_scale = _entry(map_path, spec, "pos_ref", 3, POS_UNITS, required=False)
    mag_cols, mag_scale = _entry(map_path, spec, "mag", 3, MAG_UNITS, required=False)
    mask_cols, _ = _entry(map_path, spec, "eval_mask", 1, None, required=False)
    rest_at_start = spec.get("rest_at_start", False)
    if not isinstance(rest_at_start, bool):
        raise DataError(f"{map_path}: rest_at_start is {rest_at_start!r}; true or false")
    frames = spec.get("frames") or {}
    if not isinstance(frames, dict):
        raise DataError(f"{map_path}: frames is {frames!r}; a mapping {{body: FLU|FRD, world: ENU|NED}}")
    body, world = frames.get("body", "FLU"), frames.get("world", "ENU")
    if (body, world) not in (("FLU", "ENU"), ("FRD", "NED")):
        raise DataError(f"{map_path}: frames {{body: {body}, world: {world}}}; FLU/ENU or FRD/NED")
    table = read_csv_columns(path, [*time_col, *gyr_cols, *acc_cols, *(quat_cols or []), *(pos_cols or []), *(mag_cols or []),
                                    *(mask_cols or [])], empty_as_nan=True)
    # merged streams: the IMU's rows are those with every IMU cell filled (an empty cell reads NaN); a filled cell
    # holding inf stays in, so the check below names it instead of the row vanishing without a word
    imu_rows = ~np.any(np.isnan(np.stack([table[c] for c in gyr_cols + acc_cols], 1)), axis=1)
    t = table[time_col[0]] * time_scale
    t_imu = t[imu_rows]
    check_increasing(path, time_col[0], t_imu)
    gyr = np.stack([table[c][imu_rows] for c in gyr_cols], 1) * gyr_scale
    acc = np.stack([table[c][imu_rows] for c in acc_cols], 1) * acc_scale
    check_finite_rows(path, "gyr/acc", np.hstack([gyr, acc]))
    limits = _sensor_limits(map_path, spec)
    limits.check(str(path), "gyr_rad_s", gyr)
    limits.check(str(path), "acc_m_s2", acc)
    if body == "FRD":
        gyr, acc = frd_to_flu(gyr), frd_to_flu(acc)
    fields = {}
    if quat_cols:
        quat = np.stack([table[c] for c in quat_cols], 1)
        ref_rows = np.all(np.isfinite(quat), axis=1)
        pos = np.stack([table[c] for c in pos_cols], 1)[ref_rows] * pos_scale if pos_cols else None
        quat = quat[ref_rows]
        if world == "NED":
            quat, pos = quat_frd_ned_to_flu_enu(quat), (ned_to_enu(pos) if pos is not None else None)
        t_ref = t[ref_rows]
        check_increasing(path, f"{time_col[0]} (reference rows)", t_ref)
        q, p, valid = interpolate_reference(t_ref - t_imu[0], quat, pos, t_imu - t_imu[0], max_gap_s)
        fields = {"quat_ref": q, "pos_ref_m": p, "ref_valid": valid, "eval_mask": valid.copy()}
    if mask_cols:
        fields["eval_mask"] = _evaluation_mask(path, mask_cols[0], table[mask_cols[0]][imu_rows]) & fields.get(
            "ref_valid", np.ones(len(t_imu), bool))
    mag_uT, mag_meta = _magnetometer(path, map_path, spec, table, t, t_imu, mag_cols, mag_scale, body)
    rate = spec.get("rate_hz")
    if rate is not None and (not isinstance(rate, (int, float)) or not 1.0 <= rate <= 10_000.0):
        raise DataError(f"{map_path}: rate_hz must be a number of Hz in [1, 10000], got {rate!r}")
    recording = Recording(name=path.stem, source="csv", rate_hz=float(rate) if rate else nominal_rate_hz(t_imu - t_imu[0]),
                          t_s=t_imu - t_imu[0], gyr_rad_s=gyr, acc_m_s2=acc, mag_uT=mag_uT,
                          world_frame="ENU" if world == "ENU" else "ENU (from NED)",
                          meta={"file": path.name, "column_map": map_path.name, "t0_s": float(t_imu[0]), "rest_at_start": rest_at_start,
                                "frames_in_file": f"{body}/{world}", **mag_meta}, **fields)
    return recording.validate(origin=str(path))


def _evaluation_mask(path: Path, column: str, values: np.ndarray) -> np.ndarray:
    """The mask column as booleans (1 or 0); anything else is refused, naming its row."""
    bad = ~np.isin(values, (0.0, 1.0))
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise DataError(f"{path}: column {column!r} (eval_mask) holds {float(values[row])!r} on IMU row {row}; 1 or 0")
    return values.astype(bool)


def _magnetometer(path: Path, map_path: Path, spec: dict, table, t, t_imu, columns, scale, body: str):
    """(µT FLU on the IMU rows, meta) of the map's ``mag`` entry; (None, {}) where it has none."""
    if not columns:
        if "declination_deg" in spec:
            raise DataError(f"{map_path}: declination_deg without a mag entry")
        return None, {}
    values = np.stack([table[c] for c in columns], 1)
    rows = np.all(np.isfinite(values), axis=1)
    check_increasing(path, "time (magnetometer rows)", t[rows])
    mag = values[rows] * scale
    mag_uT, merged = readings_on_grid(t_imu, t[rows], frd_to_flu(mag) if body == "FRD" else mag)
    meta = {"magnetometer": f"columns {', '.join(columns)}", "magnetometer_readings_merged": merged}
    declination = spec.get("declination_deg")
    if declination is not None:
        if not isinstance(declination, (int, float)) or not -180.0 <= declination <= 180.0:
            raise DataError(f"{map_path}: declination_deg must be degrees in [-180, 180], got {declination!r}")
        meta["magnetic_declination_deg"] = float(declination)
    return mag_uT, meta
