"""VQF on the vehicle: VQF's own C++ (``vqf/``, vendored) in the native library, behind the buffers
``core.attitude_filter.VqfAttitude`` fills — the ``vqf`` package's place where it has no wheel (aarch64)."""

from __future__ import annotations

import ctypes

from imuedge.core.errors import ConfigError

Quaternion = ctypes.c_double * 4
Vector = ctypes.c_double * 3


class NativeVqf:
    """``core.attitude_filter.PackageVqf``'s interface on one C++ VQF object: ctypes buffers, one call a sample."""

    def __init__(self, lib: ctypes.CDLL, settings):
        self._lib = lib
        self._mag_reference = settings.mag_reference
        self._handle = lib.ie_vqf_new(float(settings.sample_time_s), float(settings.mag_sample_time_s),
                                      int(settings.bias_estimation), int(settings.mag_dist_rejection))
        if not self._handle:
            raise ConfigError("estimator.attitude.filter: VQF could not be made in the native library (out of memory)")
        self.gyr, self.acc, self.mag, self.quat = Vector(), Vector(), Vector(), Quaternion(1.0, 0.0, 0.0, 0.0)
        self._q0 = Quaternion()
        self._update = lib.ie_vqf_update

    def reset(self, q0) -> None:
        if q0 is None:
            self._lib.ie_vqf_reset(self._handle, None)
        else:
            for i in range(4):
                self._q0[i] = float(q0[i])
            self._lib.ie_vqf_reset(self._handle, self._q0)
        if self._mag_reference is not None:
            self._lib.ie_vqf_set_mag_ref(self._handle, *self._mag_reference)

    def step(self, nine_d: bool) -> bool:
        return bool(self._update(self._handle, self.gyr, self.acc, self.mag, 1 if nine_d else 0, self.quat))

    def __del__(self):
        handle, self._handle = getattr(self, "_handle", None), None
        if handle:
            self._lib.ie_vqf_free(handle)


def native_vqf_backend(lib: ctypes.CDLL):
    """The ``vqf_backend`` of ``core.attitude_filter.make_attitude_filter`` on ``lib``."""

    def make(settings) -> NativeVqf:
        return NativeVqf(lib, settings)

    return make
