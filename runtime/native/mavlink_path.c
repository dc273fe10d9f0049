/* The per-sample path of MAVLink 2, compiled: the port's bytes framed as pymavlink frames them, HIGHRES_IMU checked
 * (CRC with its CRC_EXTRA) and unpacked; one sample's outputs (HIGHRES_IMU with the corrected rate,
 * ATTITUDE_QUATERNION, LOCAL_POSITION_NED) packed as pymavlink packs them.
 *
 * Every rule is pymavlink 2.4's (dialects/v20/common.py: MAVLink.__parse_char_legacy, decode, MAVLink_message._pack)
 * and core/protocol/mavlink_frames.py's, which stay the reference: tests/test_native_mavlink_path.py streams the same
 * bytes through both and requires the same bytes out, counts and recordings. Only an unsigned MAVLink 2 HIGHRES_IMU
 * with a good CRC is decoded here; every other unit pymavlink would frame (a run of bytes before a start marker, a
 * MAVLink 1 frame, a signed one, another message, a bad CRC) is handed back whole, for pymavlink to turn into the
 * message (or BAD_DATA) it makes of it. Frames and payloads are little-endian, as the vehicle's CPU.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "rx_buffer.h"
#include "mavlink_path.h"

#define IE_API __attribute__((visibility("default")))

#define MAV_RX_BYTES 8192
#define MARKER_V1 0xFE
#define MARKER_V2 0xFD
#define HEADER_V1 6
#define HEADER_V2 10
#define SIGNATURE_BYTES 13
#define IFLAG_SIGNED 0x01

#define HIGHRES_IMU_ID 105
#define HIGHRES_IMU_CRC_EXTRA 93
#define HIGHRES_IMU_BYTES 63  /* <QfffffffffffffHB */
#define ATTITUDE_QUATERNION_ID 31
#define ATTITUDE_QUATERNION_CRC_EXTRA 246
#define ATTITUDE_QUATERNION_BYTES 48  /* <Ifffffff4f (repr_offset_q: the extension, zeros) */
#define LOCAL_POSITION_NED_ID 32
#define LOCAL_POSITION_NED_CRC_EXTRA 185
#define LOCAL_POSITION_NED_BYTES 28  /* <Iffffff */
#define ACC_GYRO_FIELDS 0x3F
#define CORRECTED_IMU_ID 1

struct ie_mav {
    int32_t system_id, component_id;
    size_t used;
    uint8_t buffer[MAV_RX_BYTES];
    uint8_t unit[MAV_RX_BYTES];
    ie_mav_event event;
    uint8_t out[3 * (HEADER_V2 + 64 + 2)];
};

IE_API size_t ie_mav_size(void) { return sizeof(ie_mav); }
IE_API size_t ie_mav_event_offset(void) { return offsetof(ie_mav, event); }
IE_API size_t ie_mav_unit_offset(void) { return offsetof(ie_mav, unit); }
IE_API size_t ie_mav_out_offset(void) { return offsetof(ie_mav, out); }

IE_API void ie_mav_init(ie_mav *m, int system_id, int component_id) {
    memset(m, 0, sizeof *m);
    m->system_id = system_id;
    m->component_id = component_id;
}

/* ---- receive -------------------------------------------------------------------------------------------------- */

IE_API int ie_mav_rx_push(ie_mav *m, const uint8_t *data, size_t n) {
    return rx_push(m->buffer, &m->used, MAV_RX_BYTES, data, n);
}

/* One read of what waits (rx_read_fd); a unit is at most 280 bytes and every whole one is taken, so there is room. */
IE_API int ie_mav_rx_read_fd(ie_mav *m, int fd) { return rx_read_fd(m->buffer, &m->used, MAV_RX_BYTES, fd); }

IE_API void ie_mav_rx_clear(ie_mav *m) { m->used = 0; }


/* CRC-16/MCRF4XX (pymavlink's x25crc) */
static uint16_t crc_accumulate(uint16_t crc, const uint8_t *data, size_t n) {
    for (size_t i = 0; i < n; i++) {
        uint8_t tmp = (uint8_t)(data[i] ^ (crc & 0xFF));
        tmp ^= (uint8_t)(tmp << 4);
        crc = (uint16_t)((crc >> 8) ^ ((uint16_t)tmp << 8) ^ ((uint16_t)tmp << 3) ^ (tmp >> 4));
    }
    return crc;
}

static uint16_t frame_crc(const uint8_t *frame, size_t header_and_payload, uint8_t crc_extra) {
    return crc_accumulate(crc_accumulate(0xFFFF, frame + 1, header_and_payload - 1), &crc_extra, 1);
}

static double f32(const uint8_t *p) {
    float f;
    memcpy(&f, p, sizeof f);
    return (double)f;
}

