"""Metrics against hand-computed cases and against the evo toolbox."""

import numpy as np
import pytest

from imuedge.core.rotations import integrate_rates, quat_about_z, quat_multiply, so3_exp
from imuedge.train.evaluation.metrics import (
    ape_translation_m,
    attitude_metrics_deg,
    error_cdf,
    orientation_errors_deg,
    position_metrics_m,
    rpe,
)


def test_aoe_of_a_constant_offset_is_that_angle():
    q_ref = integrate_rates([1, 0, 0, 0], np.random.default_rng(0).normal(0, 1, (400, 3)), 0.01)
    offset = so3_exp(np.deg2rad(3.0) * np.array([0.0, 0.6, 0.8]))
    q_est = quat_multiply(q_ref, offset)  # 3° error in the body frame at every sample
    m = orientation_errors_deg(q_est, q_ref)
    assert m["aoe_deg"] == pytest.approx(3.0, abs=1e-9)
    assert m["total_deg"] == pytest.approx(3.0, abs=1e-9)


def test_aoe_is_the_rms_not_the_mean():
    q_ref = np.tile([1.0, 0, 0, 0], (2, 1))
    q_est = np.stack([so3_exp([np.deg2rad(3.0), 0, 0]), so3_exp([0, np.deg2rad(4.0), 0])])
    m = orientation_errors_deg(q_est, q_ref)
    assert m["aoe_deg"] == pytest.approx(np.sqrt((9 + 16) / 2), abs=1e-9)
    assert m["roll_deg"] == pytest.approx(np.sqrt(9 / 2), abs=1e-9)
    assert m["pitch_deg"] == pytest.approx(np.sqrt(16 / 2), abs=1e-9)
    assert m["yaw_deg"] == pytest.approx(0.0, abs=1e-9)


def test_heading_error_shows_in_yaw_and_heading_only():
    q_ref = np.tile(so3_exp([0.2, -0.1, 0.0]), (5, 1))
    q_est = quat_multiply(quat_about_z(np.deg2rad(10.0)), q_ref)  # world-frame heading error
    m = orientation_errors_deg(q_est, q_ref)
    assert m["heading_deg"] == pytest.approx(10.0, abs=1e-9)
    assert m["inclination_deg"] == pytest.approx(0.0, abs=1e-6)
    assert m["total_deg"] == pytest.approx(10.0, abs=1e-9)


def test_yaw_error_wraps_across_pi():
    q_ref = quat_about_z(np.array([np.deg2rad(179.0)]))
    q_est = quat_about_z(np.array([np.deg2rad(-179.0)]))
    assert orientation_errors_deg(q_est, q_ref)["yaw_deg"] == pytest.approx(2.0, abs=1e-9)


def test_mask_and_nan_samples_are_left_out():
    q_ref = np.tile([1.0, 0, 0, 0], (4, 1))
    q_est = np.stack([so3_exp([0.1, 0, 0]), [1, 0, 0, 0], [np.nan] * 4, so3_exp([0.5, 0, 0])])
    m = orientation_errors_deg(q_est, q_ref, mask=np.array([True, True, True, False]))
    assert m["n_samples"] == 2
    assert m["aoe_deg"] == pytest.approx(np.rad2deg(0.1) / np.sqrt(2), abs=1e-9)


def _trajectories(n=600, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.1
    q_ref = integrate_rates([1, 0, 0, 0], rng.normal(0, 0.3, (n, 3)), 0.1)
    p_ref = np.cumsum(rng.normal(0, 0.2, (n, 3)), axis=0)
    q_est = quat_multiply(q_ref, so3_exp(np.cumsum(rng.normal(0, 0.003, (n, 3)), axis=0)))
    p_est = p_ref + np.cumsum(rng.normal(0, 0.05, (n, 3)), axis=0)
    return t, p_est, q_est, p_ref, q_ref


def _evo(t, p, q):
    from evo.core.trajectory import PoseTrajectory3D

    return PoseTrajectory3D(positions_xyz=p, orientations_quat_wxyz=q, timestamps=t)


def test_ape_matches_evo():
    from evo.core import metrics

    t, p_est, q_est, p_ref, q_ref = _trajectories()
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((_evo(t, p_ref, q_ref), _evo(t, p_est, q_est)))
    expected = ape.get_all_statistics()
    got = ape_translation_m(p_est, p_ref)
    for key in ("rmse", "mean", "median", "std", "min", "max", "sse"):
        assert got[key] == pytest.approx(expected[key], rel=1e-9), key


@pytest.mark.parametrize("delta_s", [2.0, 20.0])
def test_rpe_matches_evo_in_translation_and_rotation(delta_s):
    from evo.core import metrics

    t, p_est, q_est, p_ref, q_ref = _trajectories()
    got = rpe(t, p_est, q_est, p_ref, q_ref, delta_s=delta_s)
    delta_frames = int(round(delta_s / 0.1))
    assert got["delta_samples"] == delta_frames
    for relation, key in ((metrics.PoseRelation.translation_part, "translation_m"),
                          (metrics.PoseRelation.rotation_angle_deg, "rotation_deg")):
        evo_rpe = metrics.RPE(relation, delta=delta_frames, delta_unit=metrics.Unit.frames, all_pairs=False)
        evo_rpe.process_data((_evo(t, p_ref, q_ref), _evo(t, p_est, q_est)))
        expected = evo_rpe.get_all_statistics()
        for stat in ("rmse", "mean", "max"):
            assert got[key][stat] == pytest.approx(expected[stat], rel=1e-7), (key, stat)


def test_regression_metrics_on_a_known_case():
    ref = np.array([[0.0, 0, 0], [1, 1, 1], [2, 2, 2], [3, 3, 3]])
    est = ref + np.array([[1.0, -1, 1], [-1, 1, -1], [1, -1, 1], [-1, 1, -1]])
    m = position_metrics_m(est, ref)
    assert m["mse"] == pytest.approx(1.0) and m["rmse"] == pytest.approx(1.0) and m["mae"] == pytest.approx(1.0)
    assert m["r2"] == pytest.approx(1.0 - 4.0 / 5.0)  # SS_res = 4, SS_tot = 5 per axis
    assert position_metrics_m(ref, ref)["r2"] == pytest.approx(1.0)


def test_attitude_metrics_wrap_yaw():
    q_ref = quat_about_z(np.deg2rad(np.array([179.0, -170.0, 0.0, 90.0])))
    q_est = quat_about_z(np.deg2rad(np.array([-179.0, -172.0, 2.0, 88.0])))
    m = attitude_metrics_deg(q_est, q_ref)
    assert m["mae"] == pytest.approx(2.0 / 3.0, abs=1e-9)  # 2° on yaw, 0 on roll and pitch


def test_error_cdf_is_monotone_and_ends_at_one():
    x, y = error_cdf(np.array([3.0, np.nan, 1.0, 2.0]))
    np.testing.assert_array_equal(x, [1.0, 2.0, 3.0])
    np.testing.assert_allclose(y, [1 / 3, 2 / 3, 1.0])
