/* The compiled sample loop: the steady state of `imuedge run` without entering Python per sample.
 *
 * ie_loop_run reads the port, takes each event of the link's compiled path (sample_path.c for slcan — the project's
 * frames or J1939's —, mavlink_path.c for MAVLink) and, for a sample whose every step is the usual one, does what
 * runtime/vehicle_loop.py does for it: the decoder's checks, its place in the sequence (SampleSequence; by arrival
 * time, ArrivalSchedule, for J1939, which sends neither counter nor clock), the source-rate bookkeeping (SourceRate), the
 * estimator's compiled steps (estimator_lane.c), encoding and writing the outputs, the latency, the journal row and
 * the counts — on the Python objects' own state, copied in before the call and back after it
 * (runtime/native/sample_loop.py). It returns to Python:
 *
 *   LOOP_EVENT    with an event it does not take, before changing anything for it: every fault, a lost or
 *                 duplicated sample, a clock that jumped, a frame that is not a sample, a full journal chunk, a DPI
 *                 window's last sample, the source-rate window's end — Python's path handles it as before;
 *   LOOP_STEP     after a model step that failed, gave a non-finite output or missed its deadline: Python finishes
 *                 that sample (the fallback, the counts, the state reset);
 *   LOOP_DUE      at the time Python set (its health frame, the run's end), after the samples it allowed, or with the
 *                 CAN log's records near its capacity (Python hands them to the log's writer);
 *   LOOP_TIMEOUT  when no frame came within the read timeout (the port seen quiet);
 *   LOOP_READ_ERROR, LOOP_INTERRUPTED (a signal: Python's handler runs).
 *
 * Every rule is the Python one and Python stays the reference: the identical-bytes tests run both paths over the
 * same stream (clean and hostile) and require the same wire bytes, health counts and recordings. Built with
 * -ffp-contract=off: every double is the one Python computes.
 */
#include <errno.h>
#include <math.h>
#include <poll.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "estimator_lane.h"
#include "mavlink_path.h"
#include "sample_path.h"

#define IE_API __attribute__((visibility("default")))

#define LOG_ROOM_RECORDS 8
#define N_HAND_BACK_REASONS_MAX 9  /* = N_HAND_BACK_REASONS, checked below */

enum { LOOP_TIMEOUT = 0, LOOP_DUE = 1, LOOP_EVENT = 2, LOOP_STEP = 3, LOOP_READ_ERROR = 4, LOOP_INTERRUPTED = 5 };
enum { TRANSPORT_SLCAN = 0, TRANSPORT_MAVLINK = 1 };
/* the stage clock's slots (runtime/stage_clock.py) */
enum { STAGE_DECODE = 0, STAGE_MODEL_STEP, STAGE_ATTITUDE_POSITION, STAGE_RECORD, STAGE_ENCODE_SEND, N_STAGES };
/* health.FAULT_CODES of the faults counted here */
enum { FAULT_TX_OVERFLOW = 15, FAULT_SEND_ERROR = 18, FAULT_POSITION_CLIPPED = 23 };

/* sample_sequence.py's and source_rate.py's constants */
#define JITTER_FRACTION 0.3
#define RESYNC_S 0.5
#define LATE_LIMIT_PERIODS 8
#define AHEAD_TOLERANCE_PERIODS 3
#define DRIFT_WINDOW_S 10.0
/* mavlink_frames: the gyro and accel fields of HIGHRES_IMU, its magnetometer's, gauss to µT */
#define ACC_GYRO_FIELDS 0x3F
#define MAG_FIELDS 0x1C0
#define UT_PER_GAUSS 100.0

/* ArrivalSchedule's state (runtime/arrival_schedule.py), field for field */
typedef struct {
    double origin_s;         /* NaN: no sample placed yet */
    int64_t k;
    double window_start_s, window_lowest_s, window_s;
    double unconfirmed_lateness_s;  /* NaN: none */
} ie_arrivals;

