"""Vehicle scenarios: which trajectory, which IMU, which aiding sensors, at which rate.

- ``auv``: the UGDN boat — surface vehicle at ~6 knots, poorly calibrated MEMS IMU at 100 Hz,
  a FOG SINS on the same body (the tables' reference rows), a 5 Hz DVL and the AHRS's 50 Hz magnetometer.
- ``uav``: the DPI-LSTM racing quadrotor — MPU-9250 at 500 Hz, its AK8963 magnetometer at 100 Hz beside four
  motors (a larger thrust-dependent field).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from imuedge.core.errors import ConfigError
from imuedge.firmware_sim.auv_trajectory import auv_trajectory
from imuedge.firmware_sim.imu_error_model import ImuSpec
from imuedge.firmware_sim.imu_presets import fog_sins_100hz, mems_100hz, mpu9250_500hz
from imuedge.firmware_sim.magnetometer import MagnetometerSpec
from imuedge.firmware_sim.quadrotor_trajectory import quadrotor_trajectory
from imuedge.firmware_sim.trajectory import Trajectory


@dataclass(frozen=True)
class Scenario:
    name: str
    imu: Callable[[], ImuSpec]
    trajectory: Callable[[np.random.Generator, float, float, float], Trajectory]
    rest_s: float
    reference_imu: Callable[[], ImuSpec] | None  # a second, better IMU on the same body
    has_dvl: bool
    default_sequences: int
    default_test_sequences: int
    default_minutes: float
    magnetometer: MagnetometerSpec | None = None


SCENARIOS = {
    "auv": Scenario("auv", mems_100hz, auv_trajectory, rest_s=20.0, reference_imu=fog_sins_100hz, has_dvl=True,
                    default_sequences=33, default_test_sequences=9, default_minutes=10.0,
                    magnetometer=MagnetometerSpec(rate_hz=50.0)),
    "uav": Scenario("uav", mpu9250_500hz, quadrotor_trajectory, rest_s=5.0, reference_imu=None, has_dvl=False,
                    default_sequences=12, default_test_sequences=3, default_minutes=3.0,
                    magnetometer=MagnetometerSpec(rate_hz=100.0, noise_uT=0.6, motor_max_uT=2.5)),
}


def scenario(name: str) -> Scenario:
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ConfigError(f"unknown simulator preset {name!r}; known: {sorted(SCENARIOS)}") from None
