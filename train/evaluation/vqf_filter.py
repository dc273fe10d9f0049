"""VQF 6D through the ``vqf`` package (Laidig & Seel, Information Fusion 91, 2023), default parameters."""

from __future__ import annotations

import numpy as np

from imuedge.core.recording import Recording


def vqf_6d(recording: Recording, k0: int = 0) -> np.ndarray:
    """VQF's 6D orientation (N − k0, 4), w,x,y,z body → world (z up), from the reference orientation at ``k0``.

    The sample time is the mean step of the recording's own clock, not its nominal rate: TUM-VI's 200 Hz IMU
    runs at 199.37 Hz, and 1/200 s made every rotation 0.32 % too large (heading 4–12° off in 2 minutes)."""
    from vqf import VQF  # train extra

    vqf = VQF(float(np.mean(np.diff(recording.t_s[k0:]))))
    state = vqf.state
    state["gyrQuat"] = np.asarray(recording.quat_ref[k0], float)  # accQuat starts at identity: q6D = q_ref[k0]
    vqf.state = state
    out = vqf.updateBatch(
        np.ascontiguousarray(recording.gyr_rad_s[k0:], dtype=np.float64),
        np.ascontiguousarray(recording.acc_m_s2[k0:], dtype=np.float64),
    )
    return np.asarray(out["quat6D"], float)


def magnetic_declination_deg(recording: Recording) -> float:
    """The recording's declination (magnetic north east of its world's north): where its reader or simulator says
    it, else 0 — a world frame whose north is magnetic (BROAD's ENU is)."""
    return float(recording.meta.get("magnetic_declination_deg", 0.0))


def vqf_9d(recording: Recording, k0: int = 0) -> np.ndarray:
    """VQF's 9D orientation (N − k0, 4): the magnetometer observes heading, with VQF's own gyro-bias estimation and
    magnetic disturbance rejection at their defaults — the runtime's ``vqf9d`` stage with bias estimation on,
    turned by the recording's declination into its world's north. Started as ``vqf_6d`` from the reference at
    ``k0``; VQF's heading correction then aligns heading with the magnetic field at once (its fast initial gain)."""
    from imuedge.core.attitude_filter import AttitudeConfig, fused_attitude

    cfg = AttitudeConfig(filter="vqf9d", vqf_bias_estimation=True, magnetic_declination_deg=magnetic_declination_deg(recording))
    return fused_attitude(cfg, recording.gyr_rad_s[k0:], recording.acc_m_s2[k0:], np.diff(recording.t_s[k0:]),
                          recording.quat_ref[k0], recording.mag_uT[k0:])