typedef struct {
    /* ---- set once (sample_loop.py) ---- */
    int32_t transport, fd;
    void *path;                   /* ie_path (slcan) or ie_mav (MAVLink) */
    ie_event *can_event;
    ie_mav_event *mav_event;
    const uint8_t *out_bytes;     /* the path's output buffer */
    ie_lane *lane;
    double *sample_gyr, *sample_acc;  /* the decoder's ImuSample arrays (the lane reads them) */
    int32_t imu_id;               /* MAVLink: our IMU */
    double gyro_range_rad_s, accel_range_m_s2;
    double clock_modulo_s;        /* CAN: the sensor clock's rollover; 0: an absolute clock */
    int32_t counter_modulo;       /* CAN: the rolling counter's; 0: none */
    int32_t arrival_sequenced;    /* J1939: samples placed by their arrival alone (ArrivalSchedule) */
    double position_low_m, position_high_m;  /* CAN: the position frame's range */
    double model_period_s;        /* the loop's period (sample times, the waiter's next due time) */
    double send_timeout_s;
    int32_t dpi_window_frames;    /* DPI-LSTM: the increment window; 0: no DPI navigator */
    int32_t col_sample_index, col_values, col_position, col_latency, col_sent, col_catch_up, col_fallback, col_mag;
    int32_t latency_top_us;
    /* ---- copied in before each call, back after it ---- */
    double period_s;              /* the sequence's (the source's measured period) */
    double last_clock_s, last_arrival_s;
    int32_t last_counter, last_counter_received, quiet_since_last, send;
    double rate_last_raw_s, rate_unwrapped_s, rate_drift_start_s;
    int64_t rate_drift_periods;
    double rate_modulo_s;         /* the source rate's unwrap modulo (0: none) */
    int64_t sample_index, dpi_samples_in_model, deadline_ns;
    int32_t binding, position_known, mav_seq, recording;
    double integration_period_s;
    double *record_buffer;
    int32_t record_rows, record_row, record_width;
    int64_t *latency_counts;
    int64_t latency_n;
    double latency_max_s, last_latency_us;
    double read_timeout_s, return_at_s, busy_poll_s, next_due_s;  /* next_due_s: NaN when none */
    int64_t samples_left;         /* samples_ok still allowed (stop.max_samples); negative: no limit */
    int32_t pending_mag_counter;  /* CAN: the sample an IMU_MAG reading waits for (-1: none) */
    double pending_mag_uT[3];
    ie_arrivals arrivals;         /* J1939: the arrival schedule */
    ie_arrivals arrivals_next;    /* (scratch) the schedule once the sample being decoded is taken */
    /* ---- what one call did (zeroed at its start) ---- */
    int64_t samples, frames_in, samples_ok, outputs_sent, mag_frames, position_clipped, tx_overflow, send_error;
    int64_t recorded, unrecorded;
    int32_t last_fault, event, error, step_result;
    int64_t stage_ns[N_STAGES];
    int64_t handed_back[N_HAND_BACK_REASONS_MAX];  /* events handed back, by why (the HB_ enum) */
    double last_frame_s;          /* the monotonic time of the last event taken or handed back; NaN: none */
    /* LOOP_STEP: the sample's fields, for Python to finish it */
    int32_t counter;
    double clock_s, arrival_s, sequence_arrival_s;
    double mag_uT[3];
} ie_loop;

static double monotonic_s(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);  /* time.perf_counter's and time.monotonic's clock */
    return (double)t.tv_sec + (double)t.tv_nsec * 1e-9;
}

static double wall_s(void) {
    struct timespec t;
    clock_gettime(CLOCK_REALTIME, &t);  /* time.time's: the slcan samples' sequencing clock (FastSlcanBus) */
    return (double)t.tv_sec + (double)t.tv_nsec * 1e-9;
}

static int64_t monotonic_ns(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (int64_t)t.tv_sec * 1000000000 + t.tv_nsec;
}

/* Python's float % (the result takes the divisor's sign) */
static double py_fmod(double x, double m) {
    double r = fmod(x, m);
    if (r != 0.0 && ((r < 0.0) != (m < 0.0))) r += m;
    return r;
}

