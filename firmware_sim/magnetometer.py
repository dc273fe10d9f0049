"""The magnetometer: Earth's field at a configured site, seen in the body frame through what the vehicle adds.

- **Site field** (``SiteField``): intensity, inclination (dip, positive down) and declination, in the world's ENU
  frame (the simulator's heading is true north; magnetic north is ``declination_deg`` east of it).
- **Hard and soft iron**: the vehicle's own steel and magnets, what a compass calibration removes. The residual
  after one (a few tenths of a µT, a percent or two) is drawn per power-up: the reading the AHRS hands on is
  calibrated, as on the vehicles this serves; an uncalibrated compass would err by tens of degrees.
- **Motors, thrusters and the hull's currents**: a body-fixed field proportional to thrust (the vehicle's
  speed through the water and its acceleration, as a fraction of their range), of up to ``motor_max_uT``.
- **A magnet passing near** (a tool, a steel structure, another vehicle): ``passes_per_10_min`` transient
  fields of 10–60 µT — several times what VQF's disturbance detection trips at — lasting 5–40 s each,
  world-fixed (the vehicle passes the object) or body-fixed (the object rides along), with smooth onsets.
- **Rate**: ``rate_hz`` (often below the gyro's): NaN rows between readings, as the recording format has them.

The truth comes along: ``mag_disturbance_uT`` (what is not Earth's field and not the residual calibration) and
``mag_disturbed`` (where it exceeds ``DISTURBED_UT``), so a run's health can be held to what was there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imuedge.core.rotations import quat_conjugate, quat_rotate
from imuedge.firmware_sim.trajectory import Trajectory, smootherstep

DISTURBED_UT = 3.0  # a disturbance this large moves a 48-µT field's heading by ~7° at 60° dip: "disturbed"


@dataclass(frozen=True)
class SiteField:
    """Earth's field at the site (defaults: mid-latitude northern hemisphere, e.g. the Baltic)."""

    intensity_uT: float = 50.0
    inclination_deg: float = 68.0
    declination_deg: float = 5.0

    def world_uT(self) -> np.ndarray:
        """The field in ENU (x east, y north, z up)."""
        dip, declination = np.deg2rad(self.inclination_deg), np.deg2rad(self.declination_deg)
        horizontal = self.intensity_uT * np.cos(dip)
        return np.array([horizontal * np.sin(declination), horizontal * np.cos(declination),
                         -self.intensity_uT * np.sin(dip)])


@dataclass(frozen=True)
class MagnetometerSpec:
    rate_hz: float = 50.0
    noise_uT: float = 0.3  # white, per reading
    resolution_uT: float = 0.01
    hard_iron_residual_max_uT: float = 0.5  # per axis, after the compass calibration
    soft_iron_residual_max: float = 0.015  # scale and cross-axis, after the calibration
    motor_max_uT: float = 1.0  # at full thrust, body-fixed
    passes_per_10_min: float = 1.5
    pass_field_uT: tuple[float, float] = (10.0, 60.0)
    pass_duration_s: tuple[float, float] = (5.0, 40.0)
    site: SiteField = SiteField()


@dataclass
class MagnetometerSamples:
    mag_uT: np.ndarray  # (N, 3) body frame, NaN between readings
    disturbance_uT: np.ndarray  # (N, 3) body frame, the truth
    disturbed: np.ndarray  # (N,) bool: |disturbance| > DISTURBED_UT


def _thrust_fraction(trajectory: Trajectory) -> np.ndarray:
    """0–1: speed and acceleration, each as a fraction of its largest on this trajectory."""
    speed = np.linalg.norm(trajectory.vel_m_s, axis=1)
    accel = np.linalg.norm(np.gradient(trajectory.vel_m_s, 1.0 / trajectory.rate_hz, axis=0), axis=1)
    fraction = 0.7 * speed / max(float(speed.max()), 1e-9) + 0.3 * accel / max(float(accel.max()), 1e-9)
    return np.clip(fraction, 0.0, 1.0)


def _passes_uT(trajectory: Trajectory, spec: MagnetometerSpec, rng: np.random.Generator) -> np.ndarray:
    """(N, 3) body-frame field of the magnets passing near."""
    t = trajectory.t_s
    field_body = np.zeros((len(t), 3))
    for _ in range(rng.poisson(spec.passes_per_10_min * t[-1] / 600.0)):
        duration = rng.uniform(*spec.pass_duration_s)
        start = rng.uniform(t[0], max(t[0], t[-1] - duration))
        x = (t - start) / duration
        inside = (x > 0) & (x < 1)
        envelope = np.zeros(len(t))
        ramp = np.minimum(x[inside], 1 - x[inside]) * 4.0  # smooth rise over the first quarter, fall over the last
        envelope[inside] = smootherstep(np.clip(ramp, 0.0, 1.0))
        direction = rng.standard_normal(3)
        vector = direction / np.linalg.norm(direction) * rng.uniform(*spec.pass_field_uT)
        if rng.random() < 0.5:  # world-fixed: the vehicle passes the object
            body = quat_rotate(quat_conjugate(trajectory.quat[inside]), np.broadcast_to(vector, (int(inside.sum()), 3)))
            field_body[inside] += envelope[inside, None] * body
        else:  # body-fixed: the object rides along
            field_body += envelope[:, None] * vector
    return field_body


def simulate_magnetometer(trajectory: Trajectory, rng: np.random.Generator,
                          spec: MagnetometerSpec = MagnetometerSpec()) -> MagnetometerSamples:
    n = trajectory.t_s.shape[0]
    earth_body = quat_rotate(quat_conjugate(trajectory.quat), np.broadcast_to(spec.site.world_uT(), (n, 3)))
    soft_iron = np.eye(3) + rng.uniform(-1, 1, (3, 3)) * spec.soft_iron_residual_max
    hard_iron = rng.uniform(-1, 1, 3) * spec.hard_iron_residual_max_uT
    motor = rng.standard_normal(3)
    motor *= spec.motor_max_uT / np.linalg.norm(motor)
    disturbance = _thrust_fraction(trajectory)[:, None] * motor + _passes_uT(trajectory, spec, rng)
    reading = (earth_body + disturbance) @ soft_iron.T + hard_iron + rng.standard_normal((n, 3)) * spec.noise_uT
    reading = np.round(reading / spec.resolution_uT) * spec.resolution_uT
    step = max(1, int(round(trajectory.rate_hz / spec.rate_hz)))
    has_reading = np.zeros(n, bool)
    has_reading[::step] = True
    return MagnetometerSamples(mag_uT=np.where(has_reading[:, None], reading, np.nan), disturbance_uT=disturbance,
                               disturbed=np.linalg.norm(disturbance, axis=1) > DISTURBED_UT)
