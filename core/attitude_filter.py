"""The attitude stage: the model's corrected rate (or the raw gyro) and the accelerometer → attitude, one
sample at a time, the same code offline (``fused_attitude``, used by ``imuedge eval``) and on the vehicle
(the estimator calls ``advance`` per sample).

- ``integrate``: q ← q ⊗ exp(ω·Δt), open loop (inclination drifts with any rate error);
- ``mahony``: Mahony's complementary filter (own code, ``core/mahony_filter.py``): the accelerometer bounds
  inclination; numpy-free floats, so it runs on the aarch64 vehicle install;
- ``vqf``: VQF 6D (Laidig & Seel 2023); ``vqf9d``: VQF 9D, the magnetometer observing heading, with VQF's
  magnetic disturbance rejection (a switch, on by default). Both run VQF's own C++: the ``vqf`` package offline,
  the same source compiled into the runtime's native library on the vehicle (``runtime/native/vqf/``: the package
  has no aarch64 wheel), held to 1e-6 rad apart by the tests. Without either it is a ConfigError at load. VQF's
  gyro-bias estimation (rest and motion) is a switch, off by default where a model corrects the gyro: the model
  owns the bias (measured: the shipped BROAD UGDN's rates through VQF gave 2.02° with it off, 2.66° with it on,
  BROAD test split).

Convention (all of them): the attitude output at sample k uses the samples before k; ``advance`` with sample k's
rate, specific force (and magnetometer, NaN where it has no new reading) moves it to k + 1 — as the open-loop
integration has always done here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Optional

import numpy as np

from imuedge.core.attitude_step import integrate_attitude
from imuedge.core.errors import ConfigError
from imuedge.core.mahony_filter import DEFAULT_KI_PER_S2, DEFAULT_KP_PER_S, MahonyFilter, MahonyParams

AttitudeFilterName = Literal["integrate", "mahony", "vqf", "vqf9d"]
VQF_FILTERS = ("vqf", "vqf9d")
NAN = float("nan")


@dataclass
class AttitudeConfig:
    filter: AttitudeFilterName = "integrate"
    mahony_kp_per_s: float = DEFAULT_KP_PER_S
    mahony_ki_per_s2: float = DEFAULT_KI_PER_S2  # > 0: Mahony estimates a gyro bias too
    vqf_bias_estimation: bool = False  # VQF's rest and motion bias estimation
    vqf_mag_dist_rejection: bool = True  # vqf9d: VQF's magnetic disturbance rejection
    # vqf9d: the site's declination (magnetic north east of true north, a world magnetic model's value): VQF's 9D
    # heading is magnetic; the stage's output is true
    magnetic_declination_deg: float = 0.0
    # vqf9d: the magnetometer's rate (None: one reading per IMU sample); VQF's magnetometer time constants run on it
    mag_rate_hz: Optional[float] = None
    # vqf9d: the site's field (a world magnetic model's intensity and inclination, positive down; the unit of the
    # readings): VQF's disturbance detection starts from it; None: VQF learns it, which takes turns of ≥ 20 °/s
    mag_reference_uT: Optional[float] = None
    mag_reference_inclination_deg: Optional[float] = None

    def __post_init__(self):
        if not self.mahony_kp_per_s >= 0 or not self.mahony_ki_per_s2 >= 0:
            raise ConfigError(f"mahony gains: kp {self.mahony_kp_per_s!r}, ki {self.mahony_ki_per_s2!r}; expected ≥ 0")
        if (self.mag_reference_uT is None) != (self.mag_reference_inclination_deg is None):
            raise ConfigError("mag_reference_uT and mag_reference_inclination_deg: both or neither (the site's field)")
        if self.mag_reference_uT is not None and not (0.0 < self.mag_reference_uT < 1e4
                                                      and -90.0 <= self.mag_reference_inclination_deg <= 90.0):
            raise ConfigError(f"mag_reference: {self.mag_reference_uT!r} µT at {self.mag_reference_inclination_deg!r}°; "
                              "expected a positive intensity and an inclination from −90 to 90")
        if self.mag_rate_hz is not None and not 0.01 <= self.mag_rate_hz <= 10_000:
            raise ConfigError(f"mag_rate_hz: {self.mag_rate_hz!r}, expected 0.01–10000 Hz or null (the IMU's rate)")
        if not -180.0 <= self.magnetic_declination_deg <= 180.0:
            raise ConfigError(f"magnetic_declination_deg: {self.magnetic_declination_deg!r}, expected −180 to 180 (east positive)")


class IntegrateAttitude:
    def reset(self, q0) -> None:
        pass

    def advance(self, q: list[float], gx, gy, gz, ax, ay, az, dt_s: float, mx=NAN, my=NAN, mz=NAN) -> None:
        integrate_attitude(q, gx, gy, gz, dt_s)


class MahonyAttitude:
    def __init__(self, cfg: AttitudeConfig):
        self.filter = MahonyFilter([1.0, 0.0, 0.0, 0.0], MahonyParams(cfg.mahony_kp_per_s, cfg.mahony_ki_per_s2))

    def reset(self, q0) -> None:
        self.filter.reset(q0)

    def advance(self, q: list[float], gx, gy, gz, ax, ay, az, dt_s: float, mx=NAN, my=NAN, mz=NAN) -> None:
        f = self.filter
        f.q[:] = q  # the estimator owns the attitude; the filter keeps its integral term
        q[:] = f.update(gx, gy, gz, ax, ay, az, dt_s)


@dataclass(frozen=True)
class VqfSettings:
    """What a VQF backend is made with: sample times (s), the switches, the site's field (norm, dip rad) or None."""

    sample_time_s: float
    mag_sample_time_s: float
    bias_estimation: bool
    mag_dist_rejection: bool
    mag_reference: tuple[float, float] | None

    @classmethod
    def of(cls, cfg: AttitudeConfig, sample_time_s: float) -> VqfSettings:
        reference = (None if cfg.mag_reference_uT is None
                     else (float(cfg.mag_reference_uT), math.radians(cfg.mag_reference_inclination_deg)))
        mag_ts = sample_time_s if cfg.mag_rate_hz is None else 1.0 / cfg.mag_rate_hz
        return cls(sample_time_s, mag_ts, cfg.vqf_bias_estimation, cfg.vqf_mag_dist_rejection, reference)


