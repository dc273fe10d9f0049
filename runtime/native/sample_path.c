/* The slcan side of the compiled per-sample path: slcan lines in → the project's IMU frames decoded and paired →
 * one event per sample; one sample's outputs → the slcan lines that carry them. (The model step is ort_step.c,
 * the estimator's steps estimator_lane.c and strapdown.c, MAVLink mavlink_path.c.)
 *
 * Plain C with no Python API (loaded with ctypes): one file that a C compiler for the vehicle builds, for any
 * Python version. Every rule here is the pure-Python path's (runtime/fast_slcan.py, runtime/imu_decoders.py,
 * core/protocol/signal_packer.py), which stays the reference: the tests stream the same bytes through both and require the same wire bytes, counts and recordings. Built with -ffp-contract=off, so
 * no multiply-add is fused and every double is the one Python computes.
 *
 * With protocol j1939 it also decodes SAE J1939 ARI and ACCS (extended frames, any source address) and pairs them as
 * the Python decoder does, one pending half for both protocols.
 *
 * What it does not decode (other extended frames, remote frames, an adapter's responses) it hands back as a line, for
 * python-can's parser and the Python decoder, as before.
 */
#include <math.h>
#include <stddef.h>
#include <time.h>
#include <stdint.h>
#include <string.h>

#include "rx_buffer.h"
#include "sample_path.h"

#define IE_API __attribute__((visibility("default")))
#define IE_ABI_VERSION 10

#define RX_BYTES 8192
#define MAX_LINE_BYTES 256  /* fast_slcan.MAX_LINE_BYTES */
#define MAX_FIELDS 8

/* faults an IE_FAULT event carries (the Python side names them as runtime/health.py does) */
enum { IE_UNKNOWN_ID = 1, IE_BAD_DLC = 2, IE_MISSING_ACCEL = 3, IE_MISSING_GYRO = 4, IE_ARI_NOT_AVAILABLE = 5,
       IE_ARI_WITHOUT_ACCS = 6, IE_ACCS_WITHOUT_ARI = 7, IE_ACCS_NOT_AVAILABLE = 8 };
/* frame kinds by standard id */
enum { KIND_NONE = 0, KIND_GYRO, KIND_ACCEL, KIND_DVL, KIND_OUTPUT, KIND_MAG };
/* signal packers: the decoded ones and the encoded three */
enum { P_GYRO = 0, P_ACCEL, P_DVL, P_RATE, P_ATTITUDE, P_POSITION, P_MAG, P_ARI, P_ACCS, N_PACKERS };
/* the pending half: none, a gyro half's counter (>= 0), or an ARI (CanImuDecoder._pending_gyro True) */
enum { PENDING_NONE = -1, PENDING_ARI = -2 };
#define DEG_TO_RAD (3.141592653589793 / 180.0)  /* numpy's deg2rad: x · (π / 180) */
#define J1939_ID_MASK 0x1FFFFFFFu

typedef struct {
    int32_t start, length, is_signed;
    double scale, offset;
} ie_field;

typedef struct {
    int32_t frame_id, n_bytes, n_fields;
    ie_field fields[MAX_FIELDS];
} ie_packer;

struct ie_path {
    ie_packer packers[N_PACKERS];
    int32_t output_ids[4];
    double gyro_saturation_rad_s, accel_saturation_m_s2;
    double gyro_limit_rad_s, quat_low, quat_high, position_low_m, position_high_m;
    int32_t counter_modulo;
    /* protocol j1939 (ie_set_j1939): ARI and ACCS by PGN, their signals to the body axes */
    int32_t j1939, pgn_ari, pgn_accs;
    int32_t gyro_axis[3], accel_axis[3];  /* the ARI / ACCS signal of each body axis */
    double gyro_sign[3], accel_sign[3];
    double rate_invalid_deg_s, accel_invalid_m_s2;  /* J1939-71's reserved / error / not-available values start here */
    /* pairing state (CanImuDecoder._pending_gyro) */
    int32_t pending_counter;  /* PENDING_NONE, PENDING_ARI or the gyro half's counter */
    double pending_gyr[3];
    /* the receive buffer (FastSlcanBus._buffer) */
    size_t used;
    uint8_t buffer[RX_BYTES];
    uint8_t line[RX_BYTES];  /* a line handed back to Python (ie_line_offset) */
    ie_event event;
    char out[256];  /* one sample's output lines: 3 × "t2018<16 hex>\r" */
    int32_t logging;  /* log.can_log set: every frame in and out goes into log[] */
    ie_log_record log[IE_LOG_RECORDS];
};

