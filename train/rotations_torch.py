"""Rotation maths in torch for training losses — the same functions and conventions as
``imuedge.core.rotations`` (numpy), which tests compare against this module.

Quaternions (w, x, y, z), body → world; everything broadcasts over leading dimensions and is
differentiable (the small-angle branches use series, so gradients stay finite at zero rotation).
"""

from __future__ import annotations

import torch

_SMALL_ANGLE_RAD = 1e-6


def quat_normalize(q: torch.Tensor) -> torch.Tensor:
    return q / torch.linalg.norm(q, dim=-1, keepdim=True)


def quat_conjugate(q: torch.Tensor) -> torch.Tensor:
    return q * q.new_tensor([1.0, -1.0, -1.0, -1.0])


quat_inverse = quat_conjugate


def quat_multiply(p: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
    """Hamilton product p ⊗ q."""
    pw, px, py, pz = p.unbind(-1)
    qw, qx, qy, qz = q.unbind(-1)
    return torch.stack(
        (
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ),
        dim=-1,
    )


def quat_rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * torch.linalg.cross(u, v)
    return v + w * t + torch.linalg.cross(u, t)


def quat_sign_continuity(q: torch.Tensor) -> torch.Tensor:
    """Flip signs along dim 0 so consecutive quaternions have a non-negative dot product."""
    if q.shape[0] < 2:
        return q.clone()
    dots = torch.sum(q[1:] * q[:-1], dim=-1)
    flips = torch.cumsum((dots < 0).to(torch.int64), dim=0) % 2
    sign = torch.cat((torch.ones_like(flips[:1]), 1 - 2 * flips)).to(q.dtype)
    return q * sign.unsqueeze(-1)


def so3_exp(rotvec_rad: torch.Tensor) -> torch.Tensor:
    angle = torch.linalg.norm(rotvec_rad, dim=-1, keepdim=True)
    small = angle < _SMALL_ANGLE_RAD
    safe_angle = torch.where(small, torch.ones_like(angle), angle)
    half_sinc = torch.where(small, 0.5 - angle**2 / 48.0, torch.sin(safe_angle / 2.0) / safe_angle)
    return torch.cat((torch.cos(angle / 2.0), half_sinc * rotvec_rad), dim=-1)


def so3_log(q: torch.Tensor) -> torch.Tensor:
    q = torch.where(q[..., :1] < 0.0, -q, q)
    w = q[..., :1]
    v = q[..., 1:]
    n = torch.linalg.norm(v, dim=-1, keepdim=True)
    small = n < _SMALL_ANGLE_RAD
    safe_n = torch.where(small, torch.ones_like(n), n)
    safe_w = torch.where(small, w, torch.ones_like(w))
    scale = torch.where(
        small, 2.0 / safe_w * (1.0 - n**2 / (3.0 * safe_w**2)), 2.0 * torch.atan2(n, w) / safe_n
    )
    return scale * v


def quat_angle_rad(q: torch.Tensor) -> torch.Tensor:
    return 2.0 * torch.atan2(torch.linalg.norm(q[..., 1:], dim=-1), torch.abs(q[..., 0]))


def _prefix_products(increments: torch.Tensor) -> torch.Tensor:
    """Running products along dim 0 (Hillis–Steele scan, as in the numpy module)."""
    prefix = increments
    shift = 1
    while shift < prefix.shape[0]:
        prefix = torch.cat((prefix[:shift], quat_multiply(prefix[:-shift], prefix[shift:])), dim=0)
        shift *= 2
    return quat_normalize(prefix)


def integrate_rates(q0: torch.Tensor, gyr_rad_s: torch.Tensor, dt_s: torch.Tensor | float) -> torch.Tensor:
    """Orientations (N, 4): q[k+1] = q[k] ⊗ exp(ω[k]·dt[k]), q[0] = q0."""
    n = gyr_rad_s.shape[0]
    q0 = quat_normalize(q0)
    if n < 2:
        return q0.expand(n, 4).clone()
    dt = torch.as_tensor(dt_s, dtype=gyr_rad_s.dtype).expand(n - 1)
    increments = so3_exp(gyr_rad_s[:-1] * dt.unsqueeze(-1))
    return torch.cat((q0.unsqueeze(0), quat_multiply(q0, _prefix_products(increments))), dim=0)


def quat_to_euler_rpy(q: torch.Tensor) -> torch.Tensor:
    w, x, y, z = q.unbind(-1)
    roll = torch.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = torch.asin(torch.clamp(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = torch.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return torch.stack((roll, pitch, yaw), dim=-1)


def euler_rpy_to_quat(rpy_rad: torch.Tensor) -> torch.Tensor:
    half = rpy_rad / 2.0
    cr, cp, cy = torch.cos(half).unbind(-1)
    sr, sp, sy = torch.sin(half).unbind(-1)
    return torch.stack(
        (
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ),
        dim=-1,
    )


def error_quat_world(q_est: torch.Tensor, q_ref: torch.Tensor) -> torch.Tensor:
    return quat_normalize(quat_multiply(q_est, quat_conjugate(q_ref)))


def heading_inclination_rad(q_err_world: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    w = q_err_world[..., 0]
    z = q_err_world[..., 3]
    total = 2.0 * torch.atan2(torch.linalg.norm(q_err_world[..., 1:], dim=-1), torch.abs(w))
    heading = 2.0 * torch.atan2(torch.abs(z), torch.abs(w))
    inclination = 2.0 * torch.atan2(torch.hypot(q_err_world[..., 1], q_err_world[..., 2]), torch.hypot(w, z))
    return total, heading, inclination