static int py_imod(int x, int m) { return ((x % m) + m) % m; }

/* ---- the sequence: only the next sample, as SampleSequence.place finds it with no fault --------------------------- */

/* _periods_from_clock's usual outcome: 1 where the clock says the next sample, without a fault; 0 otherwise
 * (Python decides those). arrival_s: the arrival clock the sequence uses. */
static int next_by_clock(const ie_loop *L, double clock_s, double arrival_s) {
    double period = L->period_s, elapsed = clock_s - L->last_clock_s;
    if (L->clock_modulo_s != 0.0) {
        double modulo = L->clock_modulo_s;
        elapsed = py_fmod(elapsed, modulo);
        if (elapsed > modulo / 2) elapsed -= modulo;
        double wraps = trunc(((arrival_s - L->last_arrival_s) - elapsed) / modulo + 0.25);
        if (wraps > 0 && L->quiet_since_last) return 0;
        if (elapsed < -LATE_LIMIT_PERIODS * period) return 0;
    } else {
        double gap = arrival_s - L->last_arrival_s;
        if (elapsed < -RESYNC_S || elapsed - gap > RESYNC_S) return 0;
    }
    if (fabs(elapsed) < JITTER_FRACTION * period || elapsed < 0) return 0;
    double periods = nearbyint(elapsed / period);  /* round(): half to even */
    if (fabs(elapsed - periods * period) > JITTER_FRACTION * period) return 0;
    return periods == 1.0;
}

/* _periods_from_absolute_clock (MAVLink) with no suspect stamp waiting (Python enters only then) */
static int next_by_absolute_clock(const ie_loop *L, double clock_s, double arrival_s) {
    double period = L->period_s, elapsed = clock_s - L->last_clock_s, gap = arrival_s - L->last_arrival_s;
    double ahead = elapsed - (gap > period ? gap : period);
    if (RESYNC_S >= ahead && ahead > AHEAD_TOLERANCE_PERIODS * period && elapsed > 0) return 0;
    return next_by_clock(L, clock_s, arrival_s);
}

/* _agree_with_counter for one period: the counter moved on by one */
static int counter_agrees(const ie_loop *L, int counter) {
    int modulo = L->counter_modulo;
    return py_imod(counter - L->last_counter, modulo) == 1 % modulo;
}

/* ArrivalSchedule.place where it finds the next sample with nothing lost: 1, the schedule after it in *next; 0 (no
 * sample placed yet, or a window whose lowest lateness shows samples lost or ends one that did): Python places it. */
static int arrival_next(const ie_arrivals *a, double arrival_s, double period_s, ie_arrivals *next) {
    if (isnan(a->origin_s)) return 0;
    *next = *a;
    next->k = a->k + 1;
    double lateness_s = arrival_s - (a->origin_s + (double)next->k * period_s);
    if (lateness_s < 0.0) {  /* before its grid time: the grid was late */
        next->origin_s += lateness_s;
        lateness_s = 0.0;
    }
    if (lateness_s < next->window_lowest_s) next->window_lowest_s = lateness_s;
    if (arrival_s - a->window_start_s < a->window_s) return 1;
    double lost = nearbyint(next->window_lowest_s / period_s);  /* round(): half to even */
    if (lost != 0.0 || !isnan(a->unconfirmed_lateness_s)) return 0;
    next->origin_s += next->window_lowest_s - lost * period_s;  /* what is left is drift */
    next->window_start_s = arrival_s;
    next->window_lowest_s = INFINITY;
    return 1;
}

/* arrival_next, taken (for the tests, against ArrivalSchedule.place) */
IE_API int ie_arrival_next(ie_arrivals *a, double arrival_s, double period_s) {
    ie_arrivals next;
    if (!arrival_next(a, arrival_s, period_s, &next)) return 0;
    *a = next;
    return 1;
}

/* ---- the source rate after its verdict: SourceRate._unwrap and _check_drift ---------------------------------------- */