IE_API int ie_abi_version(void) { return IE_ABI_VERSION; }
IE_API size_t ie_path_size(void) { return sizeof(ie_path); }
IE_API size_t ie_event_offset(void) { return offsetof(ie_path, event); }
IE_API size_t ie_line_offset(void) { return offsetof(ie_path, line); }
IE_API size_t ie_out_offset(void) { return offsetof(ie_path, out); }
IE_API size_t ie_log_offset(void) { return offsetof(ie_path, log); }
IE_API size_t ie_log_record_size(void) { return sizeof(ie_log_record); }
IE_API void ie_set_logging(ie_path *p, int on) { p->logging = on; }

IE_API void ie_path_init(ie_path *p) {
    memset(p, 0, sizeof *p);
    p->pending_counter = PENDING_NONE;
}

/* protocol j1939: ARI (PGN pgn_ari) and ACCS (pgn_accs), whose packers are P_ARI and P_ACCS, decoded here; each body
 * axis takes the signal *_axis names (its index in the packer) times its sign. */
IE_API void ie_set_j1939(ie_path *p, int pgn_ari, int pgn_accs, const int32_t *gyro_axis, const double *gyro_sign,
                         const int32_t *accel_axis, const double *accel_sign, double rate_invalid_deg_s,
                         double accel_invalid_m_s2) {
    p->j1939 = 1;
    p->pgn_ari = pgn_ari;
    p->pgn_accs = pgn_accs;
    for (int i = 0; i < 3; i++) {
        p->gyro_axis[i] = gyro_axis[i];
        p->accel_axis[i] = accel_axis[i];
        p->gyro_sign[i] = gyro_sign[i];
        p->accel_sign[i] = accel_sign[i];
    }
    p->rate_invalid_deg_s = rate_invalid_deg_s;
    p->accel_invalid_m_s2 = accel_invalid_m_s2;
}

IE_API void ie_set_packer(ie_path *p, int which, int frame_id, int n_bytes, int n_fields, const int32_t *starts,
                          const int32_t *lengths, const int32_t *is_signed, const double *scales, const double *offsets) {
    ie_packer *k = &p->packers[which];
    k->frame_id = frame_id;
    k->n_bytes = n_bytes;
    k->n_fields = n_fields;
    for (int i = 0; i < n_fields && i < MAX_FIELDS; i++) {
        k->fields[i] = (ie_field){starts[i], lengths[i], is_signed[i], scales[i], offsets[i]};
    }
}

IE_API void ie_set_limits(ie_path *p, const int32_t *output_ids, int counter_modulo, double gyro_saturation_rad_s,
                          double accel_saturation_m_s2, double gyro_limit_rad_s, double quat_low, double quat_high,
                          double position_low_m, double position_high_m) {
    memcpy(p->output_ids, output_ids, sizeof p->output_ids);
    p->counter_modulo = counter_modulo;
    p->gyro_saturation_rad_s = gyro_saturation_rad_s;
    p->accel_saturation_m_s2 = accel_saturation_m_s2;
    p->gyro_limit_rad_s = gyro_limit_rad_s;
    p->quat_low = quat_low;
    p->quat_high = quat_high;
    p->position_low_m = position_low_m;
    p->position_high_m = position_high_m;
}

IE_API void ie_reset_pairing(ie_path *p) { p->pending_counter = PENDING_NONE; }

/* ---- the CAN log ------------------------------------------------------------------------------------------------ */

