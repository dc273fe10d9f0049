"""Strapdown inertial navigation: position from specific force, given an attitude (DPI-LSTM's INS baselines).

a_world = R(q)·f_body + g_world with g_world = (0, 0, −g) (z up); velocity and position follow by
trapezoidal integration. Starts from the reference position and velocity at k0 (velocity from
the reference where given, else from the reference positions by a central difference over ±0.1 s).
"""

from __future__ import annotations

import numpy as np

from imuedge.core.constants import GRAVITY_WORLD_M_S2
from imuedge.core.errors import DataError
from imuedge.core.recording import Recording
from imuedge.core.rotations import quat_rotate

_VELOCITY_HALF_WINDOW_S = 0.1


def initial_velocity_m_s(recording: Recording, k0: int) -> np.ndarray:
    """Reference velocity at sample k0 (world frame)."""
    if recording.vel_ref_m_s is not None and np.all(np.isfinite(recording.vel_ref_m_s[k0])):
        return recording.vel_ref_m_s[k0].copy()
    if recording.pos_ref_m is None:
        raise DataError(f"recording {recording.name!r}: no reference position, cannot start an INS")
    t = recording.t_s
    lo = int(np.searchsorted(t, t[k0] - _VELOCITY_HALF_WINDOW_S))
    hi = min(int(np.searchsorted(t, t[k0] + _VELOCITY_HALF_WINDOW_S)), len(t) - 1)
    p = recording.pos_ref_m
    ok = [i for i in range(lo, hi + 1) if np.all(np.isfinite(p[i]))]
    if len(ok) < 2:
        return np.zeros(3)
    return (p[ok[-1]] - p[ok[0]]) / (t[ok[-1]] - t[ok[0]])


def strapdown_positions_m(recording: Recording, q_est: np.ndarray, acc_m_s2: np.ndarray, k0: int) -> np.ndarray:
    """Positions (N, 3), NaN before k0, from attitude ``q_est`` and specific force ``acc_m_s2``."""
    n = recording.n_samples
    out = np.full((n, 3), np.nan)
    if recording.pos_ref_m is None or not np.all(np.isfinite(recording.pos_ref_m[k0])):
        return out
    acc_world = quat_rotate(q_est[k0:], acc_m_s2[k0:]) + GRAVITY_WORLD_M_S2
    dt = np.diff(recording.t_s[k0:])[:, None]
    vel = np.empty_like(acc_world)
    vel[0] = initial_velocity_m_s(recording, k0)
    vel[1:] = vel[0] + np.cumsum(0.5 * (acc_world[1:] + acc_world[:-1]) * dt, axis=0)
    pos = np.empty_like(vel)
    pos[0] = recording.pos_ref_m[k0]
    pos[1:] = pos[0] + np.cumsum(0.5 * (vel[1:] + vel[:-1]) * dt, axis=0)
    out[k0:] = pos
    return out