static double unwrapped_time_s(const ie_loop *L, double raw_s) {
    double step = raw_s - L->rate_last_raw_s;
    if (L->rate_modulo_s != 0.0) {
        step = py_fmod(step, L->rate_modulo_s);
        if (step > L->rate_modulo_s / 2) step -= L->rate_modulo_s;
    }
    return L->rate_unwrapped_s + step;
}

/* ---- output ------------------------------------------------------------------------------------------------------ */

/* The outputs' bytes to the port: one write when the kernel takes them all, else waiting up to send_timeout_s for
 * room (pyserial's write with its write_timeout); what does not go out is counted as tx_overflow, as on the Python
 * path. */
static void write_all(ie_loop *L, const uint8_t *data, size_t n) {
    double deadline = -1.0;
    while (n > 0) {
        ssize_t w = write(L->fd, data, n);
        if (w > 0) {
            data += w;
            n -= (size_t)w;
            continue;
        }
        if (w < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) break;
        double now = monotonic_s();
        if (deadline < 0) deadline = now + L->send_timeout_s;
        if (now >= deadline) break;
        struct pollfd p = {L->fd, POLLOUT, 0};
        int ms = (int)ceil((deadline - now) * 1e3);
        if (poll(&p, 1, ms) < 0 && errno != EINTR) break;
    }
    if (n > 0) {
        L->tx_overflow++;
        L->last_fault = FAULT_TX_OVERFLOW;
    }
}

static int outside(double x, double low, double high) { return !(low <= x && x <= high); }

/* The link's send_output: 1 sent, 0 not (an encoder failure, counted as send_error) */
static int send_output(ie_loop *L, const double *v, int counter) {
    int64_t started = monotonic_ns();
    const double *rate = v + 6, *quat = v + 9, *position = v + 13;
    if (L->transport == TRANSPORT_SLCAN) {
        if (L->position_known && (outside(position[0], L->position_low_m, L->position_high_m)
                                  || outside(position[1], L->position_low_m, L->position_high_m)
                                  || outside(position[2], L->position_low_m, L->position_high_m))) {
            L->position_clipped++;
            L->last_fault = FAULT_POSITION_CLIPPED;
        }
        int n = ie_encode_outputs((ie_path *)L->path, counter, rate[0], rate[1], rate[2], quat[0], quat[1], quat[2],
                                  quat[3], L->position_known, position[0], position[1], position[2]);
        if (n < 0) goto failed;
        write_all(L, L->out_bytes, (size_t)n);
    } else {
        double sample_time_s = (double)L->sample_index * L->model_period_s;
        int64_t time_usec = (int64_t)nearbyint(sample_time_s * 1e6);
        int n = ie_mav_encode_outputs((ie_mav *)L->path, L->mav_seq, time_usec, rate, v + 3, quat, L->position_known,
                                      position);
        int sent = L->mav_event->messages_out;
        L->mav_seq = (L->mav_seq + sent) % 256;
        if (n > 0) write_all(L, L->out_bytes, (size_t)n);
        if (sent < 2 + L->position_known) goto failed;
    }
    L->stage_ns[STAGE_ENCODE_SEND] += monotonic_ns() - started;
    return 1;
failed:
    L->send_error++;
    L->last_fault = FAULT_SEND_ERROR;
    return 0;
}

/* The rest of VehicleLoop._send: the waiter's next due time, the latency from the frame's arrival, its histogram */
static double account_latency(ie_loop *L, double arrival_s) {
    if (L->busy_poll_s > 0) L->next_due_s = arrival_s + L->model_period_s;
    double latency_s = monotonic_s() - arrival_s;
    L->last_latency_us = latency_s * 1e6;
    L->outputs_sent++;
    double us = latency_s * 1e6;  /* LatencyHistogram.add */
    L->latency_counts[us > 0 ? (us < L->latency_top_us ? (int64_t)us : L->latency_top_us) : 0]++;
    L->latency_n++;
    if (latency_s > L->latency_max_s) L->latency_max_s = latency_s;
    return latency_s;
}