class PackageVqf:
    """VQF through the ``vqf`` package: the workstation's and the reference of the vehicle's compiled copy. Its
    buffers (``gyr``, ``acc``, ``mag``, ``quat``) are filled and read in place: no allocation per sample."""

    def __init__(self, settings: VqfSettings):
        try:
            from vqf import VQF
        except ImportError:
            raise ConfigError("estimator.attitude.filter: VQF needs the runtime's native library (imuedge "
                              "build-native; the vehicle bundle carries it) or the `vqf` package (pip install vqf), "
                              "or use 'mahony', which needs nothing") from None
        self._vqf = VQF(settings.sample_time_s, -1.0, settings.mag_sample_time_s,
                        motionBiasEstEnabled=settings.bias_estimation, restBiasEstEnabled=settings.bias_estimation,
                        magDistRejectionEnabled=settings.mag_dist_rejection)
        self._mag_reference = settings.mag_reference
        self.gyr, self.acc, self.mag, self.quat = np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(4)

    def reset(self, q0) -> None:
        """Fresh state; from ``q0`` (w, x, y, z, heading included) where given, else from VQF's own start. VQF's 6D
        attitude is accQuat ⊗ gyrQuat, accQuat starting at identity: gyrQuat = q0 starts it there."""
        self._vqf.resetState()
        if q0 is not None:
            state = self._vqf.state
            state["gyrQuat"] = np.asarray(q0, float)
            self._vqf.state = state
        if self._mag_reference is not None:
            self._vqf.setMagRef(*self._mag_reference)

    def step(self, nine_d: bool) -> bool:
        """One sample from the buffers (the magnetometer where finite); ``quat`` ← the 6D or 9D attitude. True where
        VQF holds the magnetometer disturbed."""
        v = self._vqf
        v.updateGyr(self.gyr)
        v.updateAcc(self.acc)
        if np.isfinite(self.mag).all():
            v.updateMag(self.mag)
        self.quat[:] = v.getQuat9D() if nine_d else v.getQuat6D()
        return bool(v.getMagDistDetected())


