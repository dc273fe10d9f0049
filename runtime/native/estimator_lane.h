/* The estimator's compiled steps for a live sample (estimator_lane.c), for the compiled loop that calls them
 * (sample_loop.c). */
#ifndef IMUEDGE_ESTIMATOR_LANE_H
#define IMUEDGE_ESTIMATOR_LANE_H

#include <stdint.h>

#include "ort_step.h"

#define LANE_MAX_OUTPUTS 8

enum { LANE_INTEGRATE = 0, LANE_MAHONY = 1, LANE_VQF = 2 };
enum { LANE_NO_NAVIGATOR = 0, LANE_DVL = 1, LANE_DPI = 2 };
enum { LANE_STEP_OK = 0, LANE_STEP_FAILED = -1, LANE_STEP_NON_FINITE = 1 };

typedef struct {
    /* bound by Python: the addresses of the estimator's arrays (runtime/native/estimator_lane.py) */
    const double *gyr, *acc;                 /* the decoder's sample */
    const double *bias;                      /* state.gyro_bias_rad_s */
    double *model_in, *last_gyr, *last_acc, *rate, *quat;
    double *values;                          /* the live output's row: gyr_in, acc_in, rate, quat, position */
    ie_step *step;
    float *frame;                            /* the step's [1, 1, 6] input */
    const float *outputs[LANE_MAX_OUTPUTS];  /* every output of the step, [1, 1, width] */
    int32_t output_sizes[LANE_MAX_OUTPUTS];
    int32_t n_outputs;
    int32_t corrects_gyro;                   /* the first output is the corrected rate */
    int32_t attitude;                        /* LANE_INTEGRATE, LANE_MAHONY, LANE_VQF (6D) */
    int32_t navigator;                       /* LANE_NO_NAVIGATOR, LANE_DVL, LANE_DPI */
    double *mahony_integral;                 /* [3] */
    double mahony_kp, mahony_ki;
    void *vqf;                               /* VQF 6D: its object (vqf_bridge.cpp) */
    const double *dvl_velocity;              /* DVL: the body velocity */
    double *position;                        /* the navigator's position (world), NULL until one is known */
    double *dq, *dv, *dp;                    /* DPI: the window's preintegration */
    const double *acc_bias;                  /* DPI: the rest's specific-force bias */
    double preintegration_period_s;          /* DPI: the navigator's period */
    /* what the last calls took (ns), for the stage clock and the deadline */
    int64_t step_ns, checked_ns, attitude_ns;
} ie_lane;

__attribute__((visibility("default"))) int ie_lane_step(ie_lane *L, int binding);
__attribute__((visibility("default"))) void ie_lane_finish(ie_lane *L, int use_model, double dt_s);

#endif
