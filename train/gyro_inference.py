"""Run a trained gyro denoiser over a whole recording (offline, float32, eval mode)."""

from __future__ import annotations

import numpy as np
import torch

from imuedge.runtime.recording import Recording
from imuedge.train.training_data import model_input


@torch.no_grad()
def corrected_rates_rad_s(model: torch.nn.Module, recording: Recording, rest_calibration: bool) -> np.ndarray:
    """(N, 3) corrected rates for ``recording`` with the model's input conventions."""
    imu = model_input(recording, rest_calibration).imu
    out = model.eval()(torch.from_numpy(imu.astype(np.float32)).unsqueeze(0))
    return out[0].double().numpy()
