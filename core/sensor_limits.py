"""What one IMU can measure: the gyro's and the accelerometer's full scale, each set on its own.

A value beyond its sensor's full scale is not motion: it is a corrupt file (flipped bytes, a wrong unit) or
a part other than the one described. Readers always refuse values beyond ``WIDEST_IMU`` (no MEMS or FOG part
measures more); a user who knows the sensor narrows the limits (``--gyro-limit-rad-s`` /
``--accel-limit-m-s2``, a training config's ``data`` section, a CSV column map's ``limits``), and a recording
beyond them is refused with the count of samples and the first one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imuedge.core.errors import DataError


@dataclass(frozen=True)
class SensorLimits:
    gyro_rad_s: float = 70.0  # 4,000 °/s: the widest MEMS gyro range
    accel_m_s2: float = 1600.0  # about 160 g: high-g MEMS accelerometers

    def __post_init__(self) -> None:
        for name in ("gyro_rad_s", "accel_m_s2"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise DataError(f"sensor limit {name} must be a positive number, got {value!r}")

    def by_field(self) -> dict[str, float]:
        """The limit of each Recording field it applies to."""
        return {"gyr_rad_s": float(self.gyro_rad_s), "acc_m_s2": float(self.accel_m_s2)}

    def check(self, where: str, field_name: str, values: np.ndarray) -> None:
        """Raise DataError when any row of (N, 3) ``values`` is beyond this sensor's limit for ``field_name``."""
        limit = self.by_field()[field_name]
        beyond = np.any(np.abs(values) > limit, axis=1)
        if beyond.any():
            k = int(np.flatnonzero(beyond)[0])
            raise DataError(
                f"{where}: field {field_name!r} is beyond the sensor's full scale (|value| > {limit:g}) at "
                f"{int(beyond.sum())} samples, first at sample {k} ({np.abs(values[k]).max():.4g}); "
                "a corrupt file or another sensor (the limits: --gyro-limit-rad-s / --accel-limit-m-s2)")

    def check_recording(self, recording, origin: str | None = None):
        """The recording, unchanged, or DataError naming the field beyond its limit."""
        for field_name in ("gyr_rad_s", "acc_m_s2"):
            self.check(origin or recording.name, field_name, getattr(recording, field_name))
        return recording


WIDEST_IMU = SensorLimits()
