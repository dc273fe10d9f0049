"""MEMS/FOG IMU error model after the UGDN paper's Eq. (8)–(10).

    ω_m = C_g·ω + G·f + b_g(t) + n_g        f_m = C_a·f + b_a(t) + n_a
    C = (I + diag(s))·(I + M)               (scale factors s, small-angle misalignment M, off-diagonal)
    b(t) = b_turn-on + b_GM(t) + b_RW(t) + k_T·(T(t) − T_ref)

then saturation at the full-scale range and quantisation to the LSB. b_GM is a first-order
Gauss–Markov process (std σ = bias instability, correlation time τ_c), b_RW a random walk (rate
random walk K), n white noise of density N ((rad/s)/√Hz, (m/s²)/√Hz), so σ_n = N·√rate.

A sensor *unit* (scale, misalignment, g-sensitivity) is drawn once; every *power-up* draws a new
turn-on bias — as on a real vehicle, where the calibration matrix is a property of the unit and
the bias changes from run to run.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from itertools import accumulate

import numpy as np


@dataclass(frozen=True)
class SensorTriadSpec:
    """Error levels of one triad (gyro or accelerometer); SI units (rad/s or m/s² for 'X')."""

    noise_density: float  # X/√Hz
    bias_instability: float  # X, std of the Gauss–Markov bias
    bias_correlation_time_s: float
    random_walk: float  # X/√s (rate random walk for a gyro)
    turn_on_bias_max: tuple[float, float, float]  # X, uniform in ±max per axis, drawn at power-up
    scale_factor_std: float  # relative, 1 = 100 %
    misalignment_std_rad: float
    full_scale: float  # X, saturation
    lsb: float  # X per count; 0 = no quantisation
    temperature_coefficient: float = 0.0  # X per K of bias drift


@dataclass(frozen=True)
class ImuSpec:
    name: str
    rate_hz: float
    gyro: SensorTriadSpec
    accel: SensorTriadSpec
    g_sensitivity_rad_s_per_m_s2: float = 0.0  # std of each entry of G
    temperature_swing_k: float = 0.0  # amplitude of the slow temperature profile

    def to_json(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class SensorUnit:
    """The fixed errors of one physical IMU."""

    gyro_matrix: np.ndarray  # C_g (3, 3)
    accel_matrix: np.ndarray  # C_a (3, 3)
    g_sensitivity: np.ndarray  # G (3, 3), rad/s per m/s²


def _error_matrix(rng: np.random.Generator, scale_std: float, misalignment_std_rad: float) -> np.ndarray:
    misalignment = rng.normal(0.0, misalignment_std_rad, (3, 3))
    np.fill_diagonal(misalignment, 0.0)
    return (np.eye(3) + np.diag(rng.normal(0.0, scale_std, 3))) @ (np.eye(3) + misalignment)


def draw_unit(spec: ImuSpec, rng: np.random.Generator) -> SensorUnit:
    return SensorUnit(
        gyro_matrix=_error_matrix(rng, spec.gyro.scale_factor_std, spec.gyro.misalignment_std_rad),
        accel_matrix=_error_matrix(rng, spec.accel.scale_factor_std, spec.accel.misalignment_std_rad),
        g_sensitivity=rng.normal(0.0, spec.g_sensitivity_rad_s_per_m_s2, (3, 3)),
    )


def gauss_markov(rng: np.random.Generator, n: int, rate_hz: float, std: float, correlation_time_s: float) -> np.ndarray:
    """(n, 3) first-order Gauss–Markov process, stationary from the first sample."""
    out = np.empty((n, 3))
    if std == 0.0:
        out[:] = 0.0
        return out
    phi = np.exp(-1.0 / (rate_hz * correlation_time_s))
    drive = rng.standard_normal((n, 3)) * std * np.sqrt(1.0 - phi**2)
    drive[0] = rng.standard_normal(3) * std
    # b_k = φ·b_k-1 + w_k; itertools.accumulate runs the recursion in C-speed steps without scipy
    for axis in range(3):
        out[:, axis] = list(accumulate(drive[:, axis], lambda b, w: phi * b + w))
    return out


def triad_bias(spec: SensorTriadSpec, rng: np.random.Generator, n: int, rate_hz: float,
               turn_on: np.ndarray, temperature_k: np.ndarray) -> np.ndarray:
    """(n, 3) total bias of one triad: turn-on + Gauss–Markov + random walk + temperature drift."""
    walk = np.cumsum(rng.standard_normal((n, 3)) * spec.random_walk / np.sqrt(rate_hz), axis=0)
    gm = gauss_markov(rng, n, rate_hz, spec.bias_instability, spec.bias_correlation_time_s)
    return turn_on + gm + walk + spec.temperature_coefficient * temperature_k[:, None]


def _saturate_and_quantise(x: np.ndarray, spec: SensorTriadSpec) -> np.ndarray:
    x = np.clip(x, -spec.full_scale, spec.full_scale)
    return np.round(x / spec.lsb) * spec.lsb if spec.lsb > 0 else x


@dataclass
class ImuMeasurements:
    gyr_rad_s: np.ndarray
    acc_m_s2: np.ndarray
    gyro_bias_rad_s: np.ndarray  # the true total bias, for analysis
    accel_bias_m_s2: np.ndarray
    temperature_k: np.ndarray  # deviation from the reference temperature


def measure(spec: ImuSpec, unit: SensorUnit, true_gyr_rad_s: np.ndarray, true_acc_m_s2: np.ndarray,
            rng: np.random.Generator) -> ImuMeasurements:
    """What the IMU reports for the true body rate and specific force (one power-up)."""
    n = true_gyr_rad_s.shape[0]
    t = np.arange(n) / spec.rate_hz
    # slow temperature swing (one cycle per hour) with a random phase
    temperature = spec.temperature_swing_k * np.sin(2 * np.pi * t / 3600.0 + rng.uniform(0, 2 * np.pi))
    turn_on_g = rng.uniform(-1.0, 1.0, 3) * np.asarray(spec.gyro.turn_on_bias_max)
    turn_on_a = rng.uniform(-1.0, 1.0, 3) * np.asarray(spec.accel.turn_on_bias_max)
    bias_g = triad_bias(spec.gyro, rng, n, spec.rate_hz, turn_on_g, temperature)
    bias_a = triad_bias(spec.accel, rng, n, spec.rate_hz, turn_on_a, temperature)
    noise_g = rng.standard_normal((n, 3)) * spec.gyro.noise_density * np.sqrt(spec.rate_hz)
    noise_a = rng.standard_normal((n, 3)) * spec.accel.noise_density * np.sqrt(spec.rate_hz)
    gyr = true_gyr_rad_s @ unit.gyro_matrix.T + true_acc_m_s2 @ unit.g_sensitivity.T + bias_g + noise_g
    acc = true_acc_m_s2 @ unit.accel_matrix.T + bias_a + noise_a
    return ImuMeasurements(
        gyr_rad_s=_saturate_and_quantise(gyr, spec.gyro),
        acc_m_s2=_saturate_and_quantise(acc, spec.accel),
        gyro_bias_rad_s=bias_g,
        accel_bias_m_s2=bias_a,
        temperature_k=temperature,
    )
