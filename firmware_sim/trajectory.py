"""Ground-truth motion sampled at the IMU rate, with rates and specific force exactly consistent.

The truth is a zero-order-hold model over each sample interval [t_k, t_k+1]: the body rate ω_k
and the world acceleration a_k are constant over it. Then, exactly (to rounding),

    q_k+1 = q_k ⊗ exp(ω_k·dt)              (what ``imuedge.core.rotations.integrate_rates`` does)
    v_k+1 = v_k + a_k·dt,   a_k = R(q_k)·f_k + g
    p_k+1 = p_k + v_k·dt + ½·a_k·dt²

so integrating the true rates and specific force reproduces the true orientation, velocity and
position. Trajectory generators only choose smooth orientations and velocities at sample times;
``trajectory_from_samples`` derives the consistent rates, specific force and positions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imuedge.core.constants import GRAVITY_WORLD_M_S2
from imuedge.core.rotations import quat_conjugate, quat_multiply, quat_rotate, quat_sign_continuity, so3_log


@dataclass
class Trajectory:
    """True motion at the IMU's sample times (world z up)."""

    t_s: np.ndarray  # (N,)
    quat: np.ndarray  # (N, 4) body → world
    gyr_rad_s: np.ndarray  # (N, 3) body rate, held over [t_k, t_k+1]
    acc_m_s2: np.ndarray  # (N, 3) specific force in the body frame, held over [t_k, t_k+1]
    pos_m: np.ndarray  # (N, 3) world
    vel_m_s: np.ndarray  # (N, 3) world

    @property
    def rate_hz(self) -> float:
        return 1.0 / float(self.t_s[1] - self.t_s[0])


def trajectory_from_samples(rate_hz: float, quat: np.ndarray, vel_m_s: np.ndarray,
                            pos0_m: np.ndarray | None = None) -> Trajectory:
    """Consistent truth from orientations and world velocities at the sample times.

    The last sample's rate and acceleration repeat the previous interval's (nothing follows it).
    """
    n = quat.shape[0]
    dt = 1.0 / rate_hz
    quat = quat_sign_continuity(quat / np.linalg.norm(quat, axis=1, keepdims=True))
    gyr = np.empty((n, 3))
    gyr[:-1] = so3_log(quat_multiply(quat_conjugate(quat[:-1]), quat[1:])) / dt
    gyr[-1] = gyr[-2]
    accel_world = np.empty((n, 3))
    accel_world[:-1] = np.diff(vel_m_s, axis=0) / dt
    accel_world[-1] = accel_world[-2]
    specific_force = quat_rotate(quat_conjugate(quat), accel_world - GRAVITY_WORLD_M_S2)
    pos = np.empty((n, 3))
    pos[0] = np.zeros(3) if pos0_m is None else pos0_m
    steps = vel_m_s[:-1] * dt + 0.5 * accel_world[:-1] * dt**2
    pos[1:] = pos[0] + np.cumsum(steps, axis=0)
    return Trajectory(t_s=np.arange(n) * dt, quat=quat, gyr_rad_s=gyr, acc_m_s2=specific_force, pos_m=pos,
                      vel_m_s=np.asarray(vel_m_s, float))


def smooth_random_signal(rng: np.random.Generator, n: int, rate_hz: float, cutoff_hz: float, std: float) -> np.ndarray:
    """Zero-mean Gaussian noise low-passed (FFT brick-wall at ``cutoff_hz``) and scaled to ``std``."""
    spectrum = np.fft.rfft(rng.standard_normal(n))
    freqs = np.fft.rfftfreq(n, 1.0 / rate_hz)
    spectrum[freqs > cutoff_hz] = 0.0
    spectrum[0] = 0.0
    x = np.fft.irfft(spectrum, n)
    return x * (std / max(np.std(x), 1e-300))


def smootherstep(x: np.ndarray) -> np.ndarray:
    """0 → 1 with zero slope and curvature at both ends (C²): a ramp on position keeps acceleration continuous."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6.0 * x - 15.0) + 10.0)


def smoothstep(x: np.ndarray) -> np.ndarray:
    """0 → 1 with zero slope at both ends (C¹), for ramps in and out of manoeuvres."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)
