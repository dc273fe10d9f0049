"""VQF 6D and 9D baselines (Laidig & Seel, Information Fusion 91, 2023), default parameters, through the
runtime's attitude stage (``core.attitude_filter``: the ``vqf`` package offline)."""

from __future__ import annotations

import numpy as np

from imuedge.core.attitude_filter import AttitudeConfig, fused_attitude
from imuedge.core.recording import Recording


def vqf_6d(recording: Recording, k0: int = 0) -> np.ndarray:
    """VQF's 6D orientation (N − k0, 4), w,x,y,z body → world (z up), from the reference orientation at ``k0``: the
    runtime's ``vqf`` stage with VQF's own bias estimation on (its defaults), sample by sample as the vehicle runs it
    (the attitude at k from the samples before k, as every other row here).

    The sample time is the mean step of the recording's own clock, not its nominal rate: TUM-VI's 200 Hz IMU
    runs at 199.37 Hz, and 1/200 s made every rotation 0.32 % too large (heading 4–12° off in 2 minutes)."""
    return fused_attitude(AttitudeConfig(filter="vqf", vqf_bias_estimation=True), recording.gyr_rad_s[k0:],
                          recording.acc_m_s2[k0:], np.diff(recording.t_s[k0:]), recording.quat_ref[k0])


def magnetic_declination_deg(recording: Recording) -> float:
    """The recording's declination (magnetic north east of its world's north): where its reader or simulator says
    it, else 0 — a world frame whose north is magnetic (BROAD's ENU is)."""
    return float(recording.meta.get("magnetic_declination_deg", 0.0))


def magnetometer_rate_hz(recording: Recording) -> float | None:
    """The rate of the recording's magnetometer readings (rows with a reading), None where it has one per sample."""
    if recording.mag_uT is None:
        return None
    rows = np.flatnonzero(np.isfinite(recording.mag_uT).all(axis=1))
    if len(rows) < 2 or len(rows) == recording.n_samples:
        return None
    return float(1.0 / np.mean(np.diff(recording.t_s[rows])))


def nine_d_config(recording: Recording, bias_estimation: bool) -> AttitudeConfig:
    """The ``vqf9d`` stage as a vehicle at this recording's site would be configured: the declination and the
    site's field where the recording says them (a simulated one does; a dataset says at most its declination),
    the magnetometer's own rate."""
    site = (recording.meta.get("magnetometer") or {}).get("site") or {}
    return AttitudeConfig(filter="vqf9d", vqf_bias_estimation=bias_estimation,
                          magnetic_declination_deg=magnetic_declination_deg(recording),
                          mag_rate_hz=magnetometer_rate_hz(recording),
                          mag_reference_uT=site.get("intensity_uT"), mag_reference_inclination_deg=site.get("inclination_deg"))


def vqf_9d(recording: Recording, k0: int = 0) -> np.ndarray:
    """VQF's 9D orientation (N − k0, 4): the magnetometer observes heading, with VQF's own gyro-bias estimation and
    magnetic disturbance rejection at their defaults — the runtime's ``vqf9d`` stage with bias estimation on, as
    ``nine_d_config`` sets it up for the recording. Started as ``vqf_6d`` from the reference at ``k0``; VQF's heading
    correction then aligns heading with the magnetic field at once (its fast initial gain)."""
    return fused_attitude(nine_d_config(recording, True), recording.gyr_rad_s[k0:], recording.acc_m_s2[k0:],
                          np.diff(recording.t_s[k0:]), recording.quat_ref[k0], recording.mag_uT[k0:])
