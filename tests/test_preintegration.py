"""Preintegrated increments of the true IMU equal those of the true trajectory, and composing them
by the navigation equations gives the trajectory back (what DPI-LSTM's outputs rely on)."""

import numpy as np

from imuedge.core.dvl_dead_reckoning import dvl_dead_reckoning_m, hold_last_valid
from imuedge.core.recording_file import read_recording
from imuedge.train.evaluation.preintegration import compose_increments, imu_increments, truth_increments


def _windows(recording, w=40):
    ends = np.arange(w, recording.n_samples, w)
    return ends - w, ends


def test_true_imu_increments_equal_truth_increments(tiny_uav_dir):
    r = read_recording(sorted(tiny_uav_dir.glob("*.imurec.npz"))[0])
    starts, ends = _windows(r)
    truth = truth_increments(r.t_s, r.quat_ref, r.pos_ref_m, r.vel_ref_m_s, starts, ends)
    imu = imu_increments(r.t_s, r.extras["true_gyr_rad_s"], r.extras["true_acc_m_s2"], starts, ends)
    assert np.max(np.abs(truth.dv_m_s - imu.dv_m_s)) < 1e-9
    assert np.max(np.abs(truth.dp_m - imu.dp_m)) < 1e-9
    assert np.max(np.abs(np.abs(np.sum(truth.dq * imu.dq, axis=1)) - 1.0)) < 1e-12


def test_composing_truth_increments_reproduces_the_trajectory(tiny_uav_dir):
    r = read_recording(sorted(tiny_uav_dir.glob("*.imurec.npz"))[0])
    starts, ends = _windows(r)
    truth = truth_increments(r.t_s, r.quat_ref, r.pos_ref_m, r.vel_ref_m_s, starts, ends)
    q, v, p = compose_increments(r.quat_ref[0], r.vel_ref_m_s[0], r.pos_ref_m[0], truth)
    assert np.max(np.abs(p - r.pos_ref_m[ends])) < 1e-6
    assert np.max(np.abs(v - r.vel_ref_m_s[ends])) < 1e-8


def test_dvl_dead_reckoning_with_true_attitude_and_velocity_follows_the_truth(tiny_auv_dir):
    r = read_recording(sorted(tiny_auv_dir.glob("*.imurec.npz"))[0])
    from imuedge.core.rotations import quat_conjugate, quat_rotate

    v_body = quat_rotate(quat_conjugate(r.quat_ref), r.vel_ref_m_s)
    p = dvl_dead_reckoning_m(r.t_s, r.quat_ref, v_body, np.ones(r.n_samples, bool), r.pos_ref_m[0])
    # ZOH rectangle rule against the true (smooth) path: centimetres over 1.5 min at 100 Hz
    assert np.max(np.linalg.norm(p - r.pos_ref_m, axis=1)) < 0.05


def test_hold_last_valid_fills_gaps_and_zeros_before_the_first_sample():
    values = np.arange(15, dtype=float).reshape(5, 3)
    held = hold_last_valid(values, np.array([False, True, False, False, True]))
    np.testing.assert_array_equal(held, [[0, 0, 0], [3, 4, 5], [3, 4, 5], [3, 4, 5], [12, 13, 14]])
