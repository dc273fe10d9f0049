"""The attitude stage: the accelerometer bounds the inclination a biased gyro would integrate away, and asking
for VQF where the package is missing (the aarch64 vehicle install) is refused with a message naming the key."""

import numpy as np
import pytest

from imuedge.core.attitude_filter import AttitudeConfig, fused_attitude
from imuedge.core.errors import ConfigError
from imuedge.core.rotations import quat_angle_rad


def test_mahony_bounds_the_inclination_that_open_loop_integration_of_a_biased_gyro_loses():
    n, dt = 15_000, 0.01  # 150 s at rest, gyro biased by 0.01 rad/s about x: 1.5 rad open loop
    gyr = np.tile([0.01, 0.0, 0.0], (n, 1))
    acc = np.tile([0.0, 0.0, 9.81], (n, 1))
    q0 = [1.0, 0.0, 0.0, 0.0]
    drifted = quat_angle_rad(fused_attitude(AttitudeConfig(filter="integrate"), gyr, acc, dt, q0)[-1:])[0]
    bounded = quat_angle_rad(fused_attitude(AttitudeConfig(filter="mahony"), gyr, acc, dt, q0)[-1:])[0]
    assert drifted > 1.0 and bounded < np.deg2rad(2.0)  # kp = 0.5/s: steady tilt ≈ bias / kp = 0.02 rad


def test_vqf_without_the_package_is_a_config_error_naming_the_key(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "vqf", None)  # as on an aarch64 install: no wheel
    with pytest.raises(ConfigError, match="estimator.attitude.filter: VQF needs the runtime's native library .* or the `vqf` package"):
        fused_attitude(AttitudeConfig(filter="vqf"), np.zeros((3, 3)), np.tile([0, 0, 9.81], (3, 1)), 0.01, [1, 0, 0, 0])
