"""The attitude stage: the model's corrected rate (or the raw gyro) and the accelerometer → attitude, one
sample at a time, the same code offline (``fused_attitude``, used by ``imuedge eval``) and on the vehicle
(the estimator calls ``advance`` per sample).

- ``integrate``: q ← q ⊗ exp(ω·Δt), open loop (inclination drifts with any rate error);
- ``mahony``: Mahony's complementary filter (own code, ``core/mahony_filter.py``): the accelerometer bounds
  inclination; numpy-free floats, so it runs on the aarch64 vehicle install;
- ``vqf``: VQF 6D through the ``vqf`` package (Laidig & Seel 2023). It has no aarch64 wheel on the registry:
  workstation evaluation, or a vehicle where it was built from source; asking for it without the package is a
  ConfigError at load. Its own gyro-bias estimation (rest and motion) is a switch, off by default where a model
  corrects the gyro: the model owns the bias (measured: the shipped BROAD UGDN's rates through VQF gave 2.02° with
  it off, 2.66° with it on, BROAD test split).

Convention (all three): the attitude output at sample k uses the samples before k; ``advance`` with sample k's
rate and specific force moves it to k + 1 — as the open-loop integration has always done here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from imuedge.core.attitude_step import integrate_attitude
from imuedge.core.errors import ConfigError
from imuedge.core.mahony_filter import DEFAULT_KI_PER_S2, DEFAULT_KP_PER_S, MahonyFilter, MahonyParams

AttitudeFilterName = Literal["integrate", "mahony", "vqf"]


@dataclass
class AttitudeConfig:
    filter: AttitudeFilterName = "integrate"
    mahony_kp_per_s: float = DEFAULT_KP_PER_S
    mahony_ki_per_s2: float = DEFAULT_KI_PER_S2  # > 0: Mahony estimates a gyro bias too
    vqf_bias_estimation: bool = False  # VQF's rest and motion bias estimation

    def __post_init__(self):
        if not self.mahony_kp_per_s >= 0 or not self.mahony_ki_per_s2 >= 0:
            raise ConfigError(f"mahony gains: kp {self.mahony_kp_per_s!r}, ki {self.mahony_ki_per_s2!r}; expected ≥ 0")


class IntegrateAttitude:
    def reset(self, q0) -> None:
        pass

    def advance(self, q: list[float], gx, gy, gz, ax, ay, az, dt_s: float) -> None:
        integrate_attitude(q, gx, gy, gz, dt_s)


class MahonyAttitude:
    def __init__(self, cfg: AttitudeConfig):
        self.filter = MahonyFilter([1.0, 0.0, 0.0, 0.0], MahonyParams(cfg.mahony_kp_per_s, cfg.mahony_ki_per_s2))

    def reset(self, q0) -> None:
        self.filter.reset(q0)

    def advance(self, q: list[float], gx, gy, gz, ax, ay, az, dt_s: float) -> None:
        f = self.filter
        f.q[:] = q  # the estimator owns the attitude; the filter keeps its integral term
        q[:] = f.update(gx, gy, gz, ax, ay, az, dt_s)


class VqfAttitude:
    """VQF keeps its own attitude, started from the attitude it is reset to; its sample time is fixed."""

    def __init__(self, cfg: AttitudeConfig, sample_time_s: float):
        try:
            from vqf import VQF
        except ImportError:
            raise ConfigError("estimator.attitude.filter: 'vqf' needs the `vqf` package (pip install vqf; no aarch64 "
                              "wheel: build it from source there), or use 'mahony', which needs nothing") from None
        self._vqf = VQF(sample_time_s)
        self._bias_estimation = cfg.vqf_bias_estimation
        self._gyr, self._acc = np.zeros(3), np.zeros(3)
        self.reset(None)

    def reset(self, q0) -> None:
        """Fresh state; from ``q0`` (w, x, y, z, heading included) where given, else from VQF's own start."""
        self._vqf.resetState()
        self._vqf.setMotionBiasEstEnabled(self._bias_estimation)
        self._vqf.setRestBiasEstEnabled(self._bias_estimation)
        if q0 is not None:  # VQF's 6D attitude is accQuat ⊗ gyrQuat, accQuat starting at identity
            state = self._vqf.state
            state["gyrQuat"] = np.asarray(q0, float)
            self._vqf.state = state

    def advance(self, q: list[float], gx, gy, gz, ax, ay, az, dt_s: float) -> None:
        g, a = self._gyr, self._acc
        g[0], g[1], g[2] = gx, gy, gz
        a[0], a[1], a[2] = ax, ay, az
        self._vqf.update(g, a)
        q[:] = self._vqf.getQuat6D().tolist()


def make_attitude_filter(cfg: AttitudeConfig, sample_time_s: float):
    if cfg.filter == "mahony":
        return MahonyAttitude(cfg)
    if cfg.filter == "vqf":
        return VqfAttitude(cfg, sample_time_s)
    return IntegrateAttitude()


def fused_attitude(cfg: AttitudeConfig, gyr_rad_s: np.ndarray, acc_m_s2: np.ndarray, dt_s, q0) -> np.ndarray:
    """(N, 4) attitudes of the stage run over a whole recording from ``q0`` (out[0] = q0), exactly as the vehicle.
    ``dt_s``: the sample period (the vehicle's fixed one), or the (N − 1,) steps of a recording (VQF's fixed
    sample time is then their mean)."""
    n = len(gyr_rad_s)
    steps = np.broadcast_to(np.asarray(dt_s, float), (n - 1,))
    stage = make_attitude_filter(cfg, float(np.mean(steps)) if n > 1 else float(np.mean(dt_s)))
    q = [float(v) for v in q0]
    stage.reset(q)
    out = np.empty((n, 4))
    out[0] = q
    gyr, acc, dt = np.asarray(gyr_rad_s, float).tolist(), np.asarray(acc_m_s2, float).tolist(), steps.tolist()
    for k in range(n - 1):
        stage.advance(q, *gyr[k], *acc[k], dt[k])
        out[k + 1] = q
    return out
