"""Run a trained gyro denoiser over a whole recording (offline, float32, eval mode)."""

from __future__ import annotations

import numpy as np
import torch

from imuedge.core.recording import Recording
from imuedge.core.rest_calibration import REST_WINDOW_S
from imuedge.train.training_data import model_input


@torch.no_grad()
def corrected_rates_rad_s(model: torch.nn.Module, recording: Recording, rest_calibration: bool,
                          rest_window_s: float = REST_WINDOW_S) -> np.ndarray:
    """(N, 3) corrected rates for ``recording`` with the model's input conventions."""
    imu = model_input(recording, rest_calibration, rest_window_s).imu
    out = model.eval()(torch.from_numpy(imu.astype(np.float32)).unsqueeze(0))
    return out[0].double().numpy()


@torch.no_grad()
def calibration_only_rates_rad_s(model: torch.nn.Module, recording: Recording, rest_calibration: bool,
                                 rest_window_s: float = REST_WINDOW_S, diagonal: bool = False) -> np.ndarray:
    """(N, 3) rates with only the model's learned calibration Ĉω applied (its network correction switched off);
    ``diagonal``: only Ĉω's diagonal (a per-axis scale)."""
    imu = model_input(recording, rest_calibration, rest_window_s).imu
    c = model.calibration_matrix().double().numpy()
    return imu[:, :3] @ (np.diag(np.diag(c)) if diagonal else c).T
