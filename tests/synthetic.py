"""Small synthetic recordings for tests: exact truth by construction, no downloaded data."""

from __future__ import annotations

import numpy as np

from imuedge.core.constants import STANDARD_GRAVITY_M_S2
from imuedge.core.recording import Recording
from imuedge.core.rotations import integrate_rates, quat_conjugate, quat_rotate


def rotating_recording(
    rate_hz: float = 100.0,
    duration_s: float = 20.0,
    rest_s: float = 3.0,
    gyro_bias_rad_s=(0.0, 0.0, 0.0),
    seed: int = 0,
    name: str = "synthetic",
) -> Recording:
    """A body that rests for ``rest_s`` then rotates smoothly in place; gyro = truth + bias."""
    rng = np.random.default_rng(seed)
    n = int(round(duration_s * rate_hz))
    t = np.arange(n) / rate_hz
    amplitude = rng.uniform(0.3, 1.0, 3)
    freq = rng.uniform(0.05, 0.3, 3)
    phase = rng.uniform(0, 2 * np.pi, 3)
    moving = np.clip((t - rest_s) / 1.0, 0.0, 1.0)[:, None]
    true_rate = moving * amplitude * np.sin(2 * np.pi * freq * t[:, None] + phase)
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    quat = integrate_rates(q0, true_rate, 1.0 / rate_hz)
    gravity_body = quat_rotate(quat_conjugate(quat), np.array([0.0, 0.0, STANDARD_GRAVITY_M_S2]))
    return Recording(
        name=name,
        source="test",
        rate_hz=rate_hz,
        t_s=t,
        gyr_rad_s=true_rate + np.asarray(gyro_bias_rad_s, float),
        acc_m_s2=gravity_body,
        quat_ref=quat,
        pos_ref_m=np.zeros((n, 3)),
        vel_ref_m_s=np.zeros((n, 3)),
        extras={"true_gyr_rad_s": true_rate},
        meta={"extra_units": {"true_gyr_rad_s": "rad/s"}},
    ).validate()
