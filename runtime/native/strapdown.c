/* The strapdown steps in plain doubles, the same operations in the same order as the Python reference
 * (core/attitude_step.py, core/window_increments.py, core/mahony_filter.py): built with -ffp-contract=off, so
 * every result is the double Python computes. */
#include <math.h>

#include "strapdown.h"

#define IE_API __attribute__((visibility("default")))

/* q ← normalise(q ⊗ d) in place: the product and normalisation both attitude stages end with */
static void multiply_normalise(double *q, double dw, double dx, double dy, double dz) {
    double w = q[0], x = q[1], y = q[2], z = q[3];
    double nw = w * dw - x * dx - y * dy - z * dz;
    double nx = w * dx + x * dw + y * dz - z * dy;
    double ny = w * dy - x * dz + y * dw + z * dx;
    double nz = w * dz + x * dy - y * dx + z * dw;
    double norm = sqrt(nw * nw + nx * nx + ny * ny + nz * nz);
    q[0] = nw / norm, q[1] = nx / norm, q[2] = ny / norm, q[3] = nz / norm;
}

/* q ← normalise(q ⊗ exp(ω·dt)) in place; q = [w, x, y, z] */
IE_API void ie_integrate_attitude(double *q, double wx, double wy, double wz, double dt_s) {
    double rx = wx * dt_s, ry = wy * dt_s, rz = wz * dt_s;
    double angle = sqrt(rx * rx + ry * ry + rz * rz);
    double half = 0.5 * angle;
    double ew, ex, ey, ez;
    if (angle > 1e-12) {
        double s = sin(half) / angle;
        ew = cos(half), ex = rx * s, ey = ry * s, ez = rz * s;
    } else {
        ew = 1.0 - half * half / 2.0, ex = 0.5 * rx, ey = 0.5 * ry, ez = 0.5 * rz;
    }
    multiply_normalise(q, ew, ex, ey, ez);
}

/* R(q)·v for a unit quaternion q = [w, x, y, z]: v + w·t + u × t with t = 2·u × v */
void ie_rotate(const double *q, double vx, double vy, double vz, double *out) {
    double w = q[0], x = q[1], y = q[2], z = q[3];
    double tx = 2.0 * (y * vz - z * vy), ty = 2.0 * (z * vx - x * vz), tz = 2.0 * (x * vy - y * vx);
    out[0] = vx + w * tx + (y * tz - z * ty);
    out[1] = vy + w * ty + (z * tx - x * tz);
    out[2] = vz + w * tz + (x * ty - y * tx);
}

/* WindowPreintegrator.add (core/window_increments.py): one sample held over dt_s, body frame at the window's start */
IE_API void ie_preintegrate(double *dq, double *dv, double *dp, double wx, double wy, double wz, double ax, double ay,
                            double az, double dt_s) {
    double f[3];
    ie_rotate(dq, ax, ay, az, f);
    double half_dt2 = 0.5 * dt_s * dt_s;
    dp[0] += dv[0] * dt_s + f[0] * half_dt2;
    dp[1] += dv[1] * dt_s + f[1] * half_dt2;
    dp[2] += dv[2] * dt_s + f[2] * half_dt2;
    dv[0] += f[0] * dt_s;
    dv[1] += f[1] * dt_s;
    dv[2] += f[2] * dt_s;
    ie_integrate_attitude(dq, wx, wy, wz, dt_s);
}

/* MahonyFilter.update (core/mahony_filter.py): q and the integral term (rad/s) in place */
IE_API void ie_mahony_update(double *q, double *integral, double kp, double ki, double gx, double gy, double gz, double ax,
                             double ay, double az, double dt) {
    double w = q[0], x = q[1], y = q[2], z = q[3];
    double norm = sqrt(ax * ax + ay * ay + az * az);
    if (norm > 0.0) {
        ax = ax / norm, ay = ay / norm, az = az / norm;
        /* estimated world "up" in the body frame: third row of R(q) */
        double vx = 2.0 * (x * z - w * y);
        double vy = 2.0 * (w * x + y * z);
        double vz = w * w - x * x - y * y + z * z;
        double ex = ay * vz - az * vy, ey = az * vx - ax * vz, ez = ax * vy - ay * vx;
        integral[0] += ki * ex * dt;
        integral[1] += ki * ey * dt;
        integral[2] += ki * ez * dt;
        gx += kp * ex + integral[0];
        gy += kp * ey + integral[1];
        gz += kp * ez + integral[2];
    }
    /* exact quaternion exponential of the corrected rate over dt */
    double hx = 0.5 * gx * dt, hy = 0.5 * gy * dt, hz = 0.5 * gz * dt;
    double half = sqrt(hx * hx + hy * hy + hz * hz);
    double c = cos(half);
    double s = half > 1e-12 ? sin(half) / half : 1.0;
    multiply_normalise(q, c, s * hx, s * hy, s * hz);
}
