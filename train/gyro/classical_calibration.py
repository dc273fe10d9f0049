"""What an engineer without a network would do: fit a linear gyro calibration on the training recordings.

ω̂ = C·ω + G·f with C = I + Δ (scale and misalignment, 9 numbers) and, optionally, G (g-sensitivity, rad/s per
m/s², 9 numbers; off by default: on BROAD it made the test trials worse, 2.76° → 4.02° through VQF),
fitted on the same rest-calibrated inputs, crops and multi-scale rotation-increment loss the networks train on —
i.e. on rotation integrated over long windows (0.9–3.6 s on BROAD). Naive least squares on short reference
increments was biased here (scale 0.98–0.99, the reference's own noise) and made BROAD worse; the integrated loss
is not. Starts at the identity (the rest-calibrated gyro), so it departs from it only where the loss pays.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np
import torch

from imuedge.core.progress import enabled as progress_enabled
from imuedge.core.recording import Recording
from imuedge.train.config_schema import AugmentConfig
from imuedge.train.gyro.batches import GyroCropSampler, GyroTrainingSequence, step_times_s
from imuedge.train.losses.rotation_increment_loss import rotation_increment_loss
from imuedge.train.training_data import model_input
from imuedge.train.training_loop import run_training_loop, seed_everything


@dataclass(frozen=True)
class LinearCalibration:
    c: np.ndarray  # (3, 3) scale and misalignment
    g_rad_s_per_m_s2: np.ndarray  # (3, 3) g-sensitivity

    def apply(self, imu: np.ndarray) -> np.ndarray:
        """(N, 6) model input (gyro rad/s, specific force m/s²) → (N, 3) calibrated rate."""
        return imu[:, :3] @ self.c.T + imu[:, 3:] @ self.g_rad_s_per_m_s2.T


class _Linear(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.delta = torch.nn.Parameter(torch.zeros(3, 3, dtype=torch.float64))
        self.g = torch.nn.Parameter(torch.zeros(3, 3, dtype=torch.float64))

    def forward(self, imu: torch.Tensor) -> torch.Tensor:
        imu = imu.double()
        return imu[..., :3] @ (torch.eye(3, dtype=torch.float64) + self.delta).T + imu[..., 3:] @ self.g.T


def fit_linear_calibration(recordings: list[Recording], rest_calibration: bool, rest_window_s: float,
                           scales_frames: list[int], huber_delta_rad: float, steps: int = 400, crop_frames: int = 8192,
                           batch: int = 8, lr: float = 1e-3, seed: int = 0, g_sensitivity: bool = False,
                           weight_decay: float = 0.0) -> LinearCalibration:
    seed_everything(seed, torch.get_num_threads())
    sequences = [GyroTrainingSequence(r.name, model_input(r, rest_calibration, rest_window_s).imu, step_times_s(r.t_s),
                                      r.quat_ref, r.ref_valid) for r in recordings]
    sampler = GyroCropSampler(sequences, crop_frames, scales_frames[0], AugmentConfig(), seed)
    model = _Linear()
    # g-sensitivity is ~1e-4 rad/s per m/s² where scale errors are ~1e-3: its own, smaller step
    groups = [{"params": [model.delta], "lr": lr, "weight_decay": weight_decay}]
    if g_sensitivity:
        groups.append({"params": [model.g], "lr": lr * 0.01})
    optimizer = torch.optim.Adam(groups)
    # a constant step leaves the estimate jittering at ~lr; 0.1 % of scale matters on fast rotations: anneal to ~0
    scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=steps, eta_min=lr * 1e-3)

    def loss_step():
        imu, dt, dq_ref, valid = sampler.batch(batch)
        return 1e6 * rotation_increment_loss(model(imu), dt, dq_ref, valid, scales_frames, huber_delta_rad), {}

    # minutes on a few long recordings: a bar where stderr is a terminal (off with --no-progress); in a log or a
    # cross-validation worker the bar's redraws would only be noise
    run_training_loop(model, optimizer, loss_step, steps, "linear calibration", scheduler=scheduler,
                      progress=progress_enabled() and sys.stderr.isatty())
    with torch.no_grad():
        return LinearCalibration(np.eye(3) + model.delta.numpy(), model.g.numpy().copy())
