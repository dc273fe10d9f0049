"""DVL dead reckoning: position from body-frame DVL velocity and an attitude (UGDN Tables 5–6).

p[k+1] = p[k] + R(q[k]) · v_dvl[k] · dt[k], where v_dvl[k] is the latest valid DVL velocity at or
before frame k (the DVL reports at 5 Hz; between reports and through short bottom-lock losses the
last velocity is held, the usual choice of a DVL-aided AUV). Before the first report the velocity
is zero (the vehicle starts at its dock). The attitude is the only thing the compared methods
change, which is what makes the table a test of the gyro correction.
"""

from __future__ import annotations

import numpy as np

from imuedge.core.rotations import quat_rotate


def hold_last_valid(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(N, 3) with each row replaced by the latest valid row at or before it (zeros before the first)."""
    index = np.where(valid, np.arange(len(valid)), -1)
    np.maximum.accumulate(index, out=index)
    held = np.zeros_like(values)
    seen = index >= 0
    held[seen] = values[index[seen]]
    return held


def dvl_dead_reckoning_m(t_s: np.ndarray, quat: np.ndarray, dvl_vel_body_m_s: np.ndarray, dvl_valid: np.ndarray,
                         p0_m: np.ndarray, k0: int = 0) -> np.ndarray:
    """Positions (N, 3) from frame k0 (NaN before), starting at ``p0_m``."""
    n = len(t_s)
    out = np.full((n, 3), np.nan)
    v_body = hold_last_valid(np.nan_to_num(dvl_vel_body_m_s[k0:]), dvl_valid[k0:].astype(bool))
    v_world = quat_rotate(quat[k0:], v_body)
    steps = v_world[:-1] * np.diff(t_s[k0:])[:, None]
    out[k0] = p0_m
    out[k0 + 1:] = p0_m + np.cumsum(steps, axis=0)
    return out