/* RunRecorder.add: the row of this output in the chunk being filled (Python hands full chunks over) */
static void record_row(ie_loop *L, const double *v, int sent, double latency_s) {
    if (!L->recording) {
        L->unrecorded++;
        return;
    }
    int64_t started = monotonic_ns();
    double *row = L->record_buffer + (size_t)L->record_row * (size_t)L->record_width;
    for (int i = 0; i < 16; i++) row[L->col_values + i] = v[i];
    if (!L->position_known)
        for (int i = 0; i < 3; i++) row[L->col_position + i] = NAN;
    row[L->col_sample_index] = (double)L->sample_index;
    row[L->col_latency] = sent ? latency_s : NAN;
    row[L->col_sent] = sent ? 1.0 : 0.0;
    row[L->col_catch_up] = 0.0;
    row[L->col_fallback] = 0.0;
    for (int i = 0; i < 3; i++) row[L->col_mag + i] = L->mag_uT[i];
    L->record_row++;
    L->recorded++;
    L->stage_ns[STAGE_RECORD] += monotonic_ns() - started;
}

/* ---- one sample ------------------------------------------------------------------------------------------------- */

enum { HANDED_BACK = 0, TAKEN = 1, STEP_UNUSUAL = 2 };

/* Why a sample event was handed back (sample_loop.py's HAND_BACK_REASONS, in this order): counted per call */
enum { HB_NOT_OURS = 0, HB_NON_FINITE, HB_SATURATED, HB_SEQUENCE, HB_COUNTER, HB_DRIFT_WINDOW, HB_DPI_WINDOW,
       HB_CHUNK_FULL, HB_OTHER_EVENT, N_HAND_BACK_REASONS };

_Static_assert(N_HAND_BACK_REASONS == N_HAND_BACK_REASONS_MAX, "the struct's handed_back[] holds every reason");

static int hand_back(ie_loop *L, int reason) {
    L->handed_back[reason]++;
    return HANDED_BACK;
}

/* The decoder's part of a sample: its values into the decoder's sample, its clock and counter; HANDED_BACK where
 * Python's decoder would count anything (frames_in aside) or place it otherwise than as the next sample. */
static int decode_sample(ie_loop *L, int event, double arrival_s, double *clock_s, double *sequence_arrival_s,
                         int *counter) {
    if (L->transport == TRANSPORT_SLCAN) {
        const ie_event *e = L->can_event;
        /* the other protocol's sample (both on one bus): the sequence places it otherwise, Python does */
        if (L->arrival_sequenced != (event == IE_J1939_SAMPLE)) return hand_back(L, HB_NOT_OURS);
        if (L->arrival_sequenced) {  /* J1939: no counter, no clock, no saturation check (as _on_j1939) */
            *clock_s = NAN;
            *counter = 0;
            *sequence_arrival_s = wall_s();  /* NativeSlcanLink.decode: time.time() */
            if (!arrival_next(&L->arrivals, *sequence_arrival_s, L->period_s, &L->arrivals_next))
                return hand_back(L, HB_SEQUENCE);
            return TAKEN;
        }
        if (e->saturated) return hand_back(L, HB_SATURATED);
        *clock_s = e->clock_s;
        *counter = e->counter;
        *sequence_arrival_s = wall_s();  /* NativeSlcanLink.decode: time.time() */
        if (!next_by_clock(L, *clock_s, *sequence_arrival_s)) return hand_back(L, HB_SEQUENCE);
        if (L->counter_modulo && !counter_agrees(L, *counter)) return hand_back(L, HB_COUNTER);
        return TAKEN;
    }
    const ie_mav_event *e = L->mav_event;
    const double *v = e->values;
    if (e->imu_id != L->imu_id || (e->fields_updated & ACC_GYRO_FIELDS) != ACC_GYRO_FIELDS) return hand_back(L, HB_NOT_OURS);
    for (int i = 0; i < 6; i++)
        if (!isfinite(v[i])) return hand_back(L, HB_NON_FINITE);
    *clock_s = (double)e->time_usec * 1e-6;
    *counter = 0;
    *sequence_arrival_s = arrival_s;
    if (!next_by_absolute_clock(L, *clock_s, arrival_s)) return hand_back(L, HB_SEQUENCE);
    double g = fmax(fabs(v[0]), fmax(fabs(v[1]), fabs(v[2]))), a = fmax(fabs(v[3]), fmax(fabs(v[4]), fabs(v[5])));
    if (g >= L->gyro_range_rad_s || a >= L->accel_range_m_s2) return hand_back(L, HB_SATURATED);
    int has_mag = (e->fields_updated & MAG_FIELDS) == MAG_FIELDS;
    if (has_mag && !(isfinite(v[6]) && isfinite(v[7]) && isfinite(v[8]))) return hand_back(L, HB_NON_FINITE);
    if (has_mag) {  /* frd_to_flu(m) * UT_PER_GAUSS */
        L->mag_uT[0] = v[6] * UT_PER_GAUSS;
        L->mag_uT[1] = -v[7] * UT_PER_GAUSS;
        L->mag_uT[2] = -v[8] * UT_PER_GAUSS;
    } else {
        for (int i = 0; i < 3; i++) L->mag_uT[i] = NAN;
    }
    return TAKEN;
}

