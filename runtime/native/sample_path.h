/* The slcan path's event (sample_path.c), for the compiled loop that takes its samples (sample_loop.c). */
#ifndef IMUEDGE_SAMPLE_PATH_H
#define IMUEDGE_SAMPLE_PATH_H

#include <stdint.h>

/* events: what ie_rx_next returns */
enum { IE_NEED_BYTES = 0, IE_SAMPLE = 1, IE_DVL = 2, IE_FAULT = 3, IE_LINE = 4, IE_MALFORMED = 5, IE_IGNORED_OUTPUT = 6,
       IE_MAG = 7, IE_J1939_SAMPLE = 8 };

/* The CAN log's frame record (runtime/can_log_stream.py's RECORD, field for field): every frame in and out, stamped
 * with the wall clock, as python-can's bus stamps what it receives; Python hands them to the log's writer. */
#define IE_LOG_RECORDS 1024
enum { IE_LOG_RX = 1, IE_LOG_EXTENDED = 2, IE_LOG_REMOTE = 4, IE_LOG_FD = 8, IE_LOG_BITRATE_SWITCH = 16 };
typedef struct {
    double timestamp_s;
    uint32_t frame_id;
    uint8_t length, flags, pad[2];
    uint8_t data[64];
} ie_log_record;

/* the event's fields: read by Python after each ie_rx_next */
typedef struct {
    int32_t frames_in;      /* frames that reached the decoder since Python last took the count (it zeroes it) */
    int32_t fault, frame_id, dlc, counter;
    int32_t saturated;      /* IE_SAMPLE: a value within one bit of the DBC's limit */
    int32_t valid;          /* IE_DVL */
    int32_t line_length;    /* IE_LINE, IE_MALFORMED: the line is in ie_rx.line */
    double clock_s;         /* IE_SAMPLE: the sensor clock (J1939 sends none: IE_J1939_SAMPLE has no counter or clock) */
    double gyr_rad_s[3], acc_m_s2[3];  /* IE_SAMPLE, IE_J1939_SAMPLE (body axes, signs applied); IE_DVL: velocity in
                                        * gyr_rad_s; IE_MAG: the reading (µT) */
    int32_t log_used;       /* CAN log records waiting (Python takes them and zeroes it) */
    int32_t log_dropped;    /* records that found the log full since Python last took the count (it zeroes it) */
} ie_event;

typedef struct ie_path ie_path;

__attribute__((visibility("default"))) int ie_rx_next(ie_path *p);
__attribute__((visibility("default"))) int ie_rx_read_fd(ie_path *p, int fd);
__attribute__((visibility("default"))) int ie_encode_outputs(ie_path *p, int counter, double r0, double r1, double r2,
                                                             double qw, double qx, double qy, double qz, int has_position,
                                                             double p0, double p1, double p2);

#endif
