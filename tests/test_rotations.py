"""Properties of the numpy rotation maths, and agreement of the torch mirror with it."""

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from imuedge.core import rotations as R
from imuedge.train import rotations_torch as T

finite = st.floats(-1.0, 1.0, allow_nan=False, width=64)
vec4 = arrays(np.float64, 4, elements=finite).filter(lambda v: np.linalg.norm(v) > 1e-3)
rotvec = arrays(np.float64, 3, elements=st.floats(-3.0, 3.0, allow_nan=False, width=64)).filter(
    lambda v: np.linalg.norm(v) < np.pi - 1e-6)
quat = vec4.map(R.quat_normalize)


def rotation_matrix(q):
    return np.stack([R.quat_rotate(q, e) for e in np.eye(3)], axis=-1)


@given(quat, quat, quat)
def test_product_is_associative_and_matches_matrices(p, q, r):
    np.testing.assert_allclose(R.quat_multiply(R.quat_multiply(p, q), r), R.quat_multiply(p, R.quat_multiply(q, r)), atol=1e-12)
    np.testing.assert_allclose(rotation_matrix(R.quat_multiply(p, q)), rotation_matrix(p) @ rotation_matrix(q), atol=1e-12)


@given(quat)
def test_matrix_to_quat_inverts_the_rotation_matrix(q):
    back = R.matrix_to_quat(rotation_matrix(q)[None])[0]
    assert min(np.abs(back - q).max(), np.abs(back + q).max()) < 1e-9


@given(quat)
def test_inverse_gives_identity(q):
    np.testing.assert_allclose(R.quat_multiply(q, R.quat_inverse(q)), [1, 0, 0, 0], atol=1e-12)


@given(vec4)
def test_normalize_gives_unit_norm(v):
    assert abs(np.linalg.norm(R.quat_normalize(v)) - 1.0) < 1e-12


@given(rotvec)
def test_log_inverts_exp(r):
    np.testing.assert_allclose(R.so3_log(R.so3_exp(r)), r, atol=1e-9)


@given(quat)
def test_exp_inverts_log_up_to_sign(q):
    back = R.so3_exp(R.so3_log(q))
    assert min(np.abs(back - q).max(), np.abs(back + q).max()) < 1e-9


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-8, 1e-6, 1e-4])
def test_exp_log_accurate_near_zero(angle):
    axis = np.array([0.6, -0.8, 0.0])
    r = angle * axis
    q = R.so3_exp(r)
    np.testing.assert_allclose(q, [np.cos(angle / 2), *(np.sin(angle / 2) * axis)], atol=1e-15)
    np.testing.assert_allclose(R.so3_log(q), r, atol=1e-15, rtol=1e-10)


@pytest.mark.parametrize("delta", [1e-9, 1e-6, 1e-3])
def test_log_accurate_near_pi(delta):
    axis = np.array([0.0, 0.6, 0.8])
    angle = np.pi - delta
    r = R.so3_log(R.so3_exp(angle * axis))
    np.testing.assert_allclose(np.linalg.norm(r), angle, rtol=1e-12)
    np.testing.assert_allclose(r / np.linalg.norm(r), axis, atol=1e-9)


def test_sign_continuity_removes_flips_and_keeps_rotations():
    rng = np.random.default_rng(1)
    q = R.integrate_rates([1, 0, 0, 0], rng.normal(0, 2, (500, 3)), 0.01)
    flipped = q * rng.choice([-1.0, 1.0], (500, 1))
    fixed = R.quat_sign_continuity(flipped)
    assert np.all(np.sum(fixed[1:] * fixed[:-1], axis=1) >= 0)
    assert np.all(np.abs(np.abs(np.sum(fixed * q, axis=1)) - 1) < 1e-12)


def test_integration_of_constant_rate_matches_closed_form():
    rate = np.array([0.3, -0.2, 0.5])
    n, dt = 1001, 0.01
    q = R.integrate_rates([1, 0, 0, 0], np.tile(rate, (n, 1)), dt)
    expected = R.so3_exp(rate * dt * (n - 1))
    np.testing.assert_allclose(q[-1], expected, atol=1e-12)


def test_integration_scan_equals_sequential_product():
    rng = np.random.default_rng(2)
    gyr = rng.normal(0, 3, (777, 3))
    dt = rng.uniform(0.001, 0.01, 776)
    q = np.array([1.0, 0, 0, 0])
    for k in range(776):
        q = R.quat_multiply(q, R.so3_exp(gyr[k] * dt[k]))
    np.testing.assert_allclose(R.integrate_rates([1, 0, 0, 0], gyr, dt)[-1], q, atol=1e-11)