static double wall_clock_s(void) {
    struct timespec t;
    clock_gettime(CLOCK_REALTIME, &t);  /* time.time's */
    return (double)t.tv_sec + (double)t.tv_nsec * 1e-9;
}

/* One frame into the log (a full log counts it as dropped: Python hands the log over long before that). */
IE_API void ie_log_frame(ie_path *p, double timestamp_s, int frame_id, int length, int flags, const uint8_t *data) {
    ie_event *e = &p->event;
    if (e->log_used >= IE_LOG_RECORDS) {
        e->log_dropped++;
        return;
    }
    if (length < 0) length = 0;
    if (length > (int)sizeof p->log[0].data) length = (int)sizeof p->log[0].data;  /* CAN FD's 64 at most */
    ie_log_record *r = &p->log[e->log_used++];
    r->timestamp_s = timestamp_s;
    r->frame_id = (uint32_t)frame_id;
    r->length = (uint8_t)length;
    r->flags = (uint8_t)flags;
    r->pad[0] = r->pad[1] = 0;
    memset(r->data, 0, sizeof r->data);
    if (!(flags & IE_LOG_REMOTE)) memcpy(r->data, data, (size_t)length);
}

/* ---- the receive buffer ------------------------------------------------------------------------------------- */

/* Bytes read elsewhere (what python-can read while opening the port) put in front of what comes next. */
IE_API int ie_rx_push(ie_path *p, const uint8_t *data, size_t n) { return rx_push(p->buffer, &p->used, RX_BYTES, data, n); }

/* One read of what waits on the descriptor (rx_read_fd); a run without a terminator is cut by ie_rx_next, so lines
 * are bounded and there is room. */
IE_API int ie_rx_read_fd(ie_path *p, int fd) { return rx_read_fd(p->buffer, &p->used, RX_BYTES, fd); }

/* A reopened port starts with an empty buffer (the pairing state stays: it is the decoder's, as in Python). */
IE_API void ie_rx_clear(ie_path *p) { p->used = 0; }

IE_API int ie_rx_has_line(const ie_path *p) {
    return memchr(p->buffer, '\r', p->used) != NULL || memchr(p->buffer, '\a', p->used) != NULL;
}

static int hex_value(uint8_t c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    return -1;
}

static int all_hex(const uint8_t *s, size_t n) {
    for (size_t i = 0; i < n; i++)
        if (hex_value(s[i]) < 0) return 0;
    return 1;
}

static const int FD_BYTES[16] = {0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64};

/* fast_slcan.well_formed_frame_line, for a line whose first byte starts a frame; n includes the '\r' */
static int well_formed_frame_line(const uint8_t *s, size_t n) {
    if (n < 2 || s[n - 1] != '\r') return 0;
    uint8_t c = s[0];
    size_t id_digits = (c == 't' || c == 'r' || c == 'd' || c == 'b') ? 3 : 8;
    if (n < 1 + id_digits + 2 || !all_hex(s + 1, id_digits)) return 0;
    uint8_t code = s[1 + id_digits];
    const uint8_t *data = s + 2 + id_digits;
    size_t data_digits = n - 3 - id_digits;
    if (c == 'r' || c == 'R') return code >= '0' && code <= '8' && data_digits == 0;
    if (!all_hex(data, data_digits)) return 0;
    if (c == 't' || c == 'T' || c == 'x') return code >= '0' && code <= '8' && data_digits == 2u * (code - '0');
    int fd_code = hex_value(code);
    return fd_code >= 0 && data_digits == 2u * FD_BYTES[fd_code];
}

static int is_frame_start(uint8_t c) { return c && strchr("tTxrRdDbB", c) != NULL; }
static int is_response_start(uint8_t c) { return c && strchr("\r\azZFVvN", c) != NULL; }

/* ---- signals ------------------------------------------------------------------------------------------------- */

static uint64_t little_endian_word(const uint8_t *data, int n_bytes) {
    uint64_t word = 0;
    for (int i = n_bytes - 1; i >= 0; i--) word = (word << 8) | data[i];
    return word;
}

