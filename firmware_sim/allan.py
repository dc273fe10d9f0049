"""Allan deviation of a rate signal, measured (overlapping estimator) and expected for the error model.

Hand-written (a few lines of numpy) so firmware_sim/ stays numpy-only; a test cross-checks the
estimator against the allantools package.
"""

from __future__ import annotations

import numpy as np

from imuedge.firmware_sim.imu_error_model import SensorTriadSpec


def allan_deviation(x: np.ndarray, rate_hz: float, taus_s: np.ndarray) -> np.ndarray:
    """Overlapping Allan deviation of samples ``x`` (N,) at averaging times ``taus_s``."""
    theta = np.concatenate(([0.0], np.cumsum(x))) / rate_hz  # integrated signal
    out = np.empty(len(taus_s))
    for i, tau in enumerate(taus_s):
        m = int(round(tau * rate_hz))
        d = theta[2 * m :] - 2 * theta[m:-m] + theta[: -2 * m]
        out[i] = np.sqrt(np.mean(d**2) / (2 * (m / rate_hz) ** 2))
    return out


def expected_allan_deviation(spec: SensorTriadSpec, rate_hz: float, taus_s: np.ndarray) -> np.ndarray:
    """Exact Allan deviation of the discrete white + Gauss–Markov + random-walk model (no quantisation).

    For a stationary sequence with autocovariance R(d), the Allan variance at m samples is
    Var(block mean) − Cov(adjacent block means) = (1/m²)·Σ_|d|<m (m−|d|)·(R(d) − R(d+m)).
    """
    white_var = spec.noise_density**2 * rate_hz
    phi = np.exp(-1.0 / (rate_hz * spec.bias_correlation_time_s))
    out = np.empty(len(taus_s))
    for i, tau in enumerate(taus_s):
        m = int(round(tau * rate_hz))
        d = np.arange(-(m - 1), m)
        weight = m - np.abs(d)
        gm = spec.bias_instability**2 * (phi ** np.abs(d) - phi ** np.abs(d + m))
        avar = white_var / m + np.sum(weight * gm) / m**2
        avar += spec.random_walk**2 * (m / rate_hz) / 3.0
        out[i] = np.sqrt(avar)
    return out
