"""Doppler velocity log at 5 Hz: bottom-track velocity in the body frame, altitude, dropouts.

Error: a per-power-up scale error within ±0.2 % plus white noise of 0.2 % of speed + 0.2 cm/s
(the "±0.2 % ±0.2 cm/s" class of the UGDN paper's DVL). Dropouts: random losses of bottom lock of
1–10 s about twice a minute, and whenever the seabed is beyond range.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imuedge.core.rotations import quat_conjugate, quat_rotate
from imuedge.firmware_sim.trajectory import Trajectory, smooth_random_signal


@dataclass(frozen=True)
class DvlSpec:
    rate_hz: float = 5.0
    scale_error_max: float = 0.002
    noise_relative: float = 0.002
    noise_floor_m_s: float = 0.002
    dropouts_per_min: float = 2.0
    dropout_s: tuple[float, float] = (1.0, 10.0)
    max_altitude_m: float = 80.0


@dataclass
class DvlSamples:
    """DVL output on the IMU's time grid: NaN between DVL samples and during dropouts."""

    vel_body_m_s: np.ndarray  # (N, 3)
    altitude_m: np.ndarray  # (N,)
    valid: np.ndarray  # (N,) bool, True where a DVL sample with bottom lock exists


def simulate_dvl(trajectory: Trajectory, rng: np.random.Generator, spec: DvlSpec = DvlSpec()) -> DvlSamples:
    n = trajectory.t_s.shape[0]
    imu_rate_hz = trajectory.rate_hz
    step = int(round(imu_rate_hz / spec.rate_hz))
    sample = np.zeros(n, bool)
    sample[::step] = True
    depth_of_seabed = 40.0 + smooth_random_signal(rng, n, imu_rate_hz, 0.002, 15.0)
    altitude = depth_of_seabed + trajectory.pos_m[:, 2]  # z is up: the vehicle at z, seabed at −depth
    lock = altitude < spec.max_altitude_m
    t = trajectory.t_s
    for _ in range(rng.poisson(spec.dropouts_per_min * t[-1] / 60.0)):
        start = rng.uniform(0, t[-1])
        lock &= ~((t >= start) & (t < start + rng.uniform(*spec.dropout_s)))
    valid = sample & lock
    true_body = quat_rotate(quat_conjugate(trajectory.quat), trajectory.vel_m_s)
    speed = np.linalg.norm(true_body, axis=1, keepdims=True)
    noise = rng.standard_normal((n, 3)) * (spec.noise_relative * speed + spec.noise_floor_m_s)
    scale = 1.0 + rng.uniform(-1, 1) * spec.scale_error_max
    vel = np.where(valid[:, None], scale * true_body + noise, np.nan)
    return DvlSamples(vel_body_m_s=vel, altitude_m=np.where(valid, altitude, np.nan), valid=valid)
