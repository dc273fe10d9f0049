"""The column-map CSV reader: units (µs, deg/s, g, mm), FRD/NED to FLU/ENU, merged IMU and reference rows with empty
cells, on files written with Python's csv module; each bad map or table is one DataError naming file and key."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from imuedge.core.errors import DataError
from imuedge.core.rotations import quat_rotate
from imuedge.train.datasets.load import find_recordings
from imuedge.train.datasets.mapped_csv import read_mapped_csv

MAP = """time: {column: t_us, unit: us}
gyr: {columns: [gx, gy, gz], unit: deg/s}
acc: {columns: [ax, ay, az], unit: g}
quat_ref: {columns: [qw, qx, qy, qz]}
pos_ref: {columns: [n_mm, e_mm, d_mm], unit: mm}
frames: {body: FRD, world: NED}
"""
HEADER = ["t_us", "gx", "gy", "gz", "ax", "ay", "az", "qw", "qx", "qy", "qz", "n_mm", "e_mm", "d_mm"]


def _write(tmp_path, rows, column_map=MAP, header=HEADER):
    path = tmp_path / "flight.csv"
    with open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        writer.writerows(rows)
    (tmp_path / "flight.columns.yaml").write_text(column_map)
    return path


def _rows(samples=400, bad_row=None):
    """IMU rows at 200 Hz; a reference row (IMU cells empty) every 4th sample, 1 ms after it."""
    rows = []
    for k in range(samples):
        t_us = 5_000 * k
        rows.append([t_us, 10.0, -20.0, 30.0, 0.0, 0.0, -1.0] + [""] * 7)
        if k % 4 == 0:
            yaw = 0.2 * (t_us + 1000) * 1e-6
            rows.append([t_us + 1000] + [""] * 6 + [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2), 1000.0, 2000.0, -500.0])
    if bad_row is not None:
        rows[bad_row[0]][bad_row[1]] = bad_row[2]
    return rows


def test_units_and_frames_become_the_projects(tmp_path):
    path = _write(tmp_path, _rows())
    recording = read_mapped_csv(path)
    assert recording.n_samples == 400 and recording.rate_hz == 200.0
    np.testing.assert_allclose(recording.t_s, np.arange(400) * 0.005)
    # FRD (10, −20, 30) deg/s → FLU (10, 20, −30) deg/s in rad/s; −1 g on FRD z (level, at rest) → +9.80665 m/s² up
    np.testing.assert_allclose(recording.gyr_rad_s[0], np.radians([10.0, 20.0, -30.0]))
    np.testing.assert_allclose(recording.acc_m_s2[0], [0.0, 0.0, 9.80665])
    valid = recording.ref_valid
    assert valid[2:-3].all()
    # NED position (1 m north, 2 m east, 0.5 m up) → ENU (2, 1, 0.5)
    np.testing.assert_allclose(recording.pos_ref_m[valid], np.tile([2.0, 1.0, 0.5], (valid.sum(), 1)), atol=1e-12)
    # yaw about down, from north toward east: the nose in ENU is (sin yaw, cos yaw, 0)
    k = 100
    yaw = 0.2 * recording.t_s[k]
    np.testing.assert_allclose(quat_rotate(recording.quat_ref[k], np.array([1.0, 0, 0])), [np.sin(yaw), np.cos(yaw), 0], atol=1e-9)
    assert [p for p, _ in find_recordings(tmp_path)] == [path]  # found by --data through its map


@pytest.mark.parametrize("column_map,rows,message", [
    (MAP.replace("gz]", "gq]"), None, r"column 'gq' is missing"),
    (MAP.replace("unit: g}", "unit: G}"), None, r"'acc.unit' is 'G'; one of \['m/s\^2', 'g'\]"),
    (MAP + "colour: red\n", None, r"unknown keys \['colour'\]"),
    (MAP.replace("frames: {body: FRD, world: NED}", "frames: {body: FRD, world: ENU}"), None, r"FLU/ENU or FRD/NED"),
    (MAP, _rows(bad_row=(7, 2, "n/a")), r"not a numeric CSV table"),
    (MAP, _rows(bad_row=(9, 0, 0)), r"column 't_us' is not strictly increasing"),
    ("time: t_us\n", None, r"'time' must be a mapping"),
])
def test_bad_maps_and_tables_are_one_clear_error(column_map, rows, message, tmp_path):
    path = _write(tmp_path, rows or _rows(), column_map)
    with pytest.raises(DataError, match=message):
        read_mapped_csv(path)


def test_a_byte_order_mark_is_not_part_of_the_first_column_name(tmp_path):
    """Spreadsheet exports start with a UTF-8 byte-order mark: the header's first name is still 't_us'."""
    path = _write(tmp_path, _rows())
    path.write_bytes("\ufeff".encode("utf-8") + path.read_bytes())
    recording = read_mapped_csv(path)
    assert recording.n_samples == 400


def test_inf_in_an_imu_row_is_reported_with_its_count_not_dropped(tmp_path):
    rows = _rows()
    rows[10][1] = "inf"
    rows[20][2] = "-inf"
    with pytest.raises(DataError, match="column gyr/acc has NaN or Inf in 2 rows, first at data row"):
        read_mapped_csv(_write(tmp_path, rows))


def test_a_gyro_no_imu_measures_is_refused_naming_the_sample(tmp_path):
    """1e308 °/s (or a bag's flipped bytes) converts to a finite but absurd rate: refused, not integrated later."""
    with pytest.raises(DataError, match="field 'gyr_rad_s' is beyond the sensor's full scale .* at 1 samples, first at sample"):
        read_mapped_csv(_write(tmp_path, _rows(bad_row=(10, 1, 1e308))))


