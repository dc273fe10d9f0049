"""Classical baselines on recordings whose truth is known exactly, the CLI, and one real BROAD trial."""

import json
import subprocess
import sys

import numpy as np
import pytest
from synthetic import rotating_recording

from imuedge.core.attitude_filter import fused_attitude
from imuedge.core.constants import STANDARD_GRAVITY_M_S2
from imuedge.core.recording import Recording
from imuedge.core.recording_file import write_recording
from imuedge.core.rest_calibration import check_rest
from imuedge.core.rotations import (
    error_quat_world,
    heading_inclination_rad,
    level_from_accelerometer,
    quat_about_z,
    quat_conjugate,
    quat_multiply,
    quat_rotate,
    so3_exp,
)
from imuedge.train.evaluation.alignment import align_heading_at
from imuedge.train.evaluation.classical_baselines import MAHONY, attitude_estimates, evaluate_baselines
from imuedge.train.evaluation.metrics import orientation_errors_deg
from imuedge.train.evaluation.strapdown import strapdown_positions_m

BIAS_RAD_S = (0.004, -0.006, 0.008)  # 0.2–0.5 °/s, BROAD's range


def test_raw_integration_of_true_rates_reproduces_the_truth_from_the_first_valid_sample():
    rec = rotating_recording(duration_s=30.0)
    rec.quat_ref[:37] = np.nan
    rec.ref_valid[:37] = False
    estimates, _ = attitude_estimates(rec)
    raw = estimates["raw"]
    assert np.all(np.isnan(raw[:37]))
    np.testing.assert_allclose(raw[37], rec.quat_ref[37])
    assert orientation_errors_deg(raw, rec.quat_ref, rec.ref_valid)["aoe_deg"] < 1e-9


def test_rest_calibration_finds_the_bias_and_removes_the_drift():
    rec = rotating_recording(duration_s=60.0, gyro_bias_rad_s=BIAS_RAD_S)
    rest = check_rest(rec)
    assert rest.at_rest
    np.testing.assert_allclose(rest.gyro_bias_rad_s, BIAS_RAD_S, atol=1e-12)
    result = evaluate_baselines(rec)["attitude"]
    assert result["raw"]["aoe_deg"] > 5.0
    assert result["rest_calibrated"]["aoe_deg"] < 1e-6


def test_no_rest_calibration_without_rest():
    rec = rotating_recording(duration_s=10.0, rest_s=0.0)
    rec.gyr_rad_s[:200] += np.random.default_rng(0).normal(0, 0.2, (200, 3))  # hand-held start
    assert not check_rest(rec).at_rest
    result = evaluate_baselines(rec)
    assert "not at rest" in result["attitude"]["rest_calibrated"]["note"]
    assert "rest" in result["position"]["bias_ins"]["note"]


def test_heading_alignment_matches_heading_at_that_sample_only():
    rec = rotating_recording(duration_s=10.0)
    tilt = so3_exp([0.02, -0.01, 0.0])
    q_est = quat_multiply(quat_about_z(1.3), quat_multiply(rec.quat_ref, tilt))
    aligned = align_heading_at(q_est, rec.quat_ref, 250)
    _, heading, incl = heading_inclination_rad(error_quat_world(aligned, rec.quat_ref))
    assert heading[250] < 1e-12
    _, _, incl_before = heading_inclination_rad(error_quat_world(q_est, rec.quat_ref))
    np.testing.assert_allclose(incl, incl_before, atol=1e-12)  # only heading changed


def test_mahony_converges_from_a_tilted_start():
    rec = rotating_recording(duration_s=40.0, rest_s=40.0)  # at rest, level
    q0 = so3_exp(np.deg2rad([15.0, -10.0, 0.0]))
    q = fused_attitude(MAHONY, rec.gyr_rad_s, rec.acc_m_s2, rec.dt_s, q0)
    _, _, incl = heading_inclination_rad(error_quat_world(q, rec.quat_ref))
    assert np.rad2deg(incl[0]) > 15.0
    assert np.rad2deg(incl[-1]) < 0.1


def test_levelling_maps_measured_specific_force_to_world_up():
    acc = np.array([1.2, -3.4, 8.9])
    q = level_from_accelerometer(acc)
    np.testing.assert_allclose(quat_rotate(q, acc / np.linalg.norm(acc)), [0, 0, 1], atol=1e-12)


def test_6d_filters_keep_inclination_while_moving():
    rec = rotating_recording(duration_s=60.0, gyro_bias_rad_s=BIAS_RAD_S)
    result = evaluate_baselines(rec)["attitude"]
    for method in ("mahony", "vqf_6d"):
        assert result[method]["inclination_deg"] < 1.0, method
        assert result[method]["inclination_deg"] < result["raw"]["inclination_deg"], method


