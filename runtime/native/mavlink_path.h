/* The MAVLink path's event (mavlink_path.c), for the compiled loop that takes its samples (sample_loop.c). */
#ifndef IMUEDGE_MAVLINK_PATH_H
#define IMUEDGE_MAVLINK_PATH_H

#include <stdint.h>

enum { MAV_NEED_BYTES = 0, MAV_HIGHRES_IMU = 1, MAV_UNIT = 2 };

/* the event's fields: read by Python after each ie_mav_next */
typedef struct {
    uint64_t time_usec;
    int32_t fields_updated, imu_id;
    int32_t unit_length;  /* MAV_UNIT: the unit is in ie_mav.unit */
    int32_t messages_out; /* ie_mav_encode_outputs: messages packed (the sequence number advances by it) */
    double values[9];     /* xgyro ygyro zgyro xacc yacc zacc xmag ymag zmag as sent (FRD; rad/s, m/s², gauss) */
} ie_mav_event;

typedef struct ie_mav ie_mav;

__attribute__((visibility("default"))) int ie_mav_next(ie_mav *m);
__attribute__((visibility("default"))) int ie_mav_rx_read_fd(ie_mav *m, int fd);
__attribute__((visibility("default"))) int ie_mav_encode_outputs(ie_mav *m, int seq, int64_t time_usec,
                                                                 const double *rate_flu_rad_s, const double *acc_flu_m_s2,
                                                                 const double *quat_enu_flu, int has_position,
                                                                 const double *position_enu_m);

#endif