/* SignalPacker.decode: raw · scale + offset, two's complement for signed signals */
static void unpack(const ie_packer *k, const uint8_t *data, double *values) {
    uint64_t word = little_endian_word(data, k->n_bytes);
    for (int i = 0; i < k->n_fields; i++) {
        const ie_field *f = &k->fields[i];
        uint64_t mask = f->length >= 64 ? ~0ULL : ((1ULL << f->length) - 1);
        int64_t raw = (int64_t)((word >> f->start) & mask);
        if (f->is_signed && (raw >> (f->length - 1)) & 1) raw -= (int64_t)1 << f->length;
        values[i] = (double)raw * f->scale + f->offset;
    }
}

/* SignalPacker.encode: round((value − offset) / scale), half to even as Python's round; -1 for a NaN (Python's
 * round raises there: the send is counted as failed, never sent wrong) */
static int pack(const ie_packer *k, const double *values, uint8_t *data) {
    uint64_t word = 0;
    for (int i = 0; i < k->n_fields; i++) {
        const ie_field *f = &k->fields[i];
        double scaled = (values[i] - f->offset) / f->scale;
        if (isnan(scaled) || isinf(scaled)) return -1;
        uint64_t mask = f->length >= 64 ? ~0ULL : ((1ULL << f->length) - 1);
        word |= ((uint64_t)(int64_t)nearbyint(scaled) & mask) << f->start;
    }
    for (int i = 0; i < k->n_bytes; i++) data[i] = (uint8_t)(word >> (8 * i));
    return 0;
}

/* ---- decode (CanImuDecoder, protocol imuedge) ---------------------------------------------------------------- */

static int kind_of(const ie_path *p, int32_t frame_id) {
    for (int i = 0; i < 4; i++)
        if (p->output_ids[i] == frame_id) return KIND_OUTPUT;
    if (frame_id == p->packers[P_GYRO].frame_id) return KIND_GYRO;
    if (frame_id == p->packers[P_ACCEL].frame_id) return KIND_ACCEL;
    if (frame_id == p->packers[P_DVL].frame_id) return KIND_DVL;
    if (frame_id == p->packers[P_MAG].frame_id) return KIND_MAG;
    return KIND_NONE;
}

static int fault(ie_event *e, int code) {
    e->fault = code;
    return IE_FAULT;
}

/* One standard data frame (classic or FD): the event it makes, or IE_NEED_BYTES for a gyro half. */
static int on_frame(ie_path *p, int32_t frame_id, const uint8_t *data, int n_bytes) {
    ie_event *e = &p->event;
    e->frames_in++;
    e->frame_id = frame_id;
    e->dlc = n_bytes;
    int kind = kind_of(p, frame_id);
    if (kind == KIND_NONE) return fault(e, IE_UNKNOWN_ID);
    if (kind == KIND_OUTPUT) return IE_IGNORED_OUTPUT;
    const ie_packer *k = &p->packers[kind == KIND_GYRO ? P_GYRO : kind == KIND_ACCEL ? P_ACCEL
                                     : kind == KIND_MAG ? P_MAG : P_DVL];
    if (n_bytes != k->n_bytes) return fault(e, IE_BAD_DLC);
    double s[MAX_FIELDS];
    unpack(k, data, s);
    if (kind == KIND_GYRO) {  /* counter, gyr_x, gyr_y, gyr_z */
        int missing = p->pending_counter != PENDING_NONE;
        e->counter = p->pending_counter;
        p->pending_counter = (int32_t)s[0];
        memcpy(p->pending_gyr, s + 1, sizeof p->pending_gyr);
        return missing ? fault(e, IE_MISSING_ACCEL) : IE_NEED_BYTES;
    }
    if (kind == KIND_MAG) {  /* counter, mag_x, mag_y, mag_z */
        e->counter = (int32_t)s[0];
        memcpy(e->gyr_rad_s, s + 1, 3 * sizeof(double));
        return IE_MAG;
    }
    if (kind == KIND_DVL) {  /* counter, valid, vel_x, vel_y, vel_z, altitude */
        e->valid = s[1] != 0.0;
        memcpy(e->gyr_rad_s, s + 2, 3 * sizeof(double));
        return IE_DVL;
    }
    /* accel: counter, acc_x, acc_y, acc_z, sample_time */
    int32_t counter = (int32_t)s[0];
    e->counter = counter;
    if (p->pending_counter != counter) {
        p->pending_counter = PENDING_NONE;
        return fault(e, IE_MISSING_GYRO);
    }
    p->pending_counter = PENDING_NONE;
    memcpy(e->gyr_rad_s, p->pending_gyr, sizeof p->pending_gyr);
    memcpy(e->acc_m_s2, s + 1, 3 * sizeof(double));
    e->clock_s = s[4] / 1000.0;
    const double *g = e->gyr_rad_s, *a = e->acc_m_s2;
    e->saturated = fabs(g[0]) >= p->gyro_saturation_rad_s || fabs(g[1]) >= p->gyro_saturation_rad_s
                   || fabs(g[2]) >= p->gyro_saturation_rad_s || fabs(a[0]) >= p->accel_saturation_m_s2
                   || fabs(a[1]) >= p->accel_saturation_m_s2 || fabs(a[2]) >= p->accel_saturation_m_s2;
    return IE_SAMPLE;
}

