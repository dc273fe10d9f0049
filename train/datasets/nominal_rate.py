"""The nominal rate of an IMU from its sample times, for readers of logs that do not state it."""

from __future__ import annotations

import numpy as np

# Output data rates MEMS IMUs are set to; a measured rate within 1 % of one is that one (TUM-VI's stamps
# give 199.4 Hz for its 200-Hz BMI160: the sensor's clock, not a different setting)
NOMINAL_RATES_HZ = (50.0, 100.0, 125.0, 200.0, 250.0, 400.0, 500.0, 800.0, 1000.0, 2000.0)


def nominal_rate_hz(t_s: np.ndarray) -> float:
    """The rate the times say, snapped to a common IMU output data rate within 1 %, else as measured (BROAD's
    3.5-ms period is 285.714… Hz, not 285.7: a rounded rate would put every sample a little off its time)."""
    measured = 1.0 / float(np.median(np.diff(t_s)))
    nearest = min(NOMINAL_RATES_HZ, key=lambda r: abs(r - measured))
    return nearest if abs(nearest - measured) <= 0.01 * nearest else measured
