"""The one place where other tools' frame conventions become the project's.

The project's recordings: body frame as the IMU's axes, forward-left-up (FLU, ROS REP 103); world frame
z up (ENU, or a mocap's own z-up frame); ``quat_ref`` (w, x, y, z) rotates body vectors into the world.
PX4 and ArduPilot log in NED (world) and FRD (body): x forward and z down in both, so the same axis flip
(y → −y, z → −z, a rotation of π about x) takes FRD to FLU and NED to an x-north, y-west, z-up world.
That world is turned to ENU (a rotation of π/2 about z) so positions read east, north, up.
"""

from __future__ import annotations

import numpy as np

from imuedge.core.rotations import quat_multiply

_FLIP_Y_Z = np.array([1.0, -1.0, -1.0])
# The same as quaternions (w, x, y, z): π about x (FRD ↔ FLU, NED ↔ NWU); π/2 about z (NWU → ENU).
_Q_FLIP = np.array([0.0, 1.0, 0.0, 0.0])
_Q_NWU_TO_ENU = np.array([np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)])


def frd_to_flu(vectors_frd: np.ndarray) -> np.ndarray:
    """Body vectors (N, 3): forward-right-down → forward-left-up (rates, specific force, velocities)."""
    return np.asarray(vectors_frd, float) * _FLIP_Y_Z


def ned_to_enu(vectors_ned: np.ndarray) -> np.ndarray:
    """World vectors (N, 3): north-east-down → east-north-up (positions, velocities)."""
    v = np.asarray(vectors_ned, float)
    return np.stack([v[:, 1], v[:, 0], -v[:, 2]], axis=1)


def quat_frd_ned_to_flu_enu(quat_wxyz: np.ndarray) -> np.ndarray:
    """Attitudes (N, 4) rotating FRD body vectors into NED → the same attitudes rotating FLU into ENU:
    q' = q_nwu→enu ⊗ q_flip ⊗ q ⊗ q_flip (q_flip = π about x is its own inverse up to sign)."""
    q = np.asarray(quat_wxyz, float)
    flipped = quat_multiply(quat_multiply(np.broadcast_to(_Q_FLIP, q.shape), q), np.broadcast_to(_Q_FLIP, q.shape))
    return quat_multiply(np.broadcast_to(_Q_NWU_TO_ENU, q.shape), flipped)
