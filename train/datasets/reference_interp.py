"""Bring a reference (mocap) stream onto the IMU's time grid: slerp orientation, interpolate position.

Shared by the TUM-VI and EuRoC readers. An IMU sample gets a valid reference only when the
nearest reference sample is within ``max_gap_s``: across a tracking dropout, interpolating
between the last and next mocap sample would invent a ground truth nobody measured.
"""

from __future__ import annotations

import numpy as np

from imuedge.core.rotations import quat_normalize, quat_sign_continuity, quat_slerp

DEFAULT_MAX_GAP_S = 0.010


def nearest_sample_distance_s(t_ref_s: np.ndarray, t_query_s: np.ndarray) -> np.ndarray:
    """For each query time, the distance (s) to the nearest reference time."""
    idx = np.clip(np.searchsorted(t_ref_s, t_query_s), 1, len(t_ref_s) - 1)
    return np.minimum(np.abs(t_query_s - t_ref_s[idx - 1]), np.abs(t_ref_s[idx] - t_query_s))


def interpolate_reference(
    t_ref_s: np.ndarray,
    quat_ref: np.ndarray,
    pos_ref_m: np.ndarray | None,
    t_query_s: np.ndarray,
    max_gap_s: float = DEFAULT_MAX_GAP_S,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """(quat (N,4), pos (N,3) or None, valid (N,)) at ``t_query_s``; NaN where not valid."""
    quat_ref = quat_sign_continuity(quat_normalize(quat_ref))
    idx = np.clip(np.searchsorted(t_ref_s, t_query_s, side="right"), 1, len(t_ref_s) - 1)
    t0 = t_ref_s[idx - 1]
    t1 = t_ref_s[idx]
    tau = np.clip((t_query_s - t0) / (t1 - t0), 0.0, 1.0)
    quat = quat_slerp(quat_ref[idx - 1], quat_ref[idx], tau)
    inside = (t_query_s >= t_ref_s[0]) & (t_query_s <= t_ref_s[-1])
    valid = inside & (nearest_sample_distance_s(t_ref_s, t_query_s) <= max_gap_s)
    quat[~valid] = np.nan
    pos = None
    if pos_ref_m is not None:
        pos = np.stack([np.interp(t_query_s, t_ref_s, pos_ref_m[:, i]) for i in range(3)], axis=1)
        pos[~valid] = np.nan
    return quat, pos, valid


def interpolate_inside(t_query_s: np.ndarray, t_source_s: np.ndarray, values: np.ndarray) -> np.ndarray:
    """(N, k) ``values`` linearly interpolated onto ``t_query_s``; NaN outside the source's span (not extrapolated).
    For a position logged at another rate than the attitude it is paired with (PX4, ArduPilot EKF outputs)."""
    out = np.stack([np.interp(t_query_s, t_source_s, values[:, i]) for i in range(values.shape[1])], axis=1)
    out[(t_query_s < t_source_s[0]) | (t_query_s > t_source_s[-1])] = np.nan
    return out
