"""The classical baseline of ``imuedge eval``: a linear calibration fitted on integrated increments recovers a
gyro scale and misalignment error it was not told about."""

import numpy as np
import pytest

pytest.importorskip("torch")


def test_the_fit_recovers_a_five_percent_scale_and_one_degree_misalignment(miscalibrated_gyro_dir):
    from imuedge.train.datasets.load import iter_recordings
    from imuedge.train.gyro.classical_calibration import fit_linear_calibration

    recordings = list(iter_recordings(miscalibrated_gyro_dir))[:2]
    calibration = fit_linear_calibration(recordings, rest_calibration=True, rest_window_s=2.0, scales_frames=[16, 32],
                                         huber_delta_rad=0.005, steps=300, crop_frames=1024, batch=4, lr=3e-3)
    error = 1.05 * np.eye(3) + np.deg2rad(1.0) * np.array([[0, 1, 0], [-1, 0, 1], [0, -1, 0]])  # as the fixture applies
    np.testing.assert_allclose(calibration.c @ error, np.eye(3), atol=5e-3)  # C undoes it: 0.5 % of what it started at
    assert np.all(calibration.g_rad_s_per_m_s2 == 0)  # g-sensitivity off by default
