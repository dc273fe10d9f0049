"""The simulator: consistent truth, the error model against its Allan deviation, DVL, determinism, CLI."""

import hashlib
import json
import subprocess
import sys

import numpy as np
import pytest

from imuedge.core.constants import GRAVITY_WORLD_M_S2
from imuedge.core.recording_file import read_recording
from imuedge.core.rotations import integrate_rates, quat_angle_rad, quat_conjugate, quat_multiply, quat_rotate
from imuedge.firmware_sim.allan import allan_deviation, expected_allan_deviation
from imuedge.firmware_sim.allan_check import static_allan_check
from imuedge.firmware_sim.auv_trajectory import KNOT_M_S, auv_trajectory
from imuedge.firmware_sim.dvl import simulate_dvl
from imuedge.firmware_sim.imu_error_model import SensorUnit, draw_unit, measure
from imuedge.firmware_sim.imu_presets import mpu9250_500hz
from imuedge.firmware_sim.quadrotor_trajectory import quadrotor_trajectory

TEN_MINUTES_S = 600.0


@pytest.fixture(scope="module")
def auv():
    return auv_trajectory(np.random.default_rng(7), TEN_MINUTES_S, 100.0)


@pytest.fixture(scope="module")
def uav():
    return quadrotor_trajectory(np.random.default_rng(7), TEN_MINUTES_S, 500.0)


@pytest.mark.parametrize("name", ["auv", "uav"])
def test_integrating_true_rates_reproduces_true_orientation(name, request):
    traj = request.getfixturevalue(name)
    q = integrate_rates(traj.quat[0], traj.gyr_rad_s, 1.0 / traj.rate_hz)
    error_rad = quat_angle_rad(quat_multiply(quat_conjugate(traj.quat), q))
    assert error_rad.max() < 1e-6


@pytest.mark.parametrize("name", ["auv", "uav"])
def test_integrating_specific_force_plus_gravity_reproduces_velocity_and_position(name, request):
    traj = request.getfixturevalue(name)
    dt = 1.0 / traj.rate_hz
    accel_world = quat_rotate(traj.quat, traj.acc_m_s2) + GRAVITY_WORLD_M_S2
    vel = traj.vel_m_s[0] + np.vstack([np.zeros(3), np.cumsum(accel_world[:-1] * dt, axis=0)])
    pos = traj.pos_m[0] + np.vstack([np.zeros(3), np.cumsum(vel[:-1] * dt + 0.5 * accel_world[:-1] * dt**2, axis=0)])
    assert np.abs(vel - traj.vel_m_s).max() < 1e-6
    assert np.abs(pos - traj.pos_m).max() < 1e-4


def test_auv_cruises_at_about_six_knots_with_small_wave_motion(auv):
    moving = auv.t_s > 60.0
    speed_kn = np.linalg.norm(auv.vel_m_s[moving, :2], axis=1) / KNOT_M_S
    assert 4.5 < np.median(speed_kn) < 7.5
    assert np.all(auv.gyr_rad_s[auv.t_s < 19.0] == 0.0)  # still at the dock for rest calibration
    tilt_deg = np.rad2deg(np.arccos(np.clip(quat_rotate(auv.quat, [0, 0, 1.0])[:, 2], -1, 1)))
    assert 1.0 < tilt_deg.max() < 15.0


def test_quadrotor_is_aggressive(uav):
    rate_deg_s = np.rad2deg(np.linalg.norm(uav.gyr_rad_s, axis=1))
    assert 700.0 < rate_deg_s.max() < 2000.0  # within the MPU-9250's ±2000 °/s
    g_load = np.linalg.norm(uav.acc_m_s2, axis=1) / 9.80665
    assert g_load.max() > 2.5
    assert np.linalg.norm(uav.vel_m_s, axis=1).max() > 15.0