class VqfAttitude:
    """VQF 6D or 9D on a backend (``PackageVqf``, or the native library's ``NativeVqf``: the same C++). VQF keeps
    its own attitude, started from the attitude it is reset to; its sample time is fixed. ``mag_disturbed``: VQF
    held the last magnetometer reading disturbed (9D). 9D: VQF's frame has magnetic north; the output is turned
    by the declination about the vertical into true north's (and the start turned into VQF's)."""

    def __init__(self, cfg: AttitudeConfig, backend):
        self._backend = backend
        self.nine_d = cfg.filter == "vqf9d"
        self._detects_disturbance = self.nine_d and cfg.vqf_mag_dist_rejection  # VQF detects only where it rejects
        half = math.radians(cfg.magnetic_declination_deg) / 2.0 if self.nine_d else 0.0
        self._turn_c, self._turn_s = math.cos(half), math.sin(half)  # true ← magnetic: about z by −declination
        self.mag_disturbed = False
        self.reset(None)

    def reset(self, q0) -> None:
        if q0 is not None and self._turn_s != 0.0:
            q0 = _turn_about_z(list(q0), self._turn_c, self._turn_s)  # magnetic ← true: about z by +declination
        self._backend.reset(q0)
        self.mag_disturbed = False

    def advance(self, q: list[float], gx, gy, gz, ax, ay, az, dt_s: float, mx=NAN, my=NAN, mz=NAN) -> None:
        b = self._backend
        g, a, m = b.gyr, b.acc, b.mag
        g[0], g[1], g[2] = gx, gy, gz
        a[0], a[1], a[2] = ax, ay, az
        m[0], m[1], m[2] = mx, my, mz
        self.mag_disturbed = b.step(self.nine_d) and self._detects_disturbance
        quat = b.quat
        q[0], q[1], q[2], q[3] = quat[0], quat[1], quat[2], quat[3]
        if self._turn_s != 0.0:
            _turn_about_z(q, self._turn_c, -self._turn_s)


def _turn_about_z(q: list[float], c: float, s: float) -> list[float]:
    """q ← (c, 0, 0, s) ⊗ q in place (a turn of the world frame about the vertical), returned."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    q[0], q[1], q[2], q[3] = c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w
    return q


def make_attitude_filter(cfg: AttitudeConfig, sample_time_s: float, vqf_backend=None):
    """``vqf_backend(VqfSettings)``: VQF's backend (default the package)."""
    if cfg.filter == "mahony":
        return MahonyAttitude(cfg)
    if cfg.filter in VQF_FILTERS:
        return VqfAttitude(cfg, (vqf_backend or PackageVqf)(VqfSettings.of(cfg, sample_time_s)))
    return IntegrateAttitude()


def fused_attitude(cfg: AttitudeConfig, gyr_rad_s: np.ndarray, acc_m_s2: np.ndarray, dt_s, q0,
                   mag_uT: np.ndarray | None = None, vqf_backend=None) -> np.ndarray:
    """(N, 4) attitudes of the stage run over a whole recording from ``q0`` (out[0] = q0), exactly as the vehicle.
    ``dt_s``: the sample period (the vehicle's fixed one), or the (N − 1,) steps of a recording (VQF's fixed
    sample time is then their mean). ``mag_uT`` (N, 3), NaN rows where the magnetometer had no new reading:
    needed by ``vqf9d``, which refuses to run without it (never a silent 6D)."""
    n = len(gyr_rad_s)
    if cfg.filter == "vqf9d" and mag_uT is None:
        raise ConfigError("attitude filter vqf9d: the recording has no magnetometer")
    steps = np.broadcast_to(np.asarray(dt_s, float), (n - 1,))
    # a fixed period is taken as given: the mean of its copies rounds (0.01 → 0.009999999999999998)
    sample_time_s = float(dt_s) if np.ndim(dt_s) == 0 else float(np.mean(steps)) if n > 1 else float(np.mean(dt_s))
    stage = make_attitude_filter(cfg, sample_time_s, vqf_backend)
    q = [float(v) for v in q0]
    stage.reset(q)
    out = np.empty((n, 4))
    out[0] = q
    gyr, acc, dt = np.asarray(gyr_rad_s, float).tolist(), np.asarray(acc_m_s2, float).tolist(), steps.tolist()
    mag = np.full((n, 3), np.nan) if mag_uT is None else np.asarray(mag_uT, float)
    mag = mag.tolist()
    for k in range(n - 1):
        stage.advance(q, *gyr[k], *acc[k], dt[k], *mag[k])
        out[k + 1] = q
    return out
