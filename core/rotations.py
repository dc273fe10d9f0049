"""Rotation maths in numpy: quaternions (w, x, y, z), SO(3) exp/log, rate integration, Euler angles.

Conventions (shared with ``imuedge.train.rotations_torch``, which mirrors every function here):
- a quaternion q rotates body vectors into the world frame: v_world = q ⊗ v_body ⊗ q*;
- every function broadcasts over leading axes: arrays are (..., 4) or (..., 3);
- Euler angles are intrinsic Z-Y-X (yaw, pitch, roll), returned as (roll, pitch, yaw) in rad.

This module is the numpy home of the maths; runtime/ and firmware_sim/ import it, never torch.
"""

from __future__ import annotations

import numpy as np

# Below this rotation angle (rad) the exp/log maps switch to their Taylor series, where the
# closed forms lose precision to cancellation (sin(x)/x, atan2(n, w)/n).
_SMALL_ANGLE_RAD = 1e-6


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternion(s) of the same direction as ``q``."""
    q = np.asarray(q, dtype=float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate; for a unit quaternion this is the inverse rotation."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


quat_inverse = quat_conjugate


def quat_multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product p ⊗ q (apply q first, then p)."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack(
        (
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ),
        axis=-1,
    )


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vector(s) ``v`` (..., 3) by unit quaternion(s) ``q``: q ⊗ v ⊗ q*."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_sign_continuity(q: np.ndarray) -> np.ndarray:
    """Flip signs along axis 0 so consecutive quaternions have a non-negative dot product.

    q and -q are the same rotation; a sequence that jumps between them breaks interpolation,
    filtering and learning targets.
    """
    q = np.array(q, dtype=float, copy=True)
    if q.shape[0] < 2:
        return q
    dots = np.sum(q[1:] * q[:-1], axis=-1)
    flips = np.cumsum(dots < 0.0, axis=0) % 2
    q[1:][flips == 1] *= -1.0
    return q


def so3_exp(rotvec_rad: np.ndarray) -> np.ndarray:
    """Unit quaternion of the rotation vector (axis × angle, rad)."""
    r = np.asarray(rotvec_rad, dtype=float)
    angle = np.linalg.norm(r, axis=-1, keepdims=True)
    small = angle < _SMALL_ANGLE_RAD
    safe_angle = np.where(small, 1.0, angle)
    # sin(θ/2)/θ, with its series 1/2 − θ²/48 near zero
    half_sinc = np.where(small, 0.5 - angle**2 / 48.0, np.sin(safe_angle / 2.0) / safe_angle)
    return np.concatenate((np.cos(angle / 2.0), half_sinc * r), axis=-1)


def so3_log(q: np.ndarray) -> np.ndarray:
    """Rotation vector (rad, angle in [0, π]) of unit quaternion(s) ``q``.

    Uses 2·atan2(|v|, |w|), which stays accurate both near 0 and near π (where arccos(w) and
    arcsin(|v|) respectively lose precision).
    """
    q = np.asarray(q, dtype=float)
    q = np.where(q[..., :1] < 0.0, -q, q)  # pick the hemisphere with angle ≤ π
    w = q[..., :1]
    v = q[..., 1:]
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    small = n < _SMALL_ANGLE_RAD
    safe_n = np.where(small, 1.0, n)
    safe_w = np.where(small, w, 1.0)
    # 2·atan2(n, w)/n, with its series 2/w·(1 − n²/(3w²)) near zero
    scale = np.where(small, 2.0 / safe_w * (1.0 - n**2 / (3.0 * safe_w**2)), 2.0 * np.arctan2(n, w) / safe_n)
    return scale * v


def quat_angle_rad(q: np.ndarray) -> np.ndarray:
    """Rotation angle in [0, π] of unit quaternion(s) ``q`` (the SO(3) geodesic distance to identity)."""
    q = np.asarray(q, dtype=float)
    return 2.0 * np.arctan2(np.linalg.norm(q[..., 1:], axis=-1), np.abs(q[..., 0]))


def _prefix_products(increments: np.ndarray) -> np.ndarray:
    """Running products inc[0] ⊗ inc[1] ⊗ … ⊗ inc[k] for every k, by a Hillis–Steele scan.

    log2(N) vectorised passes instead of N Python-level products: the 285.7 Hz, 3-minute BROAD
    trials integrate in milliseconds. The quaternion product is associative, so the result equals
    the sequential product up to rounding.
    """
    prefix = np.array(increments, dtype=float, copy=True)
    shift = 1
    while shift < prefix.shape[0]:
        prefix[shift:] = quat_multiply(prefix[:-shift], prefix[shift:])
        shift *= 2
    return quat_normalize(prefix)


def integrate_rates(q0: np.ndarray, gyr_rad_s: np.ndarray, dt_s: np.ndarray | float) -> np.ndarray:
    """Orientations (N, 4) from body angular rates by q[k+1] = q[k] ⊗ exp(ω[k]·dt[k]).

    ``gyr_rad_s`` is (N, 3); ``dt_s`` is a scalar or (N-1,) (the step from sample k to k+1). The rate
    of sample k is held over [t_k, t_k+1], as an IMU's sample-and-hold output is. q[0] = q0.
    """
    gyr = np.asarray(gyr_rad_s, dtype=float)
    n = gyr.shape[0]
    out = np.empty((n, 4))
    out[0] = quat_normalize(q0)
    if n < 2:
        return out
    dt = np.broadcast_to(np.asarray(dt_s, dtype=float), (n - 1,))
    increments = so3_exp(gyr[:-1] * dt[:, None])
    out[1:] = quat_multiply(out[0], _prefix_products(increments))
    return out


def matrix_to_quat(r: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices (columns: body axes in world) → (..., 4) unit quaternions.

    Shepperd's method: of the four ways to build q (each = 4·q_i·q), use the one whose pivot q_i
    is largest, so no component is recovered from a small number (accurate to rounding for every
    rotation). The sign is arbitrary; apply ``quat_sign_continuity`` along a sequence.
    """
    r = np.asarray(r, dtype=float)
    m = lambda i, j: r[..., i, j]  # noqa: E731 — keeps the four rows below readable
    trace = m(0, 0) + m(1, 1) + m(2, 2)
    candidates = np.stack(
        (
            np.stack((1 + trace, m(2, 1) - m(1, 2), m(0, 2) - m(2, 0), m(1, 0) - m(0, 1)), axis=-1),
            np.stack((m(2, 1) - m(1, 2), 1 + m(0, 0) - m(1, 1) - m(2, 2), m(0, 1) + m(1, 0), m(0, 2) + m(2, 0)), axis=-1),
            np.stack((m(0, 2) - m(2, 0), m(0, 1) + m(1, 0), 1 - m(0, 0) + m(1, 1) - m(2, 2), m(1, 2) + m(2, 1)), axis=-1),
            np.stack((m(1, 0) - m(0, 1), m(0, 2) + m(2, 0), m(1, 2) + m(2, 1), 1 - m(0, 0) - m(1, 1) + m(2, 2)), axis=-1),
        ),
        axis=-2,
    )
    pivots = np.stack([candidates[..., i, i] for i in range(4)], axis=-1)
    best = np.argmax(pivots, axis=-1)[..., None, None]
    chosen = np.take_along_axis(candidates, np.broadcast_to(best, best.shape[:-1] + (4,)), axis=-2)[..., 0, :]
    return quat_normalize(chosen)


