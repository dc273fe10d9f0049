"""The long check of the error model: a static run, its Allan deviation, and the preset's expectation.

Reads the noise density at τ = 1 s and the Allan-deviation floor (the bias-instability region) of
every gyro and accelerometer axis, and prints them beside what the preset's parameters imply.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from imuedge.core.constants import STANDARD_GRAVITY_M_S2
from imuedge.firmware_sim.allan import allan_deviation, expected_allan_deviation
from imuedge.firmware_sim.imu_error_model import SensorUnit, measure
from imuedge.firmware_sim.imu_presets import imu_preset


def _unquantised(spec):
    # quantisation would add its own white-noise floor (LSB²/12) and is not part of this check
    return replace(spec, gyro=replace(spec.gyro, lsb=0.0), accel=replace(spec.accel, lsb=0.0), temperature_swing_k=0.0)


def static_allan_check(imu_name: str, hours: float, seed: int) -> dict:
    spec = _unquantised(imu_preset(imu_name))
    n = int(hours * 3600 * spec.rate_hz)
    rng = np.random.default_rng(seed)
    identity = SensorUnit(np.eye(3), np.eye(3), np.zeros((3, 3)))
    still_rate = np.zeros((n, 3))
    still_force = np.tile([0.0, 0.0, STANDARD_GRAVITY_M_S2], (n, 1))
    imu = measure(spec, identity, still_rate, still_force, rng)
    max_tau = hours * 3600 / 10
    taus = np.array([t for t in (0.1, 1.0, 10.0, 30.0, 100.0, 300.0, 1000.0, 3000.0) if t <= max_tau])
    result = {"imu": imu_name, "hours": hours, "taus_s": taus.tolist(), "triads": {}}
    for name, triad, signal in (("gyro", spec.gyro, imu.gyr_rad_s), ("accel", spec.accel, imu.acc_m_s2)):
        expected = expected_allan_deviation(triad, spec.rate_hz, taus)
        measured = np.stack([allan_deviation(signal[:, a] - signal[:, a].mean(), spec.rate_hz, taus) for a in range(3)])
        result["triads"][name] = {"expected": expected.tolist(), "measured": measured.tolist(),
                                  "noise_density_spec": triad.noise_density,
                                  "bias_instability_spec": triad.bias_instability}
    return result


def format_allan_check(result: dict) -> str:
    lines = [f"Allan deviation of a {result['hours']:g} h static run of {result['imu']} (no quantisation)"]
    for name, triad in result["triads"].items():
        unit = "rad/s" if name == "gyro" else "m/s^2"
        lines.append(f"{name}: noise density spec {triad['noise_density_spec']:.3e} {unit}/sqrtHz, "
                     f"bias instability spec {triad['bias_instability_spec']:.3e} {unit}")
        lines.append(f"  {'tau s':>8} {'expected':>11} {'x':>11} {'y':>11} {'z':>11}   worst ratio")
        measured = np.asarray(triad["measured"])
        for i, tau in enumerate(result["taus_s"]):
            ratio = measured[:, i] / triad["expected"][i]
            worst = ratio[np.argmax(np.abs(np.log(ratio)))]
            cells = " ".join(f"{v:11.3e}" for v in measured[:, i])
            lines.append(f"  {tau:8g} {triad['expected'][i]:11.3e} {cells}   {worst:.3f}")
    return "\n".join(lines)
