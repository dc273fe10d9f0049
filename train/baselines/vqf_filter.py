"""VQF 6D through the ``vqf`` package (Laidig & Seel, Information Fusion 91, 2023), default parameters."""

from __future__ import annotations

import numpy as np

from imuedge.core.recording import Recording


def vqf_6d(recording: Recording) -> np.ndarray:
    """VQF's 6D orientation (N, 4), w,x,y,z body → world (z up), heading arbitrary."""
    from vqf import VQF  # train extra

    sample_time_s = 1.0 / recording.rate_hz
    vqf = VQF(sample_time_s)
    out = vqf.updateBatch(
        np.ascontiguousarray(recording.gyr_rad_s, dtype=np.float64),
        np.ascontiguousarray(recording.acc_m_s2, dtype=np.float64),
    )
    return np.asarray(out["quat6D"], float)
