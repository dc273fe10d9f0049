"""Brossard et al. (2020) / UGDN §3.4 loss: relative rotation increments at several scales.

The corrected rates are integrated (ZOH, q[k+1] = q[k] ⊗ exp(ω̂[k]·dt[k])) over blocks of the
smallest scale (e.g. 16 frames) by a pairwise product tree; each block is compared with the
reference increment q_ref[s]⁻¹ ⊗ q_ref[s+16] through the SO(3) log, under a Huber loss. Each larger
scale pairs the blocks again and is weighted by 1/2 per doubling. Increments are computed in
float64: 1e-4 rad errors are what the loss must resolve.
"""

from __future__ import annotations

import torch
from torch.nn import functional as F

from imuedge.train.rotations_torch import quat_conjugate, quat_multiply, so3_exp, so3_log


def _pair_products(q: torch.Tensor) -> torch.Tensor:
    """[B, 2M, 4] → [B, M, 4]: q[2i] ⊗ q[2i+1]."""
    return quat_multiply(q[:, 0::2], q[:, 1::2])


def _huber(residual_rad: torch.Tensor, valid: torch.Tensor, delta_rad: float) -> torch.Tensor:
    per_increment = F.smooth_l1_loss(residual_rad / delta_rad, torch.zeros_like(residual_rad), reduction="none")
    per_increment = per_increment.sum(-1) * delta_rad**2
    weight = valid.to(per_increment.dtype)
    return (per_increment * weight).sum() / weight.sum().clamp_min(1.0)


def rotation_increment_loss(gyr_hat_rad_s: torch.Tensor, dt_s: torch.Tensor, dq_ref: torch.Tensor, valid: torch.Tensor,
                            scales_frames: list[int], huber_delta_rad: float, skip_blocks: int = 0) -> torch.Tensor:
    """gyr_hat [B, L, 3], dt [B, L], dq_ref [B, L/s0, 4] and valid [B, L/s0] at the smallest scale s0.

    ``skip_blocks`` drops the first smallest-scale blocks of each crop (the conv receptive field's
    start-up, an artefact of cropping). L must be a multiple of the largest scale.
    """
    smallest = scales_frames[0]
    increments = so3_exp(gyr_hat_rad_s.double() * dt_s.double().unsqueeze(-1))
    for _ in range(smallest.bit_length() - 1):
        increments = _pair_products(increments)
    dq_ref = dq_ref.double()
    loss = gyr_hat_rad_s.new_zeros((), dtype=torch.float64)
    scale = smallest
    keep_from = skip_blocks
    for level, target_scale in enumerate(scales_frames):
        while scale < target_scale:
            increments, dq_ref = _pair_products(increments), _pair_products(dq_ref)
            valid = valid[:, 0::2] & valid[:, 1::2]
            keep_from = (keep_from + 1) // 2
            scale *= 2
        residual = so3_log(quat_multiply(quat_conjugate(dq_ref), increments))
        loss = loss + _huber(residual[:, keep_from:], valid[:, keep_from:], huber_delta_rad) / 2**level
    return loss
