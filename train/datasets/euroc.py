"""Reader for EuRoC / ASL-format folders (``mav0/imu0/data.csv`` + ``mav0/state_groundtruth_estimate0/data.csv``).

IMU columns: #timestamp [ns], w_RS_S_x/y/z [rad s^-1], a_RS_S_x/y/z [m s^-2]. Ground truth:
#timestamp [ns], p_RS_R_x/y/z [m], q_RS_w/x/y/z (w first), v_RS_R_x/y/z [m s^-1], then biases.
Orientation is slerped to IMU times and masked where no ground-truth sample lies within 10 ms.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from imuedge.core.recording import Recording
from imuedge.train.datasets.csv_table import check_finite_rows, check_increasing, read_csv_columns, read_header
from imuedge.train.datasets.reference_interp import DEFAULT_MAX_GAP_S, interpolate_reference

_IMU_COLUMNS = ["timestamp", "w_x", "w_y", "w_z", "a_x", "a_y", "a_z"]
_GT_COLUMNS = ["timestamp", "p_x", "p_y", "p_z", "q_w", "q_x", "q_y", "q_z", "v_x", "v_y", "v_z"]
_NS_TO_S = 1e-9


def _short_name(header_text: str) -> str:
    """'w_RS_S_x [rad s^-1]' → 'w_x', '#timestamp [ns]' → 'timestamp', 'q_RS_w []' → 'q_w'."""
    text = re.sub(r"\[.*?\]", "", header_text).strip().lstrip("#").strip()
    if text.startswith("timestamp"):
        return "timestamp"
    parts = text.split("_")
    return f"{parts[0]}_{parts[-1]}" if len(parts) > 1 else text


def _read(path: Path, columns: list[str]) -> dict[str, np.ndarray]:
    header = read_header(path)
    return read_csv_columns(path, columns, header_aliases={h: _short_name(h) for h in header})


def read_euroc_folder(folder: str | Path, max_gap_s: float = DEFAULT_MAX_GAP_S) -> Recording:
    """Load an ASL folder (the one holding ``mav0/``)."""
    folder = Path(folder)
    imu_path = folder / "mav0" / "imu0" / "data.csv"
    gt_path = folder / "mav0" / "state_groundtruth_estimate0" / "data.csv"
    imu = _read(imu_path, _IMU_COLUMNS)
    gt = _read(gt_path, _GT_COLUMNS)
    check_increasing(imu_path, "#timestamp [ns]", imu["timestamp"])
    check_increasing(gt_path, "#timestamp [ns]", gt["timestamp"])
    gyr = np.stack([imu[f"w_{a}"] for a in "xyz"], axis=1)
    acc = np.stack([imu[f"a_{a}"] for a in "xyz"], axis=1)
    check_finite_rows(imu_path, "w_RS_S_*", gyr)
    check_finite_rows(imu_path, "a_RS_S_*", acc)
    t0_ns = imu["timestamp"][0]
    t_imu = (imu["timestamp"] - t0_ns) * _NS_TO_S
    t_gt = (gt["timestamp"] - t0_ns) * _NS_TO_S
    quat = np.stack([gt[f"q_{a}"] for a in "wxyz"], axis=1)
    pos = np.stack([gt[f"p_{a}"] for a in "xyz"], axis=1)
    vel_gt = np.stack([gt[f"v_{a}"] for a in "xyz"], axis=1)
    quat_i, pos_i, valid = interpolate_reference(t_gt, quat, pos, t_imu, max_gap_s)
    vel = np.stack([np.interp(t_imu, t_gt, vel_gt[:, i]) for i in range(3)], axis=1)
    vel[~valid] = np.nan
    rate_hz = float(np.round(1.0 / np.median(np.diff(t_imu))))
    recording = Recording(
        name=folder.name,
        source="euroc",
        rate_hz=rate_hz,
        t_s=t_imu,
        gyr_rad_s=gyr,
        acc_m_s2=acc,
        quat_ref=quat_i,
        pos_ref_m=pos_i,
        vel_ref_m_s=vel,
        ref_valid=valid,
        eval_mask=valid.copy(),
        world_frame="ground-truth world (z up)",
        meta={"folder": str(folder), "t0_ns": int(t0_ns), "max_ref_gap_s": max_gap_s, "rest_at_start": False},
    )
    return recording.validate(origin=str(imu_path))
