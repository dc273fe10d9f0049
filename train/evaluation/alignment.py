"""How every baseline is started and aligned, so that methods are compared on equal terms.

Every estimate starts from the reference orientation at the first sample with a valid reference
(k0), fused rows included: the attitude filter's state is set to it (heading too), so open-loop and
fused rows start from the same state and later heading drift is each method's own.
``align_heading_at`` is for an estimate that cannot be started there (DPI-LSTM's Mahony INS, started
levelled from the accelerometer): rotated once about the world vertical to match the reference at k0.
"""

from __future__ import annotations

import numpy as np

from imuedge.core.rotations import quat_about_z, quat_conjugate, quat_heading_rad, quat_multiply


def align_heading_at(q_est: np.ndarray, q_ref: np.ndarray, index: int) -> np.ndarray:
    """``q_est`` rotated about the world z axis so that its heading equals the reference's at ``index``."""
    offset = quat_multiply(q_ref[index], quat_conjugate(q_est[index]))
    return quat_multiply(quat_about_z(quat_heading_rad(offset)), q_est)


def start_from_reference(q_est_from_k0: np.ndarray, n_samples: int, k0: int) -> np.ndarray:
    """A full-length (N, 4) estimate: NaN before k0 (no estimate exists there), then ``q_est_from_k0``."""
    out = np.full((n_samples, 4), np.nan)
    out[k0:] = q_est_from_k0
    return out
