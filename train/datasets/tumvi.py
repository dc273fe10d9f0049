"""Reader for TUM-VI room sequences as IMU-only CSVs (Schubert et al., IROS 2018; CC BY 4.0).

``dataset-roomN_512_16.csv``: Time (s, Unix epoch), angular_velocity.x/y/z (rad/s),
linear_acceleration.x/y/z (m/s²). ``dataset-roomN_512_16_gt.csv``: mocap at 120 Hz, Time,
transform.translation.x/y/z (m), transform.rotation.x/y/z/w (**x, y, z, w order**, body → mocap
world, z up). Orientation is slerped onto IMU times and masked where the nearest mocap sample is
more than 10 ms away (tracking dropouts of up to 3 s). Time is stored relative to the first IMU
sample; the epoch offset is kept in ``meta['t0_unix_s']``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from imuedge.core.recording import Recording
from imuedge.train.datasets.csv_table import check_finite_rows, check_increasing, read_csv_columns
from imuedge.train.datasets.reference_interp import DEFAULT_MAX_GAP_S, interpolate_reference

_IMU_COLUMNS = ["Time"] + [f"angular_velocity.{a}" for a in "xyz"] + [f"linear_acceleration.{a}" for a in "xyz"]
_GT_COLUMNS = (
    ["Time"] + [f"transform.translation.{a}" for a in "xyz"] + [f"transform.rotation.{a}" for a in "xyzw"]
)
NOMINAL_RATE_HZ = 200.0


def read_tumvi_room(imu_csv: str | Path, max_gap_s: float = DEFAULT_MAX_GAP_S) -> Recording:
    """Load a room sequence from its IMU CSV; the ground-truth CSV is found beside it (``*_gt.csv``)."""
    imu_path = Path(imu_csv)
    gt_path = imu_path.with_name(imu_path.stem + "_gt.csv")
    imu = read_csv_columns(imu_path, _IMU_COLUMNS)
    gt = read_csv_columns(gt_path, _GT_COLUMNS)
    check_increasing(imu_path, "Time", imu["Time"])
    check_increasing(gt_path, "Time", gt["Time"])
    gyr = np.stack([imu[f"angular_velocity.{a}"] for a in "xyz"], axis=1)
    acc = np.stack([imu[f"linear_acceleration.{a}"] for a in "xyz"], axis=1)
    check_finite_rows(imu_path, "angular_velocity.*", gyr)
    check_finite_rows(imu_path, "linear_acceleration.*", acc)
    quat_wxyz = np.stack([gt[f"transform.rotation.{a}"] for a in "wxyz"], axis=1)
    pos = np.stack([gt[f"transform.translation.{a}"] for a in "xyz"], axis=1)
    t0 = float(imu["Time"][0])
    t_imu = imu["Time"] - t0
    quat, pos_i, valid = interpolate_reference(gt["Time"] - t0, quat_wxyz, pos, t_imu, max_gap_s)
    recording = Recording(
        name=imu_path.stem,
        source="tumvi",
        rate_hz=NOMINAL_RATE_HZ,
        t_s=t_imu,
        gyr_rad_s=gyr,
        acc_m_s2=acc,
        quat_ref=quat,
        pos_ref_m=pos_i,
        ref_valid=valid,
        eval_mask=valid.copy(),
        world_frame="mocap (z up)",
        meta={"file": imu_path.name, "t0_unix_s": t0, "max_ref_gap_s": max_gap_s, "rest_at_start": False},
    )
    return recording.validate(origin=str(imu_path))

