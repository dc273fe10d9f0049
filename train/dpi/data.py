"""DPI-LSTM training targets: for every frame k ≥ W, the truth and raw-IMU increments of the window
s = k − W → k (``imuedge.train.evaluation.preintegration``). The window's IMU frames are s … k−1 (ZOH), so a
model that has just seen frame k−1 outputs the increment ending at k: causal by construction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from imuedge.core.errors import DataError
from imuedge.core.recording import Recording
from imuedge.core.rest_calibration import REST_WINDOW_S
from imuedge.core.rotations import quat_conjugate, quat_multiply, so3_log
from imuedge.train.evaluation.preintegration import imu_increments, truth_increments
from imuedge.train.training_data import model_input


@dataclass
class DpiSequence:
    """One recording's model input and per-end-frame targets (row i ↔ end frame k = i + W)."""

    name: str
    imu: np.ndarray  # (N, 6) model input
    window_frames: int
    # dq (M, 4), dv (M, 3), dp (M, 3), dt (M,), imu_dq/imu_dv/imu_dp (the input's own increments, the physics
    # terms), base_dq/base_dv/base_dp (Bias INS's: what a residual model corrects), valid (M,)
    targets: dict[str, np.ndarray]


def prepare_dpi_sequence(recording: Recording, window_frames: int, rest_calibration: bool,
                         rest_window_s: float = REST_WINDOW_S) -> DpiSequence:
    if recording.pos_ref_m is None:
        raise DataError(f"recording {recording.name!r}: DPI-LSTM needs reference positions")
    vel = recording.vel_ref_m_s if recording.vel_ref_m_s is not None else reference_velocity_m_s(recording)
    given = model_input(recording, rest_calibration, rest_window_s)
    imu = given.imu
    ends = np.arange(window_frames, recording.n_samples)
    starts = ends - window_frames
    truth = truth_increments(recording.t_s, recording.quat_ref, recording.pos_ref_m, vel, starts, ends)
    raw = imu_increments(recording.t_s, imu[:, :3], imu[:, 3:], starts, ends)
    base = imu_increments(recording.t_s, imu[:, :3], imu[:, 3:] - given.specific_force_bias_m_s2, starts, ends)
    valid = (recording.ref_valid[starts] & recording.ref_valid[ends]
             & np.all(np.isfinite(np.hstack([truth.dq, truth.dv_m_s, truth.dp_m])), axis=1))
    fill = lambda x, v: np.where(valid[:, None], x, v)  # noqa: E731 — invalid rows get harmless values, masked in the loss
    targets = {
        "dq": fill(truth.dq, np.array([1.0, 0, 0, 0])), "dv": fill(truth.dv_m_s, 0.0), "dp": fill(truth.dp_m, 0.0),
        "dt": truth.dt_s, "imu_dq": raw.dq, "imu_dv": raw.dv_m_s, "imu_dp": raw.dp_m,
        "base_dq": base.dq, "base_dv": base.dv_m_s, "base_dp": base.dp_m, "valid": valid,
    }
    return DpiSequence(recording.name, imu, window_frames, targets)


def reference_velocity_m_s(recording: Recording) -> np.ndarray:
    """World velocity from reference positions by central differences (BROAD has positions only)."""
    return np.gradient(recording.pos_ref_m, recording.t_s, axis=0)


def target_statistics(sequences: list[DpiSequence], residual: bool = False) -> dict[str, np.ndarray]:
    """Normalisation of the translation outputs and the rotation scale used in the loss: of the increments
    themselves, or (``residual``) of what preintegration misses of them (truth − plain, zero mean: the
    correction's scale, so that an untrained residual model stays plain preintegration)."""
    def stacked(key: str) -> np.ndarray:
        return np.concatenate([s.targets[key] for s in sequences])[valid]

    valid = np.concatenate([s.targets["valid"] for s in sequences])
    translation = np.hstack([stacked("dp"), stacked("dv")])
    rotvec = so3_log(stacked("dq"))
    if residual:
        translation = translation - np.hstack([stacked("base_dp"), stacked("base_dv")])
        rotvec = so3_log(quat_multiply(quat_conjugate(stacked("base_dq")), stacked("dq")))
        mean = np.zeros(translation.shape[1])
        return {"translation_mean": mean, "translation_std": np.sqrt(np.mean(translation**2, axis=0)),
                "rotation_std_rad": np.maximum(np.sqrt(np.mean(rotvec**2, axis=0)), 1e-6)}
    return {"translation_mean": translation.mean(0), "translation_std": translation.std(0),
            "rotation_std_rad": np.maximum(rotvec.std(0), 1e-4)}


def targets_to_torch(targets: dict[str, np.ndarray], rows) -> dict[str, torch.Tensor]:
    out = {}
    for key, value in targets.items():
        picked = value[rows]
        out[key] = torch.from_numpy(picked) if picked.dtype == bool else torch.from_numpy(picked.astype(np.float32))
    return out
