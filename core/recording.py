"""The one in-memory type of an IMU recording, whatever its source (BROAD, TUM-VI, EuRoC, simulator, runtime log).

All arrays are time-major numpy arrays in SI units; optional fields are ``None`` when the source
has no such data. ``validate`` is the single place that checks shapes, time order and finiteness,
so every reader reports a malformed file the same way.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from imuedge.core.errors import DataError
from imuedge.core.sensor_limits import WIDEST_IMU

# field name → (unit, description); also the schema written into the project's file format.
FIELD_UNITS: dict[str, tuple[str, str]] = {
    "t_s": ("s", "sample time, strictly increasing"),
    "gyr_rad_s": ("rad/s", "gyroscope angular rate, body frame"),
    "acc_m_s2": ("m/s^2", "accelerometer specific force, body frame"),
    "mag_uT": ("uT", "magnetometer, body frame (optional)"),
    "quat_ref": ("1", "reference orientation, unit quaternion (w, x, y, z), body to world; NaN where invalid"),
    "pos_ref_m": ("m", "reference position of the body in the world frame (optional)"),
    "vel_ref_m_s": ("m/s", "reference velocity in the world frame (optional)"),
    "ref_valid": ("bool", "True where the reference orientation is valid"),
    "eval_mask": ("bool", "True where errors are to be evaluated"),
}
ARRAY_FIELDS = tuple(FIELD_UNITS)
OPTIONAL_FIELDS = ("mag_uT", "quat_ref", "pos_ref_m", "vel_ref_m_s")
_VECTOR_WIDTH = {"gyr_rad_s": 3, "acc_m_s2": 3, "mag_uT": 3, "quat_ref": 4, "pos_ref_m": 3, "vel_ref_m_s": 3}
# How far a valid reference quaternion may be from unit norm before the file is called malformed.
_UNIT_NORM_TOLERANCE = 1e-3
# The widest ranges IMUs measure (per field): a value beyond is a corrupt file whatever the sensor
SENSOR_LIMITS = WIDEST_IMU.by_field()


@dataclass
class Recording:
    """An IMU recording with optional ground truth. See ``FIELD_UNITS`` for every array's unit."""

    name: str
    source: str
    rate_hz: float
    t_s: np.ndarray
    gyr_rad_s: np.ndarray
    acc_m_s2: np.ndarray
    mag_uT: np.ndarray | None = None
    quat_ref: np.ndarray | None = None
    pos_ref_m: np.ndarray | None = None
    vel_ref_m_s: np.ndarray | None = None
    ref_valid: np.ndarray | None = None
    eval_mask: np.ndarray | None = None
    world_frame: str = "ENU"
    meta: dict[str, Any] = field(default_factory=dict)
    # extra named (N, ...) arrays a source carries (simulator truth, runtime outputs); unit in meta
    extras: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = np.shape(self.t_s)[0] if np.ndim(self.t_s) else 0
        if self.ref_valid is None:
            self.ref_valid = (
                np.zeros(n, bool) if self.quat_ref is None else np.all(np.isfinite(self.quat_ref), axis=-1)
            )
        if self.eval_mask is None:
            self.eval_mask = np.asarray(self.ref_valid, bool).copy()

    def head(self, frames: int) -> Recording:
        """The first ``frames`` samples (every per-sample array cut alike)."""
        return self.segment(0, frames)

    def segment(self, start: int, stop: int) -> Recording:
        """Samples ``start`` to ``stop`` (exclusive), every per-sample array cut alike; times kept as they were."""
        cut = slice(start, stop)
        arrays = {f: getattr(self, f)[cut] for f in ("t_s", "gyr_rad_s", "acc_m_s2", "mag_uT", "quat_ref", "pos_ref_m",
                                                     "vel_ref_m_s", "ref_valid", "eval_mask") if getattr(self, f) is not None}
        return replace(self, **arrays, extras={k: v[cut] for k, v in self.extras.items()})

    @property
    def n_samples(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0]) if self.n_samples else 0.0

    @property
    def dt_s(self) -> np.ndarray:
        """(N-1,) step from each sample to the next."""
        return np.diff(self.t_s)

    def first_valid_index(self) -> int:
        """Index of the first sample with a valid reference orientation."""
        idx = np.flatnonzero(self.ref_valid)
        if idx.size == 0:
            raise DataError(f"recording {self.name!r}: no sample has a valid reference orientation (quat_ref)")
        return int(idx[0])

    def validate(self, origin: str | None = None) -> Recording:
        """Check shapes, dtypes, time order and finiteness; raise DataError naming ``origin`` and the field."""
        where = origin or self.name
        t = np.asarray(self.t_s)
        if t.ndim != 1 or t.shape[0] < 2:
            raise DataError(f"{where}: field 't_s' must have shape (N,) with N >= 2, got {t.shape}")
        n = t.shape[0]
        if not np.all(np.isfinite(t)):
            raise DataError(f"{where}: field 't_s' contains NaN or Inf")
        steps = np.diff(t)
        if np.any(steps <= 0):
            k = int(np.flatnonzero(steps <= 0)[0])
            raise DataError(
                f"{where}: field 't_s' is not strictly increasing at sample {k + 1} "
                f"({t[k]:.9f} s then {t[k + 1]:.9f} s)"
            )
        # a run's own recording counts its outages in sample_index: a gap there is the run's, not two files glued
        _check_time_base(where, t, steps, gaps_counted="sample_index" in self.extras)
        for name, width in _VECTOR_WIDTH.items():
            value = getattr(self, name)
            if value is None:
                continue
            if np.shape(value) != (n, width):
                raise DataError(f"{where}: field {name!r} must have shape ({n}, {width}), got {np.shape(value)}")
        for name in ("gyr_rad_s", "acc_m_s2"):
            bad = ~np.all(np.isfinite(getattr(self, name)), axis=1)
            if bad.any():
                raise DataError(
                    f"{where}: field {name!r} has NaN or Inf at {int(bad.sum())} samples, first at sample "
                    f"{int(np.flatnonzero(bad)[0])}"
                )
            WIDEST_IMU.check(where, name, getattr(self, name))  # no MEMS or FOG IMU measures beyond: not motion
        for name in ("ref_valid", "eval_mask"):
            mask = np.asarray(getattr(self, name))
            if mask.shape != (n,) or mask.dtype != bool:
                raise DataError(f"{where}: field {name!r} must be a bool array of shape ({n},), got {mask.dtype} {mask.shape}")
        if self.quat_ref is not None and self.ref_valid.any():
            q = self.quat_ref[self.ref_valid]
            norm_error = np.abs(np.linalg.norm(q, axis=1) - 1.0)
            if not np.all(np.isfinite(norm_error)) or norm_error.max() > _UNIT_NORM_TOLERANCE:
                raise DataError(f"{where}: field 'quat_ref' is not a unit quaternion at every valid sample")
        if self.quat_ref is None and self.ref_valid.any():
            raise DataError(f"{where}: field 'ref_valid' marks samples valid but there is no 'quat_ref'")
        if not (np.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise DataError(f"{where}: nominal rate_hz must be positive, got {self.rate_hz}")
        for key, value in self.extras.items():
            if np.shape(value)[:1] != (n,):
                raise DataError(f"{where}: extra array {key!r} must have {n} rows, got shape {np.shape(value)}")
        return self


# An IMU recording samples between 1 Hz and 10 kHz: a median period outside that is a time unit mistake (ns read
# as s gives 1e-9 s periods). A gap longer than MAX_GAP_S that is also MAX_GAP_PERIODS sample periods long is
# two recordings glued together (or a logger that stopped): scoring across it would integrate over the hole.
MIN_PERIOD_S, MAX_PERIOD_S = 1e-4, 1.0
MAX_GAP_S, MAX_GAP_PERIODS = 5.0, 100


def _check_time_base(where: str, t: np.ndarray, steps: np.ndarray, gaps_counted: bool = False) -> None:
    period = float(np.median(steps))
    if not MIN_PERIOD_S <= period <= MAX_PERIOD_S:
        raise DataError(f"{where}: field 't_s' has a median sample period of {period:.3g} s ({1 / period:.3g} Hz), outside "
                        f"{MIN_PERIOD_S:g}–{MAX_PERIOD_S:g} s: are the timestamps in another unit (ns, µs, ms)?")
    gap = int(np.argmax(steps))
    if not gaps_counted and steps[gap] > MAX_GAP_S and steps[gap] > MAX_GAP_PERIODS * period:
        raise DataError(f"{where}: field 't_s' has a gap of {steps[gap]:.1f} s after sample {gap} (t = {t[gap]:.3f} s); "
                        "split the recording there")