@given(arrays(np.float64, 3, elements=st.floats(-3.1, 3.1, allow_nan=False, width=64)))
def test_euler_round_trip(rpy):
    rpy[1] = np.clip(rpy[1], -1.5, 1.5)  # away from gimbal lock
    np.testing.assert_allclose(R.quat_to_euler_rpy(R.euler_rpy_to_quat(rpy)), rpy, atol=1e-9)


def test_euler_of_known_rotations():
    np.testing.assert_allclose(R.quat_to_euler_rpy(R.quat_about_z(0.7)), [0, 0, 0.7], atol=1e-15)
    np.testing.assert_allclose(R.quat_to_euler_rpy(R.so3_exp([0.4, 0, 0])), [0.4, 0, 0], atol=1e-15)
    np.testing.assert_allclose(R.quat_to_euler_rpy(R.so3_exp([0, -0.3, 0])), [0, -0.3, 0], atol=1e-15)


def test_heading_inclination_split_of_pure_cases():
    total, heading, incl = R.heading_inclination_rad(R.quat_about_z(0.2))
    assert np.isclose(total, 0.2) and np.isclose(heading, 0.2) and np.isclose(incl, 0.0, atol=1e-12)
    total, heading, incl = R.heading_inclination_rad(R.so3_exp([0.0, 0.3, 0.0]))
    assert np.isclose(total, 0.3) and np.isclose(heading, 0.0) and np.isclose(incl, 0.3)


@given(quat, quat)
def test_heading_and_inclination_bound_the_total(q_est, q_ref):
    total, heading, incl = R.heading_inclination_rad(R.error_quat_world(q_est, q_ref))
    assert heading <= total + 1e-9 and incl <= total + 1e-9
    assert total <= heading + incl + 1e-9


# ---- torch mirror agrees with numpy -------------------------------------------------------

def _t(x):
    return torch.as_tensor(np.asarray(x), dtype=torch.float64)


@settings(max_examples=50)
@given(quat, quat, rotvec, arrays(np.float64, 3, elements=finite))
def test_torch_mirror_agrees_with_numpy(p, q, r, v):
    pairs = [
        (R.quat_multiply(p, q), T.quat_multiply(_t(p), _t(q))),
        (R.quat_inverse(q), T.quat_inverse(_t(q))),
        (R.quat_normalize(2.5 * q), T.quat_normalize(_t(2.5 * q))),
        (R.quat_rotate(q, v), T.quat_rotate(_t(q), _t(v))),
        (R.so3_exp(r), T.so3_exp(_t(r))),
        (R.so3_log(q), T.so3_log(_t(q))),
        (R.quat_angle_rad(q), T.quat_angle_rad(_t(q))),
        (R.quat_to_euler_rpy(q), T.quat_to_euler_rpy(_t(q))),
        (R.euler_rpy_to_quat(r), T.euler_rpy_to_quat(_t(r))),
        (R.error_quat_world(p, q), T.error_quat_world(_t(p), _t(q))),
    ]
    pairs += list(zip(R.heading_inclination_rad(R.error_quat_world(p, q)),
                      T.heading_inclination_rad(T.error_quat_world(_t(p), _t(q)))))
    for expected, got in pairs:
        np.testing.assert_allclose(got.numpy(), expected, atol=1e-10)


def test_torch_integration_and_sign_continuity_agree_with_numpy():
    rng = np.random.default_rng(3)
    gyr = rng.normal(0, 2, (300, 3))
    dt = rng.uniform(0.002, 0.01, 299)
    q0 = R.quat_normalize(rng.normal(size=4))
    expected = R.integrate_rates(q0, gyr, dt)
    np.testing.assert_allclose(T.integrate_rates(_t(q0), _t(gyr), _t(dt)).numpy(), expected, atol=1e-12)
    flipped = expected * rng.choice([-1.0, 1.0], (300, 1))
    np.testing.assert_allclose(T.quat_sign_continuity(_t(flipped)).numpy(), R.quat_sign_continuity(flipped), atol=0)


def test_torch_exp_log_have_finite_gradients_at_zero():
    r = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    T.so3_log(T.so3_exp(r)).sum().backward()
    assert torch.all(torch.isfinite(r.grad))
    np.testing.assert_allclose(r.grad.numpy(), np.ones(3), atol=1e-12)
