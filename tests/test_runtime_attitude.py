"""The runtime's per-sample float maths equals the vectorised numpy maths the evaluation uses."""

import numpy as np

from imuedge.core.attitude_step import integrate_attitude, rotate
from imuedge.core.rotations import integrate_rates, quat_rotate


def test_integrate_attitude_matches_integrate_rates_over_a_long_run():
    rng = np.random.default_rng(0)
    gyr = rng.normal(scale=2.0, size=(20_000, 3))
    gyr[::97] = 0.0  # exact zeros take the small-angle branch
    q_ref = integrate_rates(np.array([0.9, 0.1, -0.3, 0.2]) / np.linalg.norm([0.9, 0.1, -0.3, 0.2]), gyr, 0.002)
    q = list(q_ref[0])
    for k in range(len(gyr) - 1):
        integrate_attitude(q, *gyr[k], 0.002)
    np.testing.assert_allclose(q, q_ref[-1], atol=1e-9)


def test_rotate_matches_quat_rotate():
    rng = np.random.default_rng(1)
    for _ in range(100):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        v = rng.normal(size=3)
        np.testing.assert_allclose(rotate(list(q), *v), quat_rotate(q, v), atol=1e-12)