static void take_values(ie_loop *L, int counter) {
    if (L->transport == TRANSPORT_SLCAN && L->arrival_sequenced) {  /* J1939: no magnetometer; one held stays held */
        const ie_event *e = L->can_event;
        for (int i = 0; i < 3; i++) L->mag_uT[i] = NAN;
        for (int i = 0; i < 3; i++) L->sample_gyr[i] = e->gyr_rad_s[i], L->sample_acc[i] = e->acc_m_s2[i];
    } else if (L->transport == TRANSPORT_SLCAN) {
        const ie_event *e = L->can_event;
        /* CanImuDecoder.take_paired: the reading that came for this sample is its; one for another is dropped */
        int mine = L->pending_mag_counter >= 0 && L->pending_mag_counter == counter;
        for (int i = 0; i < 3; i++) L->mag_uT[i] = mine ? L->pending_mag_uT[i] : NAN;
        L->pending_mag_counter = -1;
        for (int i = 0; i < 3; i++) L->sample_gyr[i] = e->gyr_rad_s[i], L->sample_acc[i] = e->acc_m_s2[i];
    } else {
        const double *v = L->mav_event->values;  /* FRD → FLU */
        L->sample_gyr[0] = v[0], L->sample_gyr[1] = -v[1], L->sample_gyr[2] = -v[2];
        L->sample_acc[0] = v[3], L->sample_acc[1] = -v[4], L->sample_acc[2] = -v[5];
    }
}

/* One sample event: HANDED_BACK before anything changed, TAKEN (processed to its journal row), or STEP_UNUSUAL
 * (processed up to a model step Python must judge). */