def quat_to_euler_rpy(q: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) in rad of unit quaternion(s), intrinsic Z-Y-X; pitch clipped to ±π/2."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = np.moveaxis(q, -1, 0)
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.stack((roll, pitch, yaw), axis=-1)


def euler_rpy_to_quat(rpy_rad: np.ndarray) -> np.ndarray:
    """Unit quaternion(s) of (roll, pitch, yaw) in rad, intrinsic Z-Y-X (q = qz(yaw)·qy(pitch)·qx(roll))."""
    rpy = np.asarray(rpy_rad, dtype=float)
    cr, cp, cy = (np.cos(rpy[..., i] / 2.0) for i in range(3))
    sr, sp, sy = (np.sin(rpy[..., i] / 2.0) for i in range(3))
    return np.stack(
        (
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ),
        axis=-1,
    )


def quat_about_z(angle_rad: np.ndarray | float) -> np.ndarray:
    """Quaternion(s) of a rotation by ``angle_rad`` about the world vertical (z)."""
    a = np.asarray(angle_rad, dtype=float)
    zeros = np.zeros_like(a)
    return np.stack((np.cos(a / 2.0), zeros, zeros, np.sin(a / 2.0)), axis=-1)


def quat_heading_rad(q: np.ndarray) -> np.ndarray:
    """Angle (rad, (−π, π]) of the twist of ``q`` about the world z axis (swing-twist split)."""
    q = np.asarray(q, dtype=float)
    return 2.0 * np.arctan2(q[..., 3], q[..., 0])


def wrap_angle_rad(angle_rad: np.ndarray) -> np.ndarray:
    """Wrap angle(s) to [−π, π)."""
    return (np.asarray(angle_rad, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


def quat_slerp(q0: np.ndarray, q1: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Spherical interpolation between unit quaternions, tau ∈ [0, 1] (broadcast over leading axes)."""
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float)
    tau = np.asarray(tau, dtype=float)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0.0, -q1, q1)  # shortest arc
    delta = so3_log(quat_multiply(quat_conjugate(q0), q1))
    return quat_normalize(quat_multiply(q0, so3_exp(tau * delta)))


def error_quat_world(q_est: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    """Estimation error expressed in the world frame, q_est ⊗ q_ref* (as in the BROAD benchmark)."""
    return quat_normalize(quat_multiply(q_est, quat_conjugate(q_ref)))


def heading_inclination_rad(q_err_world: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """BROAD's split of a world-frame error quaternion into (total, heading, inclination), rad.

    total = full rotation angle; heading = the twist about the world vertical; inclination = the
    remaining swing (the tilt error), following Laidig et al., BROAD (Data 6(7), 2021).
    """
    q = np.asarray(q_err_world, dtype=float)
    w = q[..., 0]
    z = q[..., 3]
    # atan2 rather than arccos(|w|): arccos loses all precision near the identity (w rounds to 1)
    total = 2.0 * np.arctan2(np.linalg.norm(q[..., 1:], axis=-1), np.abs(w))
    heading = 2.0 * np.arctan2(np.abs(z), np.abs(w))
    inclination = 2.0 * np.arctan2(np.hypot(q[..., 1], q[..., 2]), np.hypot(w, z))
    return total, heading, inclination


def level_from_accelerometer(acc_m_s2: np.ndarray) -> np.ndarray:
    """Quaternion (heading zero) that maps the measured specific force onto world +z."""
    a = np.asarray(acc_m_s2, float) / np.linalg.norm(acc_m_s2)
    # rotation taking body vector a onto world z: axis a × z, angle acos(a·z)
    w = 1.0 + a[2]
    q = np.array([w, a[1], -a[0], 0.0]) if w > 1e-9 else np.array([0.0, 1.0, 0.0, 0.0])
    return q / np.linalg.norm(q)