/* ---- decode (CanImuDecoder, protocol j1939) ------------------------------------------------------------------ */

/* cantools.j1939.pgn_from_frame_id: PDU1 (PF < 240) drops the destination, PDU2 keeps its group extension */
static uint32_t j1939_pgn(uint32_t frame_id) {
    uint32_t id = frame_id & J1939_ID_MASK, pgn = (id >> 8) & 0x3FFFF;
    return ((id >> 16) & 0xFF) < 240 ? pgn & ~0xFFu : pgn;
}

static int is_j1939_imu(const ie_path *p, uint32_t frame_id) {
    uint32_t pgn = j1939_pgn(frame_id);
    return pgn == (uint32_t)p->pgn_ari || pgn == (uint32_t)p->pgn_accs;
}

static int any_at_least(const double *v, double limit) { return v[0] >= limit || v[1] >= limit || v[2] >= limit; }

/* One ARI or ACCS (CanImuDecoder._on_j1939): the event it makes, or IE_NEED_BYTES for an ARI. */
static int on_j1939_frame(ie_path *p, uint32_t frame_id, const uint8_t *data, int n_bytes) {
    ie_event *e = &p->event;
    e->frames_in++;
    e->frame_id = (int32_t)frame_id;
    e->dlc = n_bytes;
    int ari = j1939_pgn(frame_id) == (uint32_t)p->pgn_ari;
    const ie_packer *k = &p->packers[ari ? P_ARI : P_ACCS];
    if (n_bytes != k->n_bytes) return fault(e, IE_BAD_DLC);
    double s[MAX_FIELDS], v[3];
    unpack(k, data, s);
    const int32_t *axis = ari ? p->gyro_axis : p->accel_axis;
    for (int i = 0; i < 3; i++) v[i] = s[axis[i]];
    if (ari) {
        if (any_at_least(v, p->rate_invalid_deg_s)) {
            p->pending_counter = PENDING_NONE;
            return fault(e, IE_ARI_NOT_AVAILABLE);
        }
        int missing = p->pending_counter != PENDING_NONE;
        for (int i = 0; i < 3; i++) p->pending_gyr[i] = v[i] * DEG_TO_RAD * p->gyro_sign[i];
        p->pending_counter = PENDING_ARI;
        return missing ? fault(e, IE_ARI_WITHOUT_ACCS) : IE_NEED_BYTES;
    }
    int pending = p->pending_counter != PENDING_NONE;
    if (!pending || any_at_least(v, p->accel_invalid_m_s2)) {
        p->pending_counter = PENDING_NONE;
        return fault(e, pending ? IE_ACCS_NOT_AVAILABLE : IE_ACCS_WITHOUT_ARI);
    }
    /* whatever half waits (an ARI, or an IMU_GYRO on a bus with both) is this sample's, as in Python */
    p->pending_counter = PENDING_NONE;
    memcpy(e->gyr_rad_s, p->pending_gyr, sizeof p->pending_gyr);
    for (int i = 0; i < 3; i++) e->acc_m_s2[i] = v[i] * p->accel_sign[i];
    return IE_J1939_SAMPLE;
}

