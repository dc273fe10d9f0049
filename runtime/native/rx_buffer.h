/* A port's receive buffer, shared by the slcan (sample_path.c) and MAVLink (mavlink_path.c) paths: bytes appended
 * at `*used`, one read of what waits on a descriptor. */
#ifndef IMUEDGE_RX_BUFFER_H
#define IMUEDGE_RX_BUFFER_H

#include <errno.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include <unistd.h>

#define RX_READ_BYTES 4096 /* one read takes all a 500-Hz loop finds waiting (fast_slcan.READ_BYTES) */

/* Bytes read elsewhere (what python-can read while opening the port) appended: n, or -1 where they do not fit. */
static inline int rx_push(uint8_t *buffer, size_t *used, size_t capacity, const uint8_t *data, size_t n) {
    if (n > capacity - *used) return -1;
    memcpy(buffer + *used, data, n);
    *used += n;
    return (int)n;
}

/* One read of what waits on the descriptor: > 0 bytes taken; 0 nothing waiting (EAGAIN, or the empty read of a tty
 * in raw mode with VMIN = 0, as fast_slcan._read_waiting) or no room; −errno for a failed read (EIO: the device is
 * gone). Each path takes whole units out of its buffer, so there is always room while its units are bounded. */
static inline int rx_read_fd(uint8_t *buffer, size_t *used, size_t capacity, int fd) {
    size_t room = capacity - *used;
    if (room > RX_READ_BYTES) room = RX_READ_BYTES;
    if (room == 0) return 0;
    ssize_t n = read(fd, buffer + *used, room);
    if (n > 0) {
        *used += (size_t)n;
        return (int)n;
    }
    if (n == 0 || errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) return 0;
    return -errno;
}

#endif
