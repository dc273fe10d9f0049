"""A racing quadrotor: aggressive 3-D laps at 15–25 m/s, several g, yaw spins up to about 1000 °/s
(the UZH-FPV flights that DPI-LSTM trains on).

Position is a figure-of-eight lap with altitude changes, a time-warped phase (laps speed up and
slow down) and a band-limited slalom perturbation. Attitude follows by differential flatness:
the body z axis is the thrust direction a − g, and yaw is the course plus random spins.
The drone rests on the ground for ``rest_s`` and takes off over 3 s.
"""

from __future__ import annotations

import numpy as np

from imuedge.core.rotations import matrix_to_quat
from imuedge.firmware_sim.trajectory import (
    GRAVITY_WORLD_M_S2,
    Trajectory,
    smooth_random_signal,
    smootherstep,
    trajectory_from_samples,
)

# Keep the thrust direction well defined: never accelerate downward faster than this fraction of g,
# and tilt at most this far (beyond it the yaw construction below nears its singularity at 90°;
# the missing horizontal thrust reads as aerodynamic side force, and the truth stays consistent).
_MIN_THRUST_UP_FRACTION = 0.3
_MAX_TILT_RAD = np.deg2rad(65.0)


def _yaw_spins(rng: np.random.Generator, t: np.ndarray, start_s: float) -> np.ndarray:
    """Yaw offset (rad) made of full spins, each 0.8–1.2 s long (peak 560–840 °/s), about every 10 s."""
    offset = np.zeros_like(t)
    when = start_s + 5.0
    while when < t[-1] - 2.0:
        duration = rng.uniform(0.8, 1.2)
        offset += rng.choice([-1, 1]) * 2 * np.pi * smootherstep((t - when) / duration)
        when += rng.uniform(6.0, 14.0)
    return offset


def quadrotor_trajectory(rng: np.random.Generator, duration_s: float, rate_hz: float = 500.0, rest_s: float = 5.0) -> Trajectory:
    n_out = int(round(duration_s * rate_hz))
    n = n_out + int(rate_hz)  # one extra second, cut off below: np.gradient is one-sided at the ends
    dt = 1.0 / rate_hz
    t = np.arange(n) * dt
    flying = smootherstep((t - rest_s) / 3.0)
    lap_s = rng.uniform(8.0, 11.0)
    warp = 1.0 + smooth_random_signal(rng, n, rate_hz, 0.05, 0.15)
    phase = 2 * np.pi / lap_s * np.cumsum(warp * flying) * dt
    size_x, size_y, size_z = rng.uniform(18, 26), rng.uniform(7, 11), rng.uniform(1.5, 3.0)
    slalom = np.column_stack([smooth_random_signal(rng, n, rate_hz, 0.4, 1.0) for _ in range(3)])
    slalom[:, 2] *= 0.3
    pos = np.column_stack([
        size_x * np.sin(phase),
        size_y * np.sin(2 * phase),
        3.0 + size_z * np.sin(3 * phase + 0.5),
    ]) * flying[:, None] + slalom * flying[:, None]
    vel = np.gradient(pos, dt, axis=0)
    acc = np.gradient(vel, dt, axis=0)
    thrust = acc - GRAVITY_WORLD_M_S2
    thrust[:, 2] = np.maximum(thrust[:, 2], _MIN_THRUST_UP_FRACTION * -GRAVITY_WORLD_M_S2[2])
    horizontal = np.hypot(thrust[:, 0], thrust[:, 1])
    limit = np.tan(_MAX_TILT_RAD) * thrust[:, 2]
    thrust[:, :2] *= np.minimum(1.0, limit / np.maximum(horizontal, 1e-12))[:, None]
    z_body = thrust / np.linalg.norm(thrust, axis=1, keepdims=True)
    # the lap's own direction of travel: defined everywhere (cos φ and cos 2φ never vanish together),
    # unlike the velocity's, which is undefined on the ground
    course = np.unwrap(np.arctan2(2 * size_y * np.cos(2 * phase), size_x * np.cos(phase)))
    yaw = course + _yaw_spins(rng, t, rest_s)
    x_course = np.column_stack([np.cos(yaw), np.sin(yaw), np.zeros(n)])
    y_body = np.cross(z_body, x_course)
    y_body /= np.linalg.norm(y_body, axis=1, keepdims=True)
    x_body = np.cross(y_body, z_body)
    quat = matrix_to_quat(np.stack([x_body, y_body, z_body], axis=2))
    return trajectory_from_samples(rate_hz, quat[:n_out], vel[:n_out], pos0_m=pos[0])