static uint32_t hex_word(const uint8_t *s, int digits) {
    uint32_t word = 0;
    for (int i = 0; i < digits; i++) word = (word << 4) | (uint32_t)hex_value(s[i]);
    return word;
}

/* An extended data line ('T', CANDapter's 'x', FD 'D' and 'B'): an ARI or ACCS with protocol j1939, or -1 (for
 * Python: any other extended frame, and every one with protocol imuedge). */
static int decode_extended_line(ie_path *p, const uint8_t *s) {
    uint8_t c = s[0];
    if (!p->j1939 || (c != 'T' && c != 'x' && c != 'D' && c != 'B')) return -1;
    uint32_t frame_id = hex_word(s + 1, 8);
    if (!is_j1939_imu(p, frame_id)) return -1;
    int fd = c == 'D' || c == 'B';
    int n_bytes = fd ? FD_BYTES[hex_value(s[9])] : s[9] - '0';
    uint8_t data[64];
    for (int i = 0; i < n_bytes; i++) data[i] = (uint8_t)((hex_value(s[10 + 2 * i]) << 4) | hex_value(s[11 + 2 * i]));
    if (p->logging)
        ie_log_frame(p, wall_clock_s(), (int)frame_id, n_bytes,
                     IE_LOG_RX | IE_LOG_EXTENDED | (fd ? IE_LOG_FD : 0) | (c == 'B' ? IE_LOG_BITRATE_SWITCH : 0), data);
    return on_j1939_frame(p, frame_id, data, n_bytes);
}

static int decode_line(ie_path *p, const uint8_t *s) {
    uint8_t c = s[0];
    if (c != 't' && c != 'd' && c != 'b') return decode_extended_line(p, s);  /* not a standard data frame */
    int32_t frame_id = (hex_value(s[1]) << 8) | (hex_value(s[2]) << 4) | hex_value(s[3]);
    int n_bytes = c == 't' ? s[4] - '0' : FD_BYTES[hex_value(s[4])];
    uint8_t data[64];
    for (int i = 0; i < n_bytes; i++) data[i] = (uint8_t)((hex_value(s[5 + 2 * i]) << 4) | hex_value(s[6 + 2 * i]));
    if (p->logging)  /* as python-can's message of the line: 'd' FD, 'b' FD with the bit-rate switch */
        ie_log_frame(p, wall_clock_s(), frame_id, n_bytes,
                     IE_LOG_RX | (c == 't' ? 0 : IE_LOG_FD) | (c == 'b' ? IE_LOG_BITRATE_SWITCH : 0), data);
    return on_frame(p, frame_id, data, n_bytes);
}

static void take(ie_path *p, size_t n) {
    memmove(p->buffer, p->buffer + n, p->used - n);
    p->used -= n;
}

static int hand_back_line(ie_path *p, const uint8_t *s, size_t n, int event) {
    memcpy(p->line, s, n);
    p->event.line_length = (int32_t)n;
    return event;
}

/* The next event from the buffer (FastSlcanBus._take_line, then the decoder): IE_NEED_BYTES when no complete line
 * that makes one is left. */