def test_the_column_maps_limits_are_the_sensors_full_scale(tmp_path):
    """A 2,000 °/s gyro's map says so: 40 rad/s (finite, and within what some IMUs measure) is refused for it."""
    limited = MAP + "limits: {gyro_rad_s: 34.9, accel_m_s2: 156.9}\n"
    assert read_mapped_csv(_write(tmp_path, _rows(), limited)).n_samples == 400  # 30 deg/s is well inside
    with pytest.raises(DataError, match=r"beyond the sensor's full scale \(\|value\| > 34.9\) at 1 samples, first at sample 10"):
        read_mapped_csv(_write(tmp_path, _rows(bad_row=(10 + 10 // 4 + 1, 1, np.degrees(40.0))), limited))
    with pytest.raises(DataError, match="limits is .*a mapping"):
        read_mapped_csv(_write(tmp_path, _rows(), MAP + "limits: {gyro: 35}\n"))
    with pytest.raises(DataError, match="sensor limit accel_m_s2 must be a positive number"):
        read_mapped_csv(_write(tmp_path, _rows(), MAP + "limits: {accel_m_s2: -1}\n"))


def test_a_magnetometer_column_entry_comes_in_microtesla_flu_at_its_own_rate(tmp_path):
    """mag: gauss FRD on its own rows (IMU cells empty) every 4th sample: µT FLU on the IMU row after each, NaN between;
    the map's declination becomes the recording's."""
    column_map = "\n".join(line for line in MAP.splitlines() if not line.startswith(("quat_ref", "pos_ref")))
    column_map += "\nmag: {columns: [mx, my, mz], unit: gauss}\ndeclination_deg: -3.5\n"
    header = ["t_us", "gx", "gy", "gz", "ax", "ay", "az", "mx", "my", "mz"]
    rows = []
    for k in range(400):
        rows.append([5_000 * k, 10.0, -20.0, 30.0, 0.0, 0.0, -1.0] + [""] * 3)
        if k % 4 == 0:
            rows.append([5_000 * k + 1000] + [""] * 6 + [0.22, 0.035, 0.41])
    rec = read_mapped_csv(_write(tmp_path, rows, column_map, header))
    readings = np.flatnonzero(np.isfinite(rec.mag_uT).all(axis=1))
    np.testing.assert_array_equal(readings, np.arange(100) * 4 + 1)
    np.testing.assert_allclose(rec.mag_uT[readings[0]], [22.0, -3.5, -41.0], rtol=1e-9)
    assert rec.meta["magnetic_declination_deg"] == -3.5


def test_a_broad_trial_as_a_loggers_csv_reads_as_the_hdf5_does(tmp_path, broad_dir):
    """BROAD's movement column as the map's eval_mask, its still start as rest_at_start, µs timestamps: the same
    rate (285.714… Hz, measured, not rounded), mask and samples as the HDF5 reader, so every table agrees."""
    from imuedge.train.datasets.broad import read_broad_trial
    from imuedge.train.evaluation.classical_baselines import evaluate_baselines

    trial = read_broad_trial(next(iter(sorted(broad_dir.glob("07_*.hdf5"))))).head(12000)
    path = tmp_path / "trial.csv"
    with open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["t_us", "gx", "gy", "gz", "ax", "ay", "az", "qw", "qx", "qy", "qz", "movement"])
        for k in range(trial.n_samples):
            writer.writerow([round(trial.t_s[k] * 1e6), *trial.gyr_rad_s[k].tolist(), *trial.acc_m_s2[k].tolist(),
                             *(trial.quat_ref[k].tolist() if trial.ref_valid[k] else [""] * 4), int(trial.eval_mask[k])])
    (tmp_path / "trial.columns.yaml").write_text(
        "time: {column: t_us, unit: us}\ngyr: {columns: [gx, gy, gz], unit: rad/s}\n"
        "acc: {columns: [ax, ay, az], unit: m/s^2}\nquat_ref: {columns: [qw, qx, qy, qz]}\n"
        "eval_mask: {column: movement}\nrest_at_start: true\n")
    csv_trial = read_mapped_csv(path)
    assert csv_trial.rate_hz == pytest.approx(trial.rate_hz, rel=1e-9) and csv_trial.meta["rest_at_start"]
    assert np.array_equal(csv_trial.eval_mask, trial.eval_mask) and csv_trial.eval_mask.any()
    from_hdf5, from_csv = evaluate_baselines(trial), evaluate_baselines(csv_trial)
    for method in ("raw", "vqf_6d"):
        assert from_csv["attitude"][method]["total_deg"] == pytest.approx(from_hdf5["attitude"][method]["total_deg"],
                                                                          abs=1e-6), method


def test_an_evaluation_mask_that_is_not_one_or_zero_is_refused_naming_its_row(tmp_path):
    rows = [[5_000 * k, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 1 if k != 7 else 2] for k in range(20)]
    path = _write(tmp_path, rows, "time: {column: t_us, unit: us}\ngyr: {columns: [gx, gy, gz]}\n"
                  "acc: {columns: [ax, ay, az], unit: g}\neval_mask: {column: m}\n",
                  ["t_us", "gx", "gy", "gz", "ax", "ay", "az", "m"])
    with pytest.raises(DataError, match="'m' \\(eval_mask\\) holds 2.0 on IMU row 7"):
        read_mapped_csv(path)
