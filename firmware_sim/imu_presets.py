"""Named IMU specifications: the UGDN boat's MEMS IMU, an MPU-9250 (DPI-LSTM) and a FOG SINS reference.

Sources: UGDN paper Table 3 (MEMS gyro bias stability 6 °/h class; a fibre-optic SINS of 0.05°
heading class as reference); DPI-LSTM paper Table 1 and the InvenSense MPU-9250 datasheet
(gyro noise 0.01 °/s/√Hz, zero-rate offset ±5 °/s, scale ±3 %, cross-axis ±2 %, linear-
acceleration sensitivity 0.1 °/s/g, ±2000 °/s in 16 bits; accel noise 300 µg/√Hz, zero-g ±60 mg
on X/Y and ±80 mg on Z, ±16 g in 16 bits). Values a source does not give are marked "assumed".
"""

from __future__ import annotations

import numpy as np

from imuedge.core.constants import STANDARD_GRAVITY_M_S2 as G
from imuedge.core.errors import ConfigError
from imuedge.firmware_sim.imu_error_model import ImuSpec, SensorTriadSpec

DEG = np.pi / 180.0
DEG_PER_H = DEG / 3600.0
MG = 1e-3 * G
UG = 1e-6 * G


def mems_100hz() -> ImuSpec:
    """A poorly calibrated tactical-grade-minus MEMS IMU at 100 Hz (the UGDN boat's)."""
    return ImuSpec(
        name="mems_100hz",
        rate_hz=100.0,
        gyro=SensorTriadSpec(
            noise_density=0.005 * DEG,  # 0.3 °/√h ARW (assumed)
            bias_instability=6.0 * DEG_PER_H,  # UGDN Table 3
            bias_correlation_time_s=100.0,  # assumed
            random_walk=0.0,
            turn_on_bias_max=(0.2 * DEG,) * 3,  # ±0.2 °/s run-to-run (assumed)
            scale_factor_std=0.01,  # 1 %: calibration matters (assumed)
            misalignment_std_rad=0.5 * DEG,  # assumed
            full_scale=450.0 * DEG,
            lsb=450.0 * DEG / 32768,
            temperature_coefficient=0.002 * DEG,  # °/s per K (assumed)
        ),
        accel=SensorTriadSpec(
            noise_density=100 * UG,
            bias_instability=0.05 * MG,
            bias_correlation_time_s=300.0,
            random_walk=0.0,
            turn_on_bias_max=(5 * MG,) * 3,
            scale_factor_std=0.003,
            misalignment_std_rad=0.3 * DEG,
            full_scale=8 * G,
            lsb=8 * G / 32768,
            temperature_coefficient=0.05 * MG,
        ),
        g_sensitivity_rad_s_per_m_s2=0.01 * DEG / G,
        temperature_swing_k=2.0,
    )


def mpu9250_500hz() -> ImuSpec:
    """InvenSense MPU-9250 at 500 Hz, as on the DPI-LSTM racing drone."""
    return ImuSpec(
        name="mpu9250_500hz",
        rate_hz=500.0,
        gyro=SensorTriadSpec(
            noise_density=0.01 * DEG,
            bias_instability=10.0 * DEG_PER_H,  # assumed (not in the datasheet)
            bias_correlation_time_s=100.0,  # assumed
            random_walk=0.0,
            turn_on_bias_max=(5.0 * DEG,) * 3,
            scale_factor_std=0.03 / 2,  # ±3 % tolerance read as 2σ
            misalignment_std_rad=0.02 / 2,  # ±2 % cross-axis read as 2σ
            full_scale=2000.0 * DEG,
            lsb=2000.0 * DEG / 32768,
        ),
        accel=SensorTriadSpec(
            noise_density=300 * UG,
            bias_instability=0.1 * MG,  # assumed
            bias_correlation_time_s=300.0,
            random_walk=0.0,
            turn_on_bias_max=(60 * MG, 60 * MG, 80 * MG),
            scale_factor_std=0.03 / 2,
            misalignment_std_rad=0.02 / 2,
            full_scale=16 * G,
            lsb=16 * G / 32768,
        ),
        g_sensitivity_rad_s_per_m_s2=0.1 * DEG / G / 2,
    )


def fog_sins_100hz() -> ImuSpec:
    """Navigation-grade fibre-optic SINS reference (0.05° heading class)."""
    return ImuSpec(
        name="fog_sins_100hz",
        rate_hz=100.0,
        gyro=SensorTriadSpec(
            noise_density=0.001 * DEG / 60.0,  # 0.001 °/√h ARW
            bias_instability=0.003 * DEG_PER_H,
            bias_correlation_time_s=1000.0,
            random_walk=0.0,
            turn_on_bias_max=(0.005 * DEG_PER_H,) * 3,
            scale_factor_std=10e-6,
            misalignment_std_rad=5e-6,
            full_scale=500.0 * DEG,
            lsb=0.0,
        ),
        accel=SensorTriadSpec(
            noise_density=10 * UG,
            bias_instability=5 * UG,
            bias_correlation_time_s=1000.0,
            random_walk=0.0,
            turn_on_bias_max=(20 * UG,) * 3,
            scale_factor_std=20e-6,
            misalignment_std_rad=5e-6,
            full_scale=20 * G,
            lsb=0.0,
        ),
    )


IMU_PRESETS = {"mems_100hz": mems_100hz, "mpu9250_500hz": mpu9250_500hz, "fog_sins_100hz": fog_sins_100hz}


def imu_preset(name: str) -> ImuSpec:
    try:
        return IMU_PRESETS[name]()
    except KeyError:
        raise ConfigError(f"unknown IMU preset {name!r}; known: {sorted(IMU_PRESETS)}") from None
