"""DPI-LSTM loss: data + λquat·Lquat + λvec·Lvec + λacc·Lacc + λvel·Lvel + λpos·Lpos (paper §5).

The outputs are window increments (Δp, Δv, ΔR; see imuedge.train.models.dpi_lstm). Terms:

- data: squared error of Δp, Δv (each normalised by its training std) and of Log(ΔRᵀΔR̂)
  (normalised by the truth rotation std) against the reference;
- Lquat: (‖q_raw‖ − 1)², the attitude branch's raw output kept near the unit sphere;
- Lvec: Log(ΔR_imuᵀ ΔR̂)² — the attitude must agree with the gyro's kinematics over the window;
- Lacc: (Δv̂ − Δv_imu)² — the velocity increment must agree with the accelerometer;
- Lvel: (Δp̂ − ½ Δv̂ Δt)² — position and velocity increments tied by constant-acceleration kinematics;
- Lpos: (Δp̂ − Δp_imu)² — the position increment must agree with double integration of the accelerometer.

The physics terms need no reference, which is their point; their small weights keep the raw IMU
(biased, noisy) from dominating the data term. ``physics=False`` gives the data-only ablations.
"""

from __future__ import annotations

import torch

from imuedge.train.config_schema import DpiLossConfig
from imuedge.train.rotations_torch import quat_conjugate, quat_multiply, so3_log


def _masked_mean(per_row: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    w = valid.to(per_row.dtype)
    return (per_row * w).sum() / w.sum().clamp_min(1.0)


def _rotation_error(q_ref: torch.Tensor, q_hat: torch.Tensor, rotation_std: torch.Tensor) -> torch.Tensor:
    return ((so3_log(quat_multiply(quat_conjugate(q_ref), q_hat)) / rotation_std) ** 2).sum(-1)


def dpi_loss(translation: torch.Tensor, quat: torch.Tensor, quat_raw: torch.Tensor, targets: dict[str, torch.Tensor],
             stats: dict[str, torch.Tensor], cfg: DpiLossConfig) -> tuple[torch.Tensor, dict[str, float]]:
    """(total loss, {term: value}) over rows [..., ·] where targets["valid"]."""
    p_std, v_std = stats["translation_std"][:3], stats["translation_std"][3:]
    dp_hat, dv_hat = translation[..., :3], translation[..., 3:]
    valid = targets["valid"]
    data = (((dp_hat - targets["dp"]) / p_std) ** 2).sum(-1) + (((dv_hat - targets["dv"]) / v_std) ** 2).sum(-1) \
        + _rotation_error(targets["dq"], quat, stats["rotation_std_rad"])
    terms = {"data": _masked_mean(data, valid)}
    if cfg.physics:
        everywhere = torch.ones_like(valid)
        dt = targets["dt"].unsqueeze(-1)
        terms["quat"] = _masked_mean((torch.linalg.norm(quat_raw, dim=-1) - 1.0) ** 2, everywhere)
        terms["vec"] = _masked_mean(_rotation_error(targets["imu_dq"], quat, stats["rotation_std_rad"]), everywhere)
        terms["acc"] = _masked_mean((((dv_hat - targets["imu_dv"]) / v_std) ** 2).sum(-1), everywhere)
        terms["vel"] = _masked_mean((((dp_hat - 0.5 * dv_hat * dt) / p_std) ** 2).sum(-1), everywhere)
        terms["pos"] = _masked_mean((((dp_hat - targets["imu_dp"]) / p_std) ** 2).sum(-1), everywhere)
    weights = {"data": 1.0, "quat": cfg.quat_weight, "vec": cfg.vec_weight, "acc": cfg.acc_weight,
               "vel": cfg.vel_weight, "pos": cfg.pos_weight}
    total = sum(weights[k] * v for k, v in terms.items())
    return total, {k: float(v.detach()) for k, v in terms.items()}
