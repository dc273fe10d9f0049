"""Anti-aliased resampling on known signals (BROAD's 285.7 Hz → 100 Hz)."""

import numpy as np
import pytest
from synthetic import rotating_recording

from imuedge.core.recording import Recording
from imuedge.train.datasets.resample import resample_factors, resample_recording

BROAD_RATE_HZ = 2000.0 / 7.0


def _tone_recording(freq_hz, amplitude=0.5, duration_s=30.0):
    t = np.arange(int(duration_s * BROAD_RATE_HZ)) / BROAD_RATE_HZ
    tone = amplitude * np.sin(2 * np.pi * freq_hz * t)
    gyr = np.column_stack([tone, np.zeros_like(t), np.zeros_like(t)])
    return Recording(name="tone", source="test", rate_hz=BROAD_RATE_HZ, t_s=t, gyr_rad_s=gyr,
                     acc_m_s2=np.tile([0, 0, 9.81], (t.size, 1)))


def _amplitude_at(signal, t, freq_hz):
    """Least-squares amplitude of a sinusoid of freq_hz in the middle of the signal (edges excluded)."""
    keep = slice(len(t) // 10, -len(t) // 10)
    basis = np.column_stack([np.sin(2 * np.pi * freq_hz * t[keep]), np.cos(2 * np.pi * freq_hz * t[keep])])
    coef, *_ = np.linalg.lstsq(basis, signal[keep], rcond=None)
    return float(np.hypot(*coef))


def test_broad_to_100_hz_uses_the_exact_ratio():
    assert resample_factors(BROAD_RATE_HZ, 100.0) == (7, 20)


def test_tone_below_the_new_nyquist_passes_unchanged():
    out = resample_recording(_tone_recording(10.0), 100.0)
    assert out.rate_hz == pytest.approx(100.0)
    assert _amplitude_at(out.gyr_rad_s[:, 0], out.t_s, 10.0) == pytest.approx(0.5, rel=0.01)


def test_tone_above_the_new_nyquist_is_removed_not_aliased():
    # 80 Hz sampled at 100 Hz would alias to 20 Hz; the anti-aliasing filter must remove it
    out = resample_recording(_tone_recording(80.0), 100.0)
    assert _amplitude_at(out.gyr_rad_s[:, 0], out.t_s, 20.0) < 0.5 * 0.01  # below −40 dB
    naive = _tone_recording(80.0).gyr_rad_s[::20, 0]  # decimation without a filter, for contrast
    assert np.std(naive) > 0.1


def test_reference_and_masks_follow_the_new_grid():
    rec = rotating_recording(rate_hz=BROAD_RATE_HZ, duration_s=10.0)
    rec.quat_ref[1000:1100] = np.nan
    rec.ref_valid[1000:1100] = False
    rec.eval_mask[1000:1100] = False
    out = resample_recording(rec, 100.0)
    t_gap = (rec.t_s[1000], rec.t_s[1099])
    inside = (out.t_s > t_gap[0]) & (out.t_s < t_gap[1])
    assert not out.ref_valid[inside].any() and not out.eval_mask[inside].any()
    # every 7th new sample (t = 0.07 s · k) falls on an original sample (every 20th): slerp returns it
    common = np.arange(0, out.n_samples, 7)
    common = common[out.ref_valid[common]]
    np.testing.assert_allclose(out.quat_ref[common], rec.quat_ref[common // 7 * 20], atol=1e-12)
    # in between, within one half-step of motion (< 0.2° at these rates) of the nearest original sample
    nearest = np.clip(np.round(out.t_s * BROAD_RATE_HZ).astype(int), 0, rec.n_samples - 1)
    v = out.ref_valid & rec.ref_valid[nearest]
    dots = np.abs(np.sum(out.quat_ref[v] * rec.quat_ref[nearest[v]], axis=1))
    assert np.rad2deg(2 * np.arccos(np.clip(dots, 0, 1))).max() < 0.2