static int is_marker(uint8_t c) { return c == MARKER_V1 || c == MARKER_V2; }

static void take(ie_mav *m, size_t n) {
    memmove(m->buffer, m->buffer + n, m->used - n);
    m->used -= n;
}

static int hand_back(ie_mav *m, size_t n) {
    memcpy(m->unit, m->buffer, n);
    m->event.unit_length = (int32_t)n;
    take(m, n);
    return MAV_UNIT;
}

/* HIGHRES_IMU's payload (cut or zero-padded to its size, as pymavlink's decode) into the event */
static void unpack_highres_imu(ie_mav *m, const uint8_t *payload, size_t n) {
    uint8_t p[HIGHRES_IMU_BYTES] = {0};
    memcpy(p, payload, n < sizeof p ? n : sizeof p);
    ie_mav_event *e = &m->event;
    memcpy(&e->time_usec, p, 8);
    static const int GYRO_ACC_MAG[9] = {3, 4, 5, 0, 1, 2, 6, 7, 8};  /* the wire has acc, gyro, mag */
    for (int i = 0; i < 9; i++) e->values[i] = f32(p + 8 + 4 * GYRO_ACC_MAG[i]);
    e->fields_updated = p[60] | (p[61] << 8);
    e->imu_id = p[62];
}

/* The length of the frame starting at b (a marker, and at least 3 bytes): header, payload, CRC, signature */
static size_t frame_length(const uint8_t *b) {
    int v2 = b[0] == MARKER_V2;
    return (size_t)b[1] + (v2 ? HEADER_V2 : HEADER_V1) + 2 + (v2 && (b[2] & IFLAG_SIGNED) ? SIGNATURE_BYTES : 0);
}

/* Whether a whole unit waits in the buffer (then the port may not be readable, yet an event is there). */
IE_API int ie_mav_rx_has_unit(const ie_mav *m) {
    const uint8_t *b = m->buffer;
    if (m->used == 0) return 0;
    if (!is_marker(b[0])) return 1;
    return m->used >= 3 && m->used >= frame_length(b);
}

/* The next event (pymavlink's __parse_char_legacy with robust_parsing): MAV_NEED_BYTES until a unit is complete. */
IE_API int ie_mav_next(ie_mav *m) {
    if (m->used == 0) return MAV_NEED_BYTES;
    const uint8_t *b = m->buffer;
    if (!is_marker(b[0])) {  /* "Bad prefix": the run up to the next marker or the end of what has been read */
        size_t n = 1;
        while (n < m->used && !is_marker(b[n])) n++;
        return hand_back(m, n);
    }
    if (m->used < 3) return MAV_NEED_BYTES;
    size_t expected = frame_length(b);
    if (m->used < expected) return MAV_NEED_BYTES;
    if (b[0] == MARKER_V2 && b[2] == 0) {  /* unsigned MAVLink 2 */
        size_t header = HEADER_V2;
        uint32_t msgid = b[7] | (b[8] << 8) | ((uint32_t)b[9] << 16);
        size_t n = b[1];
        if (msgid == HIGHRES_IMU_ID) {
            uint16_t crc = (uint16_t)(b[header + n] | (b[header + n + 1] << 8));
            if (crc == frame_crc(b, header + n, HIGHRES_IMU_CRC_EXTRA)) {
                unpack_highres_imu(m, b + header, n);
                take(m, expected);
                return MAV_HIGHRES_IMU;
            }
        }
    }
    return hand_back(m, expected);
}

/* ---- send ----------------------------------------------------------------------------------------------------- */

/* struct.pack("<f", x): the nearest float; -1 where a finite double overflows it (struct raises there) */
static int put_f32(uint8_t *p, double x) {
    float y = (float)x;
    if (isinf(y) && !isinf(x)) return -1;
    memcpy(p, &y, sizeof y);
    return 0;
}

static void put_u32(uint8_t *p, uint32_t x) { memcpy(p, &x, sizeof x); }

/* MAVLink_message._pack: trailing zeros cut (MAVLink 2), header, payload, CRC; the frame's length */
static size_t frame(const ie_mav *m, uint8_t *out, int seq, uint32_t msgid, uint8_t crc_extra, const uint8_t *payload,
                    size_t n) {
    while (n > 1 && payload[n - 1] == 0) n--;
    uint8_t header[HEADER_V2] = {MARKER_V2, (uint8_t)n, 0, 0, (uint8_t)seq, (uint8_t)m->system_id,
                                 (uint8_t)m->component_id, (uint8_t)msgid, (uint8_t)(msgid >> 8), (uint8_t)(msgid >> 16)};
    memcpy(out, header, HEADER_V2);
    memcpy(out + HEADER_V2, payload, n);
    uint16_t crc = frame_crc(out, HEADER_V2 + n, crc_extra);
    out[HEADER_V2 + n] = (uint8_t)crc;
    out[HEADER_V2 + n + 1] = (uint8_t)(crc >> 8);
    return HEADER_V2 + n + 2;
}

