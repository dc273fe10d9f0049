// A C interface to VQF's C++ (vqf/vqf.cpp, vendored) for ctypes: the runtime's attitude stage on the vehicle,
// where the `vqf` Python package has no aarch64 wheel. One VQF object per handle; no allocation after ie_vqf_new.
#include <cmath>
#include <new>

#include "vqf/vqf.hpp"

#define IE_EXPORT extern "C" __attribute__((visibility("default")))

// mag_sample_time_s: the magnetometer's (its readings may come at a fraction of the gyro's samples)
IE_EXPORT void *ie_vqf_new(double sample_time_s, double mag_sample_time_s, int bias_estimation, int mag_dist_rejection) {
    VQFParams params;
    params.motionBiasEstEnabled = bias_estimation != 0;
    params.restBiasEstEnabled = bias_estimation != 0;
    params.magDistRejectionEnabled = mag_dist_rejection != 0;
    return new (std::nothrow) VQF(params, sample_time_s, -1.0, mag_sample_time_s);
}

// The site's field (norm in the magnetometer's unit, dip in rad, positive down): VQF's disturbance detection
// starts from it instead of learning it, which needs the vehicle to turn at 20 °/s or more.
IE_EXPORT void ie_vqf_set_mag_ref(void *handle, double norm, double dip_rad) {
    static_cast<VQF *>(handle)->setMagRef(norm, dip_rad);
}

IE_EXPORT void ie_vqf_free(void *handle) { delete static_cast<VQF *>(handle); }

// Fresh state; started from q0 (w, x, y, z) where given: VQF's 6D attitude is accQuat ⊗ gyrQuat, accQuat
// starting at identity, so gyrQuat = q0 starts it there.
IE_EXPORT void ie_vqf_reset(void *handle, const double *q0) {
    VQF *vqf = static_cast<VQF *>(handle);
    vqf->resetState();
    if (q0 != nullptr) {
        VQFState state = vqf->getState();
        for (int i = 0; i < 4; i++) state.gyrQuat[i] = q0[i];
        vqf->setState(state);
    }
}

// One sample: gyro (rad/s) and accelerometer (m/s²), and the magnetometer (any unit) when mag is not null and
// finite (a magnetometer slower than the gyro has no new reading at most samples). q_out: the 6D attitude, or
// the 9D one when nine_d. Returns 1 where VQF holds the magnetometer disturbed (its rejection is on), else 0.
IE_EXPORT int ie_vqf_update(void *handle, const double *gyr_rad_s, const double *acc_m_s2, const double *mag,
                            int nine_d, double *q_out) {
    VQF *vqf = static_cast<VQF *>(handle);
    vqf->updateGyr(gyr_rad_s);
    vqf->updateAcc(acc_m_s2);
    if (mag != nullptr && std::isfinite(mag[0]) && std::isfinite(mag[1]) && std::isfinite(mag[2])) {
        vqf->updateMag(mag);
    }
    if (nine_d) {
        vqf->getQuat9D(q_out);
    } else {
        vqf->getQuat6D(q_out);
    }
    return vqf->getMagDistDetected() ? 1 : 0;
}
