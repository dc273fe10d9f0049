/* The slcan path's event (sample_path.c), for the compiled loop that takes its samples (sample_loop.c). */
#ifndef IMUEDGE_SAMPLE_PATH_H
#define IMUEDGE_SAMPLE_PATH_H

#include <stdint.h>

/* events: what ie_rx_next returns */
enum { IE_NEED_BYTES = 0, IE_SAMPLE = 1, IE_DVL = 2, IE_FAULT = 3, IE_LINE = 4, IE_MALFORMED = 5, IE_IGNORED_OUTPUT = 6,
       IE_MAG = 7 };

/* the event's fields: read by Python after each ie_rx_next */
typedef struct {
    int32_t frames_in;      /* frames that reached the decoder since Python last took the count (it zeroes it) */
    int32_t fault, frame_id, dlc, counter;
    int32_t saturated;      /* IE_SAMPLE: a value within one bit of the DBC's limit */
    int32_t valid;          /* IE_DVL */
    int32_t line_length;    /* IE_LINE, IE_MALFORMED: the line is in ie_rx.line */
    double clock_s;         /* IE_SAMPLE: the sensor clock */
    double gyr_rad_s[3], acc_m_s2[3];  /* IE_SAMPLE; IE_DVL: velocity in gyr_rad_s; IE_MAG: the reading (µT) */
} ie_event;

typedef struct ie_path ie_path;

__attribute__((visibility("default"))) int ie_rx_next(ie_path *p);
__attribute__((visibility("default"))) int ie_rx_read_fd(ie_path *p, int fd);
__attribute__((visibility("default"))) int ie_encode_outputs(ie_path *p, int counter, double r0, double r1, double r2,
                                                             double qw, double qx, double qy, double qz, int has_position,
                                                             double p0, double p1, double p2);

#endif