/* quat_multiply (core/rotations.py): p ⊗ q, each term in its order */
static void quat_multiply(const double *p, const double *q, double *out) {
    double pw = p[0], px = p[1], py = p[2], pz = p[3], qw = q[0], qx = q[1], qy = q[2], qz = q[3];
    out[0] = pw * qw - px * qx - py * qy - pz * qz;
    out[1] = pw * qx + px * qw + py * qz - pz * qy;
    out[2] = pw * qy - px * qz + py * qw + pz * qx;
    out[3] = pw * qz + px * qy - py * qx + pz * qw;
}

/* mavlink_frames.send_outputs: the sample's HIGHRES_IMU (id 1: the corrected rate), ATTITUDE_QUATERNION and
 * (has_position) LOCAL_POSITION_NED in m->out, sequence numbers from seq. Returns the bytes packed; the event's
 * messages_out says how many messages they are: fewer than asked where a value overflows a float, as
 * pymavlink sends the messages before the one whose struct.pack raises (the caller counts the send as failed). */
IE_API int ie_mav_encode_outputs(ie_mav *m, int seq, int64_t time_usec, const double *rate_flu_rad_s,
                                 const double *acc_flu_m_s2, const double *quat_enu_flu, int has_position,
                                 const double *position_enu_m) {
    static const double FLIP_YZ[3] = {1.0, -1.0, -1.0};
    double s = sqrt(0.5);
    const double q_ned_from_enu[4] = {0.0, s, s, 0.0}, q_flu_from_frd[4] = {0.0, 1.0, 0.0, 0.0};
    double g[3], a[3], q_ned_flu[4], q[4];
    for (int i = 0; i < 3; i++) g[i] = rate_flu_rad_s[i] * FLIP_YZ[i], a[i] = acc_flu_m_s2[i] * FLIP_YZ[i];
    quat_multiply(q_ned_from_enu, quat_enu_flu, q_ned_flu);
    quat_multiply(q_ned_flu, q_flu_from_frd, q);
    uint32_t time_boot_ms = (uint32_t)((uint64_t)(time_usec / 1000) & 0xFFFFFFFFu);
    size_t used = 0;
    m->event.messages_out = 0;
    if (time_usec < 0) return 0;  /* struct.pack("<Q") raises on a negative time */

    uint8_t imu[HIGHRES_IMU_BYTES] = {0};
    memcpy(imu, &time_usec, 8);
    const double imu_values[6] = {a[0], a[1], a[2], g[0], g[1], g[2]};
    for (int i = 0; i < 6; i++)
        if (put_f32(imu + 8 + 4 * i, imu_values[i])) return 0;
    imu[60] = ACC_GYRO_FIELDS;  /* the mag, pressure and temperature fields stay 0.0 */
    imu[62] = CORRECTED_IMU_ID;
    used += frame(m, m->out + used, seq & 0xFF, HIGHRES_IMU_ID, HIGHRES_IMU_CRC_EXTRA, imu, sizeof imu);
    m->event.messages_out = 1;

    uint8_t att[ATTITUDE_QUATERNION_BYTES] = {0};
    put_u32(att, time_boot_ms);
    const double att_values[7] = {q[0], q[1], q[2], q[3], g[0], g[1], g[2]};
    for (int i = 0; i < 7; i++)
        if (put_f32(att + 4 + 4 * i, att_values[i])) return (int)used;
    used += frame(m, m->out + used, (seq + 1) & 0xFF, ATTITUDE_QUATERNION_ID, ATTITUDE_QUATERNION_CRC_EXTRA, att, sizeof att);
    m->event.messages_out = 2;

    if (has_position) {
        uint8_t pos[LOCAL_POSITION_NED_BYTES] = {0};
        put_u32(pos, time_boot_ms);
        const double ned[3] = {position_enu_m[1], position_enu_m[0], -position_enu_m[2]};
        for (int i = 0; i < 3; i++)
            if (put_f32(pos + 4 + 4 * i, ned[i])) return (int)used;
        for (int i = 3; i < 6; i++) put_f32(pos + 4 + 4 * i, 0.0);
        used += frame(m, m->out + used, (seq + 2) & 0xFF, LOCAL_POSITION_NED_ID, LOCAL_POSITION_NED_CRC_EXTRA, pos, sizeof pos);
        m->event.messages_out = 3;
    }
    return (int)used;
}
