"""Resample a recording to another rate, with anti-aliasing (BROAD's 285.7 Hz → 100 Hz is the AUV case).

The IMU channels go through scipy's polyphase resampler (a Kaiser-windowed FIR low-pass at the
new Nyquist rate, linear phase, so no delay); the rational factor up/down is the closest
fraction to new/old rate with a small denominator, and the resulting exact rate is reported.
Reference orientation is slerped (it is truth, not a noisy signal to filter); a new sample is
valid only if both original neighbours were; the evaluation mask is taken from the nearest sample.
"""

from __future__ import annotations

from dataclasses import replace
from fractions import Fraction

import numpy as np

from imuedge.core.errors import DataError
from imuedge.core.recording import Recording
from imuedge.core.rotations import quat_sign_continuity, quat_slerp

_MAX_DENOMINATOR = 1000


def resample_factors(rate_in_hz: float, rate_out_hz: float) -> tuple[int, int]:
    """(up, down) with up/down ≈ rate_out/rate_in."""
    if rate_in_hz <= 0 or rate_out_hz <= 0:
        raise DataError(f"resample: rates must be positive, got {rate_in_hz} Hz → {rate_out_hz} Hz")
    ratio = Fraction(rate_out_hz / rate_in_hz).limit_denominator(_MAX_DENOMINATOR)
    return ratio.numerator, ratio.denominator


def resample_signal(x: np.ndarray, up: int, down: int) -> np.ndarray:
    """Anti-aliased polyphase resampling along axis 0."""
    from scipy.signal import resample_poly

    return resample_poly(np.asarray(x, float), up, down, axis=0, padtype="line")


def resample_recording(recording: Recording, rate_out_hz: float) -> Recording:
    """A new recording at (about) ``rate_out_hz``; ``meta['resampled_from_hz']`` records the origin."""
    up, down = resample_factors(recording.rate_hz, rate_out_hz)
    rate_hz = recording.rate_hz * up / down
    gyr = resample_signal(recording.gyr_rad_s, up, down)
    n_out = gyr.shape[0]
    t_out = recording.t_s[0] + np.arange(n_out) / rate_hz
    t_in = recording.t_s
    # position of each new sample between original samples k and k+1
    k = np.clip(np.searchsorted(t_in, t_out, side="right") - 1, 0, len(t_in) - 2)
    tau = np.clip((t_out - t_in[k]) / (t_in[k + 1] - t_in[k]), 0.0, 1.0)
    nearest = np.where(tau < 0.5, k, k + 1)
    ref_valid = recording.ref_valid[k] & recording.ref_valid[k + 1]
    quat = None
    if recording.quat_ref is not None:
        q_in = recording.quat_ref.copy()
        q_in[~recording.ref_valid] = [1.0, 0.0, 0.0, 0.0]  # placeholder, masked out below
        q_in = quat_sign_continuity(q_in)
        quat = quat_slerp(q_in[k], q_in[k + 1], tau)
        quat[~ref_valid] = np.nan

    def lerp(values):
        return None if values is None else values[k] + tau[:, None] * (values[k + 1] - values[k])

    return replace(
        recording,
        name=recording.name,
        rate_hz=rate_hz,
        t_s=t_out,
        gyr_rad_s=gyr,
        acc_m_s2=resample_signal(recording.acc_m_s2, up, down),
        mag_uT=None if recording.mag_uT is None else resample_signal(recording.mag_uT, up, down),
        quat_ref=quat,
        pos_ref_m=lerp(recording.pos_ref_m),
        vel_ref_m_s=lerp(recording.vel_ref_m_s),
        ref_valid=ref_valid,
        eval_mask=recording.eval_mask[nearest] & ref_valid,
        meta={**recording.meta, "resampled_from_hz": recording.rate_hz, "resample_up_down": [up, down]},
        extras={},
    ).validate()