IE_API int ie_rx_next(ie_path *p) {
    for (;;) {
        uint8_t *cr = memchr(p->buffer, '\r', p->used);
        size_t limit = cr ? (size_t)(cr - p->buffer) : p->used;
        uint8_t *bell = memchr(p->buffer, '\a', limit);
        uint8_t *end = bell ? bell : cr;
        if (!end) {
            if (p->used > MAX_LINE_BYTES) {  /* a run with no terminator: cut, its first 40 bytes reported */
                size_t n = 40;
                hand_back_line(p, p->buffer, n, IE_MALFORMED);
                p->used = 0;
                return IE_MALFORMED;
            }
            return IE_NEED_BYTES;
        }
        size_t n = (size_t)(end - p->buffer) + 1;
        const uint8_t *line = p->buffer;
        uint8_t c = line[0];
        int frame = is_frame_start(c);
        int event;
        if ((!frame && !is_response_start(c)) || (frame && (n > MAX_LINE_BYTES || !well_formed_frame_line(line, n))))
            event = hand_back_line(p, line, n, IE_MALFORMED);
        else if (!frame || (event = decode_line(p, line)) < 0)
            event = hand_back_line(p, line, n, IE_LINE);
        take(p, n);
        if (event != IE_NEED_BYTES) return event;
    }
}

/* ---- encode (CanCodec.output_payloads + slcan_data_line) ----------------------------------------------------- */

static double clip(double x, double low, double high) {
    double y = low > x ? low : x;  /* Python's min(max(x, low), high), NaN kept */
    return high < y ? high : y;
}

static char *slcan_line(char *out, int frame_id, const uint8_t *data, int n) {
    static const char HEX[] = "0123456789ABCDEF";
    *out++ = 't';
    *out++ = HEX[(frame_id >> 8) & 0xF];
    *out++ = HEX[(frame_id >> 4) & 0xF];
    *out++ = HEX[frame_id & 0xF];
    *out++ = (char)('0' + n);
    for (int i = 0; i < n; i++) {
        *out++ = HEX[data[i] >> 4];
        *out++ = HEX[data[i] & 0xF];
    }
    *out++ = '\r';
    return out;
}

/* The rate, attitude and (has_position) position frames of one sample as slcan lines in p->out: their length,
 * or -1 where a value is NaN. */
IE_API int ie_encode_outputs(ie_path *p, int counter, double r0, double r1, double r2, double qw, double qx, double qy,
                             double qz, int has_position, double p0, double p1, double p2) {
    int modulo = p->counter_modulo;
    double c = (double)(((counter % modulo) + modulo) % modulo);
    double lim = p->gyro_limit_rad_s;
    double rate[4] = {c, clip(r0, -lim, lim), clip(r1, -lim, lim), clip(r2, -lim, lim)};
    double quat[4] = {clip(qw, p->quat_low, p->quat_high), clip(qx, p->quat_low, p->quat_high),
                      clip(qy, p->quat_low, p->quat_high), clip(qz, p->quat_low, p->quat_high)};
    const ie_packer *k_rate = &p->packers[P_RATE], *k_att = &p->packers[P_ATTITUDE], *k_pos = &p->packers[P_POSITION];
    uint8_t d_rate[8], d_att[8], d_pos[8];
    char *out = p->out;
    if (pack(k_rate, rate, d_rate)) return -1;
    out = slcan_line(out, k_rate->frame_id, d_rate, k_rate->n_bytes);
    if (pack(k_att, quat, d_att)) return -1;
    out = slcan_line(out, k_att->frame_id, d_att, k_att->n_bytes);
    if (has_position) {
        double lo = p->position_low_m, hi = p->position_high_m;
        double position[4] = {c, clip(p0, lo, hi), clip(p1, lo, hi), clip(p2, lo, hi)};
        if (pack(k_pos, position, d_pos)) return -1;
        out = slcan_line(out, k_pos->frame_id, d_pos, k_pos->n_bytes);
    }
    if (p->logging) {  /* our frames out, stamped when they go (CanLink._send), once all three are packed */
        double sent_s = wall_clock_s();
        ie_log_frame(p, sent_s, k_rate->frame_id, k_rate->n_bytes, 0, d_rate);
        ie_log_frame(p, sent_s, k_att->frame_id, k_att->n_bytes, 0, d_att);
        if (has_position) ie_log_frame(p, sent_s, k_pos->frame_id, k_pos->n_bytes, 0, d_pos);
    }
    return (int)(out - p->out);
}