static int take_sample(ie_loop *L, int event, double arrival_s) {
    int64_t started = monotonic_ns();
    double clock_s, sequence_arrival_s;
    int counter;
    if (decode_sample(L, event, arrival_s, &clock_s, &sequence_arrival_s, &counter) != TAKEN) return HANDED_BACK;  /* counted there */
    double rate_raw_s = L->arrival_sequenced ? sequence_arrival_s : clock_s;  /* SourceRate.add: its arrival, no clock */
    double t_s = unwrapped_time_s(L, rate_raw_s);
    if (t_s - L->rate_drift_start_s >= DRIFT_WINDOW_S) return hand_back(L, HB_DRIFT_WINDOW);  /* SourceRate's drift check */
    if (L->dpi_window_frames && (L->dpi_samples_in_model + 1) % L->dpi_window_frames == 0) return hand_back(L, HB_DPI_WINDOW);
    if (L->recording && L->record_row >= L->record_rows) return hand_back(L, HB_CHUNK_FULL);  /* RunRecorder hands it over */
    /* from here the sample is taken: the decoder's and the sequence's state, the counts */
    take_values(L, counter);
    if (L->arrival_sequenced) {
        L->arrivals = L->arrivals_next;  /* SampleSequence.place moves nothing else on for an arrival-placed sample */
    } else {
        L->last_counter = L->last_counter_received = counter;
        L->last_clock_s = clock_s;
        L->last_arrival_s = sequence_arrival_s;
        L->quiet_since_last = 0;
    }
    L->samples_ok++;
    if (L->transport == TRANSPORT_MAVLINK) L->frames_in++;  /* slcan: the path counts them in its event */
    if (L->samples_left > 0) L->samples_left--;
    if (L->transport == TRANSPORT_MAVLINK && L->mag_uT[0] == L->mag_uT[0]) L->mag_frames++;  /* slcan: its IMU_MAG */
    L->rate_last_raw_s = rate_raw_s;
    L->rate_unwrapped_s = t_s;
    L->rate_drift_periods++;
    L->stage_ns[STAGE_DECODE] += monotonic_ns() - started;
    /* the estimator: Estimator._process_in_lane */
    L->sample_index++;
    ie_lane *lane = L->lane;
    int result = ie_lane_step(lane, L->binding);
    if (result != LANE_STEP_OK || lane->checked_ns > L->deadline_ns) {
        L->step_result = result;
        L->counter = counter;
        L->clock_s = clock_s;
        L->arrival_s = arrival_s;
        L->sequence_arrival_s = sequence_arrival_s;
        return STEP_UNUSUAL;
    }
    L->binding ^= 1;
    L->stage_ns[STAGE_MODEL_STEP] += lane->step_ns;
    if (L->dpi_window_frames) L->dpi_samples_in_model++;
    ie_lane_finish(lane, 1, L->integration_period_s);
    L->stage_ns[STAGE_ATTITUDE_POSITION] += lane->attitude_ns;
    /* the loop: send, then record */
    /* outputs.send false: nothing goes out, yet the latency is measured and the row says sent (VehicleLoop._send) */
    int sent = L->send ? send_output(L, lane->values, counter) : 1;
    double latency_s = sent ? account_latency(L, arrival_s) : NAN;
    record_row(L, lane->values, sent, latency_s);
    L->samples++;
    return TAKEN;
}

/* ---- waiting ----------------------------------------------------------------------------------------------------- */

static int next_event(ie_loop *L) {
    return L->transport == TRANSPORT_SLCAN ? ie_rx_next((ie_path *)L->path) : ie_mav_next((ie_mav *)L->path);
}

static int read_port(ie_loop *L) {
    return L->transport == TRANSPORT_SLCAN ? ie_rx_read_fd((ie_path *)L->path, L->fd)
                                           : ie_mav_rx_read_fd((ie_mav *)L->path, L->fd);
}

static int is_sample_event(const ie_loop *L, int event) {
    return L->transport == TRANSPORT_SLCAN ? event == IE_SAMPLE || event == IE_J1939_SAMPLE : event == MAV_HIGHRES_IMU;
}

/* poll() for the port until `until` (monotonic s): 1 readable, 0 not, -1 a signal */
static int poll_until(const ie_loop *L, double until) {
    struct pollfd p = {L->fd, POLLIN, 0};
    double left = until - monotonic_s();
    int ms = left > 0 ? (int)ceil(left * 1e3) : 0;
    int r = poll(&p, 1, ms);
    if (r < 0) return errno == EINTR ? -1 : 0;
    return r > 0;
}

/* FrameWaiter.wait: asleep until busy_poll_s before the next sample is due, then polling without sleeping;
 * 1 readable, 0 not (the caller then returns LOOP_TIMEOUT, as the Python loop's None), -1 a signal */
static int busy_wait(ie_loop *L, double timeout_s) {
    double now = monotonic_s(), due = L->next_due_s;
    if (isnan(due)) return poll_until(L, now + timeout_s);
    double spin_from = due - L->busy_poll_s;
    if (now < spin_from) {
        double until = now + (timeout_s < spin_from - now ? timeout_s : spin_from - now);
        int r = poll_until(L, until);
        if (r != 0) return r;
        if (monotonic_s() < spin_from) return 0;
    }
    double spin_until = due + L->busy_poll_s;
    struct pollfd p = {L->fd, POLLIN, 0};
    while (monotonic_s() < spin_until)
        if (poll(&p, 1, 0) > 0) return 1;
    L->next_due_s = NAN;
    return 0;
}

