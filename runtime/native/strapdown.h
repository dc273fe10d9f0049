/* The strapdown steps (strapdown.c), for the compiled paths that call them. */
#ifndef IMUEDGE_STRAPDOWN_H
#define IMUEDGE_STRAPDOWN_H

void ie_integrate_attitude(double *q, double wx, double wy, double wz, double dt_s);
void ie_rotate(const double *q, double vx, double vy, double vz, double *out);
void ie_preintegrate(double *dq, double *dv, double *dp, double wx, double wy, double wz, double ax, double ay, double az,
                     double dt_s);
void ie_mahony_update(double *q, double *integral, double kp, double ki, double gx, double gy, double gz, double ax,
                      double ay, double az, double dt);

#endif
