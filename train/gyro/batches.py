"""Training crops for the gyro denoisers: model input, time steps and reference increments.

A crop of L frames starting at s gives the input imu[s:s+L], dt[s:s+L] and, at the smallest loss
scale S, the reference increments q_ref[s+iS]⁻¹ ⊗ q_ref[s+(i+1)S] with a validity flag (both ends
valid). Noise and bias augmentation is applied to the input only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from imuedge.core.errors import ConfigError
from imuedge.core.rotations import quat_conjugate, quat_multiply
from imuedge.train.config_schema import AugmentConfig


@dataclass
class GyroTrainingSequence:
    name: str
    imu: np.ndarray  # (N, 6) model input, SI
    dt_s: np.ndarray  # (N,) step to the next frame (last one repeated)
    quat_ref: np.ndarray  # (N, 4)
    ref_valid: np.ndarray  # (N,)


def step_times_s(t_s: np.ndarray) -> np.ndarray:
    dt = np.diff(t_s)
    return np.append(dt, dt[-1])


class GyroCropSampler:
    def __init__(self, sequences: list[GyroTrainingSequence], crop_frames: int, scale_frames: int,
                 augment: AugmentConfig, seed: int):
        if crop_frames % scale_frames:
            raise ConfigError(f"optim.sequence_frames ({crop_frames}) must be a multiple of {scale_frames}")
        short = [s.name for s in sequences if len(s.imu) <= crop_frames + scale_frames]
        if short:
            raise ConfigError(f"recordings shorter than one crop of {crop_frames} frames: {short}")
        self.sequences = sequences
        self.crop_frames = crop_frames
        self.scale_frames = scale_frames
        self.augment = augment
        self.rng = np.random.default_rng(seed)

    def _crop(self, seq: GyroTrainingSequence) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        start = int(self.rng.integers(0, len(seq.imu) - self.crop_frames - 1))
        stop = start + self.crop_frames
        ends = np.arange(start, stop + 1, self.scale_frames)
        q = seq.quat_ref[ends]
        ok = seq.ref_valid[ends]
        dq = quat_multiply(quat_conjugate(q[:-1]), q[1:])
        valid = ok[:-1] & ok[1:] & np.all(np.isfinite(dq), axis=1)
        dq[~valid] = (1.0, 0.0, 0.0, 0.0)
        return seq.imu[start:stop], seq.dt_s[start:stop], dq, valid

    def _augmented(self, imu: np.ndarray) -> np.ndarray:
        a = self.augment
        std = np.array([a.gyro_noise_std_rad_s] * 3 + [a.acc_noise_std_m_s2] * 3)
        bias = np.array([a.gyro_bias_std_rad_s] * 3 + [a.acc_bias_std_m_s2] * 3)
        if a.gyro_scale_std or a.gyro_misalignment_std_rad:
            m = np.eye(3) + np.diag(self.rng.normal(size=3) * a.gyro_scale_std)
            m += (1.0 - np.eye(3)) * self.rng.normal(size=(3, 3)) * a.gyro_misalignment_std_rad
            imu = np.concatenate([imu[:, :3] @ m.T, imu[:, 3:]], axis=1)
        return imu + self.rng.normal(size=imu.shape) * std + self.rng.normal(size=6) * bias

    def batch(self, n: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """(imu [n, L, 6] float32, dt [n, L] float64, dq_ref [n, L/S, 4] float64, valid [n, L/S] bool)."""
        picks = self.rng.choice(len(self.sequences), size=n, replace=n > len(self.sequences))
        crops = [self._crop(self.sequences[i]) for i in picks]
        imu = np.stack([self._augmented(c[0]) for c in crops])
        return (torch.from_numpy(imu.astype(np.float32)), torch.from_numpy(np.stack([c[1] for c in crops])),
                torch.from_numpy(np.stack([c[2] for c in crops])), torch.from_numpy(np.stack([c[3] for c in crops])))
