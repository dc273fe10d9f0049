"""VQF's C++ compiled into the native library (runtime/native/vqf/, what the aarch64 vehicle runs) against the
``vqf`` package (the workstation's, the reference): 6D and 9D, bias estimation and disturbance rejection on and
off, the same recording through ``core.attitude_filter.fused_attitude`` — within 1e-6 rad at every sample."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("vqf")

from runtime_harness import auv_recording  # noqa: E402

from imuedge.core.attitude_filter import AttitudeConfig, fused_attitude  # noqa: E402
from imuedge.core.rotations import quat_angle_rad, quat_conjugate, quat_multiply, quat_rotate  # noqa: E402
from imuedge.runtime.native.library import load_library  # noqa: E402
from imuedge.runtime.native.vqf_attitude import native_vqf_backend  # noqa: E402

TOLERANCE_RAD = 1e-6
CONFIGS = [AttitudeConfig(filter="vqf"), AttitudeConfig(filter="vqf", vqf_bias_estimation=True),
           AttitudeConfig(filter="vqf9d", vqf_bias_estimation=True),
           AttitudeConfig(filter="vqf9d", vqf_mag_dist_rejection=False)]


@pytest.fixture(scope="module")
def library():
    lib, where = load_library()
    if lib is None:
        pytest.skip(f"the native library is not built ({where})")
    return lib


def _body_field_uT(quat_ref: np.ndarray, seed: int = 0) -> np.ndarray:
    """A magnetometer on the recording's true attitude: 48 µT at 60° dip (north, down), noise 0.3 µT."""
    world = np.array([0.0, 24.0, -41.6])  # ENU: north and down
    rng = np.random.default_rng(seed)
    return quat_rotate(quat_conjugate(quat_ref), np.broadcast_to(world, (len(quat_ref), 3))) + rng.normal(0, 0.3, (len(quat_ref), 3))


def _largest_difference_rad(library, cfg, gyr, acc, dt, q0, mag) -> float:
    package = fused_attitude(cfg, gyr, acc, dt, q0, mag)
    native = fused_attitude(cfg, gyr, acc, dt, q0, mag, vqf_backend=native_vqf_backend(library))
    return float(np.max(quat_angle_rad(quat_multiply(quat_conjugate(package), native))))


@pytest.mark.parametrize("cfg", CONFIGS, ids=lambda c: f"{c.filter}-bias{int(c.vqf_bias_estimation)}-rej{int(c.vqf_mag_dist_rejection)}")
def test_native_vqf_equals_the_package_on_a_simulated_dive(library, cfg):
    r = auv_recording(60.0, seed=4)
    mag = _body_field_uT(r.quat_ref)
    mag[1::3] = np.nan  # a magnetometer at a third of the gyro's rate: no reading at two samples of three
    worst = _largest_difference_rad(library, cfg, r.gyr_rad_s, r.acc_m_s2, np.diff(r.t_s), r.quat_ref[0], mag)
    print(f"{cfg.filter}: native vs package {worst:.1e} rad over {r.n_samples} samples")
    assert worst <= TOLERANCE_RAD


def test_nine_d_differs_from_six_d_and_holds_heading(library):
    """The 9D stage uses the magnetometer (a wrong heading start is pulled to the field's), the 6D one cannot."""
    from imuedge.core.rotations import quat_about_z

    r = auv_recording(60.0, seed=5)
    mag = _body_field_uT(r.quat_ref)
    q0 = quat_multiply(quat_about_z(np.deg2rad(30.0)), r.quat_ref[0])
    backend = native_vqf_backend(library)
    errors = {}
    for name in ("vqf", "vqf9d"):
        q = fused_attitude(AttitudeConfig(filter=name), r.gyr_rad_s, r.acc_m_s2, np.diff(r.t_s), q0, mag, vqf_backend=backend)
        errors[name] = np.rad2deg(quat_angle_rad(quat_multiply(quat_conjugate(r.quat_ref[-1000:]), q[-1000:]))).mean()
    print(f"last 10 s, started 30° off in heading: 6D {errors['vqf']:.1f}°, 9D {errors['vqf9d']:.2f}°")
    assert errors["vqf"] > 20.0 and errors["vqf9d"] < 0.25 * errors["vqf"]


def test_nine_d_without_a_magnetometer_is_refused():
    from imuedge.core.errors import ConfigError

    r = auv_recording(5.0, seed=6)
    with pytest.raises(ConfigError, match="no magnetometer"):
        fused_attitude(AttitudeConfig(filter="vqf9d"), r.gyr_rad_s, r.acc_m_s2, np.diff(r.t_s), r.quat_ref[0])


def _broad_trials(broad_dir, limit=None):
    from imuedge.train.datasets.broad import read_broad_trial

    files = sorted(broad_dir.glob("*.hdf5"))[:limit]
    return [read_broad_trial(f) for f in files]


def _check_broad(library, trials):
    worst = {}
    for r in trials:
        k0 = r.first_valid_index()
        for cfg in CONFIGS:
            key = f"{cfg.filter} bias {cfg.vqf_bias_estimation} rejection {cfg.vqf_mag_dist_rejection}"
            d = _largest_difference_rad(library, cfg, r.gyr_rad_s[k0:], r.acc_m_s2[k0:], np.diff(r.t_s[k0:]),
                                        r.quat_ref[k0], r.mag_uT[k0:])
            worst[key] = max(worst.get(key, 0.0), d)
    print(f"native vs package over {len(trials)} BROAD trials: " + ", ".join(f"{k}: {v:.1e} rad" for k, v in worst.items()))
    assert max(worst.values()) <= TOLERANCE_RAD


def test_native_vqf_equals_the_package_on_a_broad_trial(library, broad_dir):
    _check_broad(library, _broad_trials(broad_dir, 1))


@pytest.mark.slow
def test_native_vqf_equals_the_package_on_every_broad_trial(library, broad_dir):
    _check_broad(library, _broad_trials(broad_dir))
