"""IMU preintegration over windows (Forster et al. 2017) and its inverse, the navigation equations.

For a window from frame s to frame k (Δt = t_k − t_s, g = (0, 0, −9.80665) m/s², z up):

    ΔR = R_sᵀ R_k
    Δv = R_sᵀ (v_k − v_s − g Δt)
    Δp = R_sᵀ (p_k − p_s − v_s Δt − ½ g Δt²)

These depend on the IMU over the window only, which is why DPI-LSTM estimates them; composing
them from a known start state is dead reckoning (``compose_increments``). The same functions give
the truth (from reference poses and velocities), the raw-IMU physics targets (from measured
rates and specific force) and the INS baselines (compose the IMU's own increments).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imuedge.core.constants import GRAVITY_WORLD_M_S2
from imuedge.core.dpi_pose import DpiPose
from imuedge.core.rotations import integrate_rates, quat_conjugate, quat_multiply, quat_rotate


@dataclass
class Increments:
    """Preintegrated increments for windows (starts[i] → ends[i]); arrays indexed by window."""

    starts: np.ndarray  # (M,) frame index s
    ends: np.ndarray  # (M,) frame index k
    dt_s: np.ndarray  # (M,) t_k − t_s
    dq: np.ndarray  # (M, 4) ΔR as a unit quaternion
    dv_m_s: np.ndarray  # (M, 3)
    dp_m: np.ndarray  # (M, 3)


def truth_increments(t_s, quat_ref, pos_ref_m, vel_ref_m_s, starts, ends) -> Increments:
    """Increments of a reference trajectory (NaN where the reference is NaN)."""
    dt = t_s[ends] - t_s[starts]
    q_s_inv = quat_conjugate(quat_ref[starts])
    dq = quat_multiply(q_s_inv, quat_ref[ends])
    dv = quat_rotate(q_s_inv, vel_ref_m_s[ends] - vel_ref_m_s[starts] - GRAVITY_WORLD_M_S2 * dt[:, None])
    dp = quat_rotate(q_s_inv, pos_ref_m[ends] - pos_ref_m[starts] - vel_ref_m_s[starts] * dt[:, None]
                     - 0.5 * GRAVITY_WORLD_M_S2 * dt[:, None] ** 2)
    return Increments(starts, ends, dt, dq, dv, dp)


def imu_increments(t_s, gyr_rad_s, acc_m_s2, starts, ends, attitude: np.ndarray | None = None) -> Increments:
    """Increments of measured rates and specific force (ZOH over each frame interval).

    ``attitude`` (N, 4), when given, replaces the gyro integration (e.g. a Mahony attitude);
    only its relative rotations are used. Prefix sums in an arbitrary frame I: V[k] = Σ a_j dt_j,
    P[k] = Σ (V[j] dt_j + ½ a_j dt_j²) with a_j = R_j f_j; then Δv = R_sᵀ(V_k − V_s) and
    Δp = R_sᵀ(P_k − P_s − V_s Δt).
    """
    dt = np.diff(t_s)
    q = integrate_rates(np.array([1.0, 0.0, 0.0, 0.0]), gyr_rad_s, dt) if attitude is None else attitude
    a = quat_rotate(q[:-1], acc_m_s2[:-1])
    v_prefix = np.vstack([np.zeros(3), np.cumsum(a * dt[:, None], axis=0)])
    p_prefix = np.vstack([np.zeros(3), np.cumsum(v_prefix[:-1] * dt[:, None] + 0.5 * a * dt[:, None] ** 2, axis=0)])
    window_dt = t_s[ends] - t_s[starts]
    q_s_inv = quat_conjugate(q[starts])
    dq = quat_multiply(q_s_inv, q[ends])
    dv = quat_rotate(q_s_inv, v_prefix[ends] - v_prefix[starts])
    dp = quat_rotate(q_s_inv, p_prefix[ends] - p_prefix[starts] - v_prefix[starts] * window_dt[:, None])
    return Increments(starts, ends, window_dt, dq, dv, dp)


def compose_increments(q0, v0_m_s, p0_m, increments: Increments) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Navigation equations over consecutive windows → (quat, velocity, position) at each window end."""
    m = len(increments.dt_s)
    quats, vels, poss = np.empty((m, 4)), np.empty((m, 3)), np.empty((m, 3))
    pose = DpiPose(q0, velocity_m_s=v0_m_s, position_m=p0_m)
    for i in range(m):
        pose.compose(increments.dq[i], increments.dv_m_s[i], increments.dp_m[i], increments.dt_s[i])
        quats[i], vels[i], poss[i] = pose.quat, pose.velocity_m_s, pose.position_m
    return quats, vels, poss
