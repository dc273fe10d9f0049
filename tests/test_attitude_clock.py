"""One clock for every row: the open-loop, fused and baseline rows of ``imuedge eval`` and ``imuedge cv`` give the
attitude at sample k from the same samples (those before k), so no row gains or loses a sample against another —
a one-sample lag is worth 0.3° on BROAD's fast trials, more than some of the differences the gate judges."""

import numpy as np
import pytest

pytest.importorskip("vqf")

from synthetic import rotating_recording  # noqa: E402

from imuedge.core.attitude_filter import AttitudeConfig, fused_attitude  # noqa: E402
from imuedge.core.rotations import quat_angle_rad, quat_conjugate, quat_multiply  # noqa: E402


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.rad2deg(quat_angle_rad(quat_multiply(quat_conjugate(a), b)))


def test_every_row_is_in_step_with_the_truth_and_a_row_a_sample_off_is_not():
    from imuedge.train.evaluate_trained_models import classical_attitudes

    recording = rotating_recording(rate_hz=100.0, duration_s=20.0, rest_s=3.0, seed=2)
    moving = np.linalg.norm(recording.gyr_rad_s, axis=1) > 0.35  # ≥ 0.2° a sample
    attitudes, _ = classical_attitudes(recording, 2.0)
    rows = {k: q for k, q in attitudes.items() if q is not None}
    assert {"raw", "rest_calibrated", "mahony", "vqf_6d", "raw+vqf", "rest_calibrated+vqf"} <= set(rows)
    ref = recording.quat_ref
    for row, q in rows.items():
        same = np.nanmedian(_angle_deg(ref, q)[moving])
        late = np.nanmedian(_angle_deg(ref[1:], q[:-1])[moving[1:]])  # the row one sample behind the truth
        early = np.nanmedian(_angle_deg(ref[:-1], q[1:])[moving[:-1]])
        assert same < 0.5 * min(late, early), (row, same, late, early)
        lagged = np.concatenate([q[:1], q[:-1]])  # what a row a sample late would score
        assert np.nanmedian(_angle_deg(ref, lagged)[moving]) > 2 * same, row


def test_the_fused_stage_is_vqf_s_own_batch_update_on_the_same_clock():
    """VQF's batch update gives its attitude after sample k at index k; the stage gives it at k + 1 (the attitude at
    a sample from the samples before it): the same numbers, the offset said once, here."""
    from vqf import VQF

    recording = rotating_recording(rate_hz=100.0, duration_s=10.0, rest_s=2.0, seed=4)
    dt = 1.0 / recording.rate_hz
    stage = fused_attitude(AttitudeConfig(filter="vqf", vqf_bias_estimation=True), recording.gyr_rad_s,
                           recording.acc_m_s2, dt, np.array([1.0, 0.0, 0.0, 0.0]))
    batch = VQF(dt).updateBatch(np.ascontiguousarray(recording.gyr_rad_s), np.ascontiguousarray(recording.acc_m_s2))
    np.testing.assert_allclose(stage[1:], batch["quat6D"][:-1], atol=1e-9)
    assert np.max(_angle_deg(stage[1:], batch["quat6D"][1:])) > 0.2  # a one-sample lag would not pass the line above
