/* The estimator's steps for a live sample on the compiled path, in two C calls around the checks Python makes
 * (runtime/estimator.py stays the reference and decides every branch: which samples come here, what a failed,
 * non-finite or late step means, the health counts):
 *
 *   ie_lane_step:   the model input (the sample less the rest bias), the frame, the model step through
 *                   onnxruntime's C API (ort_step.c), the finite check of every output;
 *   ie_lane_finish: the rate out, DPI-LSTM's window preintegration, the output row, the DVL position and the
 *                   attitude stage (integrate, Mahony or VQF 6D).
 *
 * Everything is read from and written into the estimator's own arrays (numpy and ctypes buffers whose addresses
 * Python binds in the ie_lane struct), so the Python state is the state: a sample the lane does not cover (a
 * catch-up, a DPI window's end, VQF 9D, the first sample) runs the Python steps on the same arrays. Same operations
 * in the same order as the Python steps (built with -ffp-contract=off): every value is the one Python computes,
 * which the identical-recording tests check.
 */
#include <math.h>
#include <stdint.h>
#include <time.h>

#include "estimator_lane.h"
#include "strapdown.h"

#define IE_API __attribute__((visibility("default")))

/* vqf_bridge.cpp */
int ie_vqf_update(void *handle, const double *gyr_rad_s, const double *acc_m_s2, const double *mag, int nine_d,
                  double *q_out);

static int64_t now_ns(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);  /* time.perf_counter_ns's clock */
    return (int64_t)t.tv_sec * 1000000000 + t.tv_nsec;
}

/* Estimator._begin (the attitude known) and _step up to its checks: LANE_STEP_OK, LANE_STEP_FAILED (nothing
 * written but the model input and the frame: the caller keeps its state current) or LANE_STEP_NON_FINITE (the
 * run went through). step_ns: the run; checked_ns: the run and the finite check (the deadline's span). */
IE_API int ie_lane_step(ie_lane *L, int binding) {
    for (int i = 0; i < 3; i++) {
        L->model_in[i] = L->gyr[i] - L->bias[i];
        L->last_gyr[i] = L->gyr[i];
        L->last_acc[i] = L->acc[i];
    }
    int64_t started = now_ns();
    for (int i = 0; i < 3; i++) {
        L->frame[i] = (float)L->model_in[i];
        L->frame[3 + i] = (float)L->acc[i];
    }
    if (ie_step_run(L->step, binding) != 0) return LANE_STEP_FAILED;
    L->step_ns = now_ns() - started;
    int finite = 1;
    for (int k = 0; k < L->n_outputs && finite; k++) {  /* _all_finite: one sum per output, in order */
        double sum = 0.0;
        for (int i = 0; i < L->output_sizes[k]; i++) sum += (double)L->outputs[k][i];
        finite = isfinite(sum);
    }
    L->checked_ns = now_ns() - started;
    return finite ? LANE_STEP_OK : LANE_STEP_NON_FINITE;
}

/* Estimator._finish for a live sample (not a DPI window's last one): the rate (the model's where it corrects the
 * gyro and ``use_model``, else the calibrated gyro), the window's preintegration, the output row, then the DVL
 * position and the attitude stage moved on by dt_s. */
IE_API void ie_lane_finish(ie_lane *L, int use_model, double dt_s) {
    int64_t started = now_ns();
    for (int i = 0; i < 3; i++) L->rate[i] = use_model && L->corrects_gyro ? (double)L->outputs[0][i] : L->model_in[i];
    if (L->navigator == LANE_DPI) {
        const double *g = L->model_in, *a = L->last_acc, *b = L->acc_bias;
        ie_preintegrate(L->dq, L->dv, L->dp, g[0], g[1], g[2], a[0] - b[0], a[1] - b[1], a[2] - b[2],
                        L->preintegration_period_s);
    }
    int64_t emitted = now_ns();
    double *v = L->values;
    for (int i = 0; i < 3; i++) v[i] = L->last_gyr[i], v[3 + i] = L->last_acc[i], v[6 + i] = L->rate[i];
    for (int i = 0; i < 4; i++) v[9 + i] = L->quat[i];
    if (L->position != NULL)
        for (int i = 0; i < 3; i++) v[13 + i] = L->position[i];
    int64_t advancing = now_ns();
    if (L->navigator == LANE_DVL && L->position != NULL) {  /* DvlNavigator.advance, with the attitude at this sample */
        double d[3];
        ie_rotate(L->quat, L->dvl_velocity[0], L->dvl_velocity[1], L->dvl_velocity[2], d);
        for (int i = 0; i < 3; i++) L->position[i] += d[i] * dt_s;
    }
    const double *r = L->rate, *a = L->last_acc;
    if (L->attitude == LANE_MAHONY)
        ie_mahony_update(L->quat, L->mahony_integral, L->mahony_kp, L->mahony_ki, r[0], r[1], r[2], a[0], a[1], a[2], dt_s);
    else if (L->attitude == LANE_VQF)  /* 6D: no magnetometer, VQF's own sample time */
        ie_vqf_update(L->vqf, r, a, NULL, 0, L->quat);
    else
        ie_integrate_attitude(L->quat, r[0], r[1], r[2], dt_s);
    L->attitude_ns = (emitted - started) + (now_ns() - advancing);
}