enum { KEEP_WAITING = -1, GOT_BYTES = -2 };

/* wait_and_read_into with the busy-poll waiter before it: GOT_BYTES, KEEP_WAITING (nothing yet, time left), or the
 * LOOP_ code to return */
static int wait_and_read(ie_loop *L, double wait_deadline) {
    double now = monotonic_s();
    if (now >= L->return_at_s) return LOOP_DUE;
    if (now >= wait_deadline) return LOOP_TIMEOUT;
    double until = wait_deadline < L->return_at_s ? wait_deadline : L->return_at_s;
    int r = L->busy_poll_s > 0 ? busy_wait(L, until - now) : poll_until(L, until);
    if (r < 0) return LOOP_INTERRUPTED;
    if (r == 0) {
        if (L->busy_poll_s > 0 && monotonic_s() < until) return LOOP_TIMEOUT;  /* the waiter gave up: Python's None */
        return KEEP_WAITING;
    }
    int n = read_port(L);
    if (n == 0) {
        L->error = 0;  /* readable, yet no data: the device is gone */
        return LOOP_READ_ERROR;
    }
    if (n < 0) {
        L->error = -n;
        return LOOP_READ_ERROR;
    }
    return GOT_BYTES;
}

IE_API size_t ie_loop_size(void) { return sizeof(ie_loop); }

IE_API int ie_loop_run(ie_loop *L) {
    L->samples = L->frames_in = L->samples_ok = L->outputs_sent = L->mag_frames = 0;
    L->position_clipped = L->tx_overflow = L->send_error = L->recorded = L->unrecorded = 0;
    L->last_fault = L->event = L->error = L->step_result = 0;
    for (int i = 0; i < N_STAGES; i++) L->stage_ns[i] = 0;
    for (int i = 0; i < N_HAND_BACK_REASONS; i++) L->handed_back[i] = 0;
    L->last_frame_s = NAN;
    double wait_deadline = NAN;  /* each wait for an event has the read timeout, as each of Python's reads */
    for (;;) {
        if (L->samples_left == 0) return LOOP_DUE;
        /* the CAN log's records go to Python before they could fill it (one event and its outputs log ≤ 5) */
        if (L->transport == TRANSPORT_SLCAN && L->can_event->log_used > IE_LOG_RECORDS - LOG_ROOM_RECORDS) return LOOP_DUE;
        int event = next_event(L);
        if (event == IE_NEED_BYTES) {  /* MAV_NEED_BYTES too: both 0 */
            int n = read_port(L);
            if (n < 0) {
                L->error = -n;
                return LOOP_READ_ERROR;
            }
            if (n > 0) continue;
            if (isnan(wait_deadline)) wait_deadline = monotonic_s() + L->read_timeout_s;
            int waited = wait_and_read(L, wait_deadline);
            if (waited >= 0) return waited;
            continue;
        }
        wait_deadline = NAN;
        double arrival_s = monotonic_s();
        L->last_frame_s = arrival_s;
        if (L->transport == TRANSPORT_SLCAN && event == IE_MAG) {  /* CanImuDecoder.take_mag */
            const ie_event *e = L->can_event;
            L->mag_frames++;
            for (int i = 0; i < 3; i++) L->pending_mag_uT[i] = e->gyr_rad_s[i];
            L->pending_mag_counter = e->counter;
            continue;
        }
        if (!is_sample_event(L, event)) {
            L->event = event;
            hand_back(L, HB_OTHER_EVENT);
            return LOOP_EVENT;
        }
        int taken = take_sample(L, event, arrival_s);
        if (taken == HANDED_BACK) {
            L->event = event;
            return LOOP_EVENT;
        }
        if (taken == STEP_UNUSUAL) return LOOP_STEP;
        if (monotonic_s() >= L->return_at_s) return LOOP_DUE;
    }
}