def test_allan_estimator_matches_allantools():
    allantools = pytest.importorskip("allantools")
    x = np.random.default_rng(0).standard_normal(200_000)
    taus = np.array([0.1, 1.0, 10.0])
    (_, expected, _, _) = allantools.oadev(x, rate=100.0, data_type="freq", taus=taus)[:4]
    np.testing.assert_allclose(allan_deviation(x, 100.0, taus), expected, rtol=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("imu", ["mems_100hz", "mpu9250_500hz"])
def test_static_allan_deviation_matches_the_preset(imu):
    result = static_allan_check(imu, hours=1.0, seed=3)
    taus = np.asarray(result["taus_s"])
    for triad in result["triads"].values():
        ratio = np.asarray(triad["measured"]) / np.asarray(triad["expected"])
        short = taus <= 10.0  # white-noise region: tight
        assert np.all(np.abs(ratio[:, short] - 1) < 0.08), ratio
        long = (taus > 10.0) & (taus <= 300.0)  # bias-instability region: fewer independent blocks
        assert np.all((ratio[:, long] > 0.6) & (ratio[:, long] < 1.6)), ratio
        i1 = int(np.flatnonzero(taus == 1.0)[0])
        noise_density = np.asarray(triad["measured"])[:, i1]  # σ_A(1 s) = N for white noise
        np.testing.assert_allclose(noise_density, triad["noise_density_spec"], rtol=0.1)


def test_expected_allan_of_white_noise_is_n_over_sqrt_tau():
    spec = mpu9250_500hz().gyro
    from dataclasses import replace

    white = replace(spec, bias_instability=0.0)
    taus = np.array([0.01, 1.0, 100.0])
    np.testing.assert_allclose(expected_allan_deviation(white, 500.0, taus), spec.noise_density / np.sqrt(taus), rtol=1e-9)


def test_mpu9250_turn_on_bias_saturation_and_quantisation():
    spec = mpu9250_500hz()
    identity = SensorUnit(np.eye(3), np.eye(3), np.zeros((3, 3)))
    n = 1000
    rate = np.zeros((n, 3))
    rate[:, 0] = np.deg2rad(3000.0)  # beyond full scale
    force = np.tile([0, 0, 9.80665], (n, 1))
    m = measure(spec, identity, rate, force, np.random.default_rng(0))
    assert np.all(m.gyr_rad_s[:, 0] == pytest.approx(spec.gyro.full_scale))
    counts = m.gyr_rad_s / spec.gyro.lsb
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    biases = np.array([measure(spec, identity, rate[:10] * 0, force[:10], np.random.default_rng(s)).gyro_bias_rad_s[0]
                       for s in range(200)])
    assert np.rad2deg(np.abs(biases).max()) < 5.1  # zero-rate output within ±5 °/s
    assert np.rad2deg(np.abs(biases).max()) > 4.0


def test_dvl_at_5_hz_with_its_error_class(auv):
    dvl = simulate_dvl(auv, np.random.default_rng(1))
    idx = np.flatnonzero(dvl.valid)
    assert np.all(np.diff(idx) % 20 == 0)  # every 20th IMU sample = 5 Hz
    assert 0.5 < dvl.valid.sum() / (auv.t_s.size / 20) < 1.0  # some dropouts
    true_body = quat_rotate(quat_conjugate(auv.quat[idx]), auv.vel_m_s[idx])
    error = dvl.vel_body_m_s[idx] - true_body
    speed = np.linalg.norm(true_body, axis=1, keepdims=True)
    moving = speed[:, 0] > 2.0
    assert np.std(error[moving] / speed[moving]) < 0.0035  # 0.2 % scale + 0.2 % noise + 0.2 cm/s
    assert np.all(np.isnan(dvl.vel_body_m_s[~dvl.valid]))


def test_sensor_unit_is_drawn_with_the_preset_spread():
    units = [draw_unit(mpu9250_500hz(), np.random.default_rng(s)) for s in range(300)]
    scales = np.array([np.diag(u.gyro_matrix) for u in units]) - 1
    assert 0.01 < np.std(scales) < 0.02  # ±3 % read as 2σ


def _run_cli(*args):
    return subprocess.run([sys.executable, "-m", "imuedge.cli", *args], capture_output=True, text=True, timeout=600)


def test_same_seed_gives_identical_files_and_a_split(tmp_path):
    for run in ("a", "b"):
        out = _run_cli("sim", "generate", "--preset", "auv", "--sequences", "3", "--test-sequences", "1",
                       "--minutes", "1", "--seed", "5", "--out", str(tmp_path / run))
        assert out.returncode == 0, out.stderr
    files = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert files == ["auv_000.imurec.npz", "auv_001.imurec.npz", "auv_002.imurec.npz", "split.json"]
    for name in files:
        digest = [hashlib.sha256((tmp_path / run / name).read_bytes()).hexdigest() for run in ("a", "b")]
        assert digest[0] == digest[1], name
    split = json.loads((tmp_path / "a" / "split.json").read_text())
    assert split["train"] == ["auv_000", "auv_001"] and split["test"] == ["auv_002"]
    rec = read_recording(tmp_path / "a" / "auv_000.imurec.npz")
    assert rec.rate_hz == 100.0 and rec.duration_s == pytest.approx(60.0, abs=0.02)
    for extra in ("true_gyr_rad_s", "gyro_bias_rad_s", "ref_gyr_rad_s", "dvl_vel_body_m_s", "dvl_valid"):
        assert extra in rec.extras
    other = _run_cli("sim", "generate", "--preset", "auv", "--sequences", "1", "--test-sequences", "0",
                     "--minutes", "1", "--seed", "6", "--out", str(tmp_path / "c"))
    assert other.returncode == 0
    assert (tmp_path / "c" / "auv_000.imurec.npz").read_bytes() != (tmp_path / "a" / "auv_000.imurec.npz").read_bytes()


def test_baselines_on_a_generated_auv_set(tmp_path):
    assert _run_cli("sim", "generate", "--preset", "auv", "--sequences", "2", "--test-sequences", "1",
                    "--minutes", "3", "--seed", "1", "--out", str(tmp_path)).returncode == 0
    out = _run_cli("baselines", "--data", str(tmp_path), "--json")
    assert out.returncode == 0, out.stderr
    mean = json.loads(out.stdout)["mean"]["attitude"]
    assert mean["rest_calibrated"]["aoe_deg"] < mean["raw"]["aoe_deg"]
    assert mean["vqf_6d"]["inclination_deg"] < 3.0