def test_strapdown_reproduces_a_known_accelerated_path():
    rate_hz, n = 100.0, 2001
    t = np.arange(n) / rate_hz
    accel_world = np.array([0.3, -0.2, 0.1])
    q = np.tile(so3_exp([0.1, 0.2, 0.3]), (n, 1))
    f_body = quat_rotate(quat_conjugate(q), accel_world + [0, 0, STANDARD_GRAVITY_M_S2])
    v0 = np.array([1.0, 0.0, 0.0])
    pos = v0 * t[:, None] + 0.5 * accel_world * t[:, None] ** 2
    rec = Recording(name="ins", source="test", rate_hz=rate_hz, t_s=t, gyr_rad_s=np.zeros((n, 3)), acc_m_s2=f_body,
                    quat_ref=q, pos_ref_m=pos, vel_ref_m_s=v0 + accel_world * t[:, None]).validate()
    np.testing.assert_allclose(strapdown_positions_m(rec, q, f_body, 0), pos, atol=1e-9)


def test_cli_prints_json_rows_and_a_mean_row(tmp_path):
    for i in range(2):
        write_recording(rotating_recording(name=f"rec{i}", seed=i, duration_s=20.0, gyro_bias_rad_s=BIAS_RAD_S),
                        tmp_path / f"rec{i}")
    out = subprocess.run([sys.executable, "-m", "imuedge.cli", "baselines", "--data", str(tmp_path), "--json"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert [r["recording"] for r in report["recordings"]] == ["rec0", "rec1"]
    mean = report["mean"]["attitude"]
    assert set(mean) == {"raw", "rest_calibrated", "mahony", "vqf_6d", "vqf_9d"}
    assert mean["vqf_9d"] == {"note": "not applicable on any recording"}  # no magnetometer: no number, never a 6D one
    assert report["recordings"][0]["attitude"]["vqf_9d"] == {"note": "n/a (no magnetometer)"}
    expected = np.mean([r["attitude"]["raw"]["aoe_deg"] for r in report["recordings"]])
    assert mean["raw"]["aoe_deg"] == pytest.approx(expected)
    assert mean["rest_calibrated"]["aoe_deg"] < mean["raw"]["aoe_deg"]


def test_cli_reports_a_bad_path_as_an_error_not_a_traceback(tmp_path):
    out = subprocess.run([sys.executable, "-m", "imuedge.cli", "baselines", "--data", str(tmp_path / "nope")],
                         capture_output=True, text=True)
    assert out.returncode == 2
    assert "no such file or folder" in out.stderr and "Traceback" not in out.stderr


def test_on_a_real_broad_trial_calibration_and_vqf_beat_raw(broad_dir):
    from imuedge.train.datasets.broad import read_broad_trial

    rec = read_broad_trial(broad_dir / "07_undisturbed_fast_rotation_B.hdf5")
    result = evaluate_baselines(rec)["attitude"]
    assert result["rest_calibrated"]["aoe_deg"] < result["raw"]["aoe_deg"]
    assert result["vqf_6d"]["inclination_deg"] < result["raw"]["inclination_deg"]
    assert result["vqf_6d"]["inclination_deg"] < 3.0


def test_vqf_9d_holds_heading_with_the_magnetometer_where_6d_drifts_with_the_bias():
    """A rotating body with a gyro bias: the magnetometer (Earth's field in ENU, rotated into the body) observes
    heading, so VQF 9D's heading error stays small while VQF 6D's grows; inclination is the same stage's."""
    from imuedge.core.rotations import quat_conjugate, quat_rotate
    from imuedge.train.evaluation.classical_baselines import evaluate_baselines

    rec = rotating_recording(duration_s=120.0, gyro_bias_rad_s=(0.0, 0.0, 0.01), seed=3)
    field_enu_uT = np.array([0.0, 20.0, -44.0])  # north and down, about Berlin's
    rec.mag_uT = quat_rotate(quat_conjugate(rec.quat_ref), field_enu_uT)
    result = evaluate_baselines(rec)["attitude"]
    print({m: round(result[m]["heading_deg"], 3) for m in ("vqf_6d", "vqf_9d")})
    assert result["vqf_9d"]["heading_deg"] < 0.5
    assert result["vqf_9d"]["heading_deg"] < 0.5 * result["vqf_6d"]["heading_deg"]


def test_on_a_real_broad_trial_vqf_9d_beats_vqf_6d_in_heading(broad_dir):
    from imuedge.train.datasets.broad import read_broad_trial
    from imuedge.train.evaluation.classical_baselines import evaluate_baselines

    rec = read_broad_trial(broad_dir / "07_undisturbed_fast_rotation_B.hdf5")
    result = evaluate_baselines(rec)["attitude"]
    assert result["vqf_9d"]["heading_deg"] < result["vqf_6d"]["heading_deg"]
    assert result["vqf_9d"]["inclination_deg"] == pytest.approx(result["vqf_6d"]["inclination_deg"], abs=0.5)
