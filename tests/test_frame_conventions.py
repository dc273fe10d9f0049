"""NED/FRD → ENU/FLU in one place: the converted attitude rotates converted body vectors into converted world vectors."""

import numpy as np

from imuedge.core.frame_conventions import frd_to_flu, ned_to_enu, quat_frd_ned_to_flu_enu
from imuedge.core.rotations import quat_normalize, quat_rotate


def test_attitude_vectors_and_positions_convert_consistently():
    rng = np.random.default_rng(3)
    q_frd_to_ned = quat_normalize(rng.normal(size=(200, 4)))
    v_frd = rng.normal(size=(200, 3))
    q_flu_to_enu = quat_frd_ned_to_flu_enu(q_frd_to_ned)
    np.testing.assert_allclose(quat_rotate(q_flu_to_enu, frd_to_flu(v_frd)), ned_to_enu(quat_rotate(q_frd_to_ned, v_frd)), atol=1e-12)


def test_level_flight_north_is_enu_north_and_down_is_minus_up():
    identity = np.array([[1.0, 0, 0, 0]])  # FRD body aligned with NED: nose north, level
    q = quat_frd_ned_to_flu_enu(identity)
    np.testing.assert_allclose(quat_rotate(q, np.array([[1.0, 0, 0]])), [[0, 1, 0]], atol=1e-12)  # nose → north (ENU y)
    np.testing.assert_allclose(quat_rotate(q, np.array([[0, 0, 1.0]])), [[0, 0, 1]], atol=1e-12)  # body up → world up
    np.testing.assert_allclose(ned_to_enu(np.array([[10.0, 20.0, -5.0]])), [[20.0, 10.0, 5.0]])
