"""A surface/underwater vehicle at about 6 knots: straight legs, circles, sharp turns, irregular
manoeuvres and small wave-induced roll, pitch and heave (the UGDN boat trials).

The vehicle rests at its dock for ``rest_s`` (truly still, so start-up rest calibration applies),
then accelerates to cruise speed; wave motion ramps in with the speed. Course follows heading
(no current); orientation = yaw·pitch·roll (Z-Y-X), roll also heels into turns.
"""

from __future__ import annotations

import numpy as np

from imuedge.core.rotations import euler_rpy_to_quat
from imuedge.firmware_sim.trajectory import Trajectory, smooth_random_signal, smoothstep, trajectory_from_samples

KNOT_M_S = 0.514444
DEG = np.pi / 180.0


def _heading_rate_schedule(rng: np.random.Generator, n: int, rate_hz: float, speed_m_s: float) -> np.ndarray:
    """Yaw rate (rad/s) made of random manoeuvre segments, smoothed over 2 s."""
    rate = np.zeros(n)
    k = 0
    while k < n:
        kind = rng.choice(["straight", "circle", "sharp_turn", "irregular"], p=[0.35, 0.2, 0.25, 0.2])
        if kind == "straight":
            length = int(rng.uniform(30, 120) * rate_hz)
            segment = np.zeros(length)
        elif kind == "circle":
            radius_m = rng.uniform(30, 80)
            length = int(2 * np.pi * radius_m / speed_m_s * rate_hz)
            segment = np.full(length, rng.choice([-1, 1]) * speed_m_s / radius_m)
        elif kind == "sharp_turn":
            turn_rate = rng.uniform(8, 20) * DEG
            angle = rng.uniform(60, 180) * DEG
            length = max(1, int(angle / turn_rate * rate_hz))
            segment = np.full(length, rng.choice([-1, 1]) * turn_rate)
        else:
            length = int(rng.uniform(30, 90) * rate_hz)
            segment = smooth_random_signal(rng, length, rate_hz, 0.05, 3.0 * DEG)
        rate[k : k + length] = segment[: n - k]
        k += length
    window = int(2 * rate_hz)
    return np.convolve(rate, np.ones(window) / window, mode="same")


def _waves(rng: np.random.Generator, t: np.ndarray, amplitude: float, periods_s: tuple[float, float]) -> np.ndarray:
    """Sum of three sinusoids with random periods in ``periods_s`` and random phases."""
    out = np.zeros_like(t)
    for _ in range(3):
        period = rng.uniform(*periods_s)
        out += rng.uniform(0.3, 1.0) * amplitude / 2 * np.sin(2 * np.pi * t / period + rng.uniform(0, 2 * np.pi))
    return out


def auv_trajectory(rng: np.random.Generator, duration_s: float, rate_hz: float = 100.0, rest_s: float = 20.0) -> Trajectory:
    n = int(round(duration_s * rate_hz))
    t = np.arange(n) / rate_hz
    cruise_m_s = rng.uniform(5.0, 7.0) * KNOT_M_S
    underway = smoothstep((t - rest_s) / 20.0)  # 0 at the dock, 1 at cruise after 20 s
    speed = cruise_m_s * underway * (1.0 + smooth_random_signal(rng, n, rate_hz, 0.02, 0.05))
    yaw_rate = _heading_rate_schedule(rng, n, rate_hz, cruise_m_s) * underway
    yaw = rng.uniform(-np.pi, np.pi) + np.cumsum(yaw_rate) / rate_hz
    wave_roll = _waves(rng, t, rng.uniform(2.0, 5.0) * DEG, (4.0, 9.0))
    wave_pitch = _waves(rng, t, rng.uniform(1.0, 3.0) * DEG, (3.0, 7.0))
    heave_m = _waves(rng, t, rng.uniform(0.1, 0.4), (3.0, 8.0)) * underway
    roll = underway * wave_roll - 0.1 * yaw_rate * speed  # heel into turns (about 2–4° in a sharp turn)
    pitch = underway * wave_pitch
    quat = euler_rpy_to_quat(np.column_stack([roll, pitch, yaw]))
    vel = np.column_stack([speed * np.cos(yaw), speed * np.sin(yaw), np.gradient(heave_m, 1.0 / rate_hz)])
    return trajectory_from_samples(rate_hz, quat, vel, pos0_m=np.array([0.0, 0.0, heave_m[0]]))
