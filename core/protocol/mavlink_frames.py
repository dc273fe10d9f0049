"""MAVLink 2 through pymavlink: HIGHRES_IMU in; HIGHRES_IMU with the corrected rate, ATTITUDE_QUATERNION
and LOCAL_POSITION_NED out.

MAVLink's frames are NED (world) and FRD (body); imuedge works in ENU / FLU inside. The conversion
happens here and only here: vectors FRD ↔ FLU flip y and z; positions NED ↔ ENU swap x/y and negate z;
the attitude becomes q_NED←FRD = q_NED←ENU ⊗ q_ENU←FLU ⊗ q_FLU←FRD.
"""

from __future__ import annotations

import math

import numpy as np

from imuedge.core.rotations import quat_multiply

HIGHRES_IMU_ACC_GYRO_FIELDS = 0x3F  # fields_updated bits: x/y/z acc, x/y/z gyro
HIGHRES_IMU_MAG_FIELDS = 0x1C0  # fields_updated bits: x/y/z mag (HIGHRES_IMU_UPDATED_XMAG … ZMAG)
UT_PER_GAUSS = 100.0  # HIGHRES_IMU's magnetometer is in gauss
SENSOR_IMU_ID = 0  # HIGHRES_IMU.id of the IMU the runtime reads by default (source.mavlink.imu_id)
CORRECTED_IMU_ID = 1  # HIGHRES_IMU.id of the corrected rate the runtime sends
_S = math.sqrt(0.5)
Q_NED_FROM_ENU = np.array([0.0, _S, _S, 0.0])
Q_FLU_FROM_FRD = np.array([0.0, 1.0, 0.0, 0.0])
_FLIP_YZ = np.array([1.0, -1.0, -1.0])


def frd_to_flu(vector) -> np.ndarray:
    """Body vector FRD → FLU (the same operation converts back)."""
    return np.asarray(vector, float) * _FLIP_YZ


def enu_to_ned(position_m) -> np.ndarray:
    p = np.asarray(position_m, float)
    return np.array([p[1], p[0], -p[2]])


def attitude_ned_frd(quat_enu_flu) -> np.ndarray:
    return quat_multiply(quat_multiply(Q_NED_FROM_ENU, np.asarray(quat_enu_flu, float)), Q_FLU_FROM_FRD)


def new_mavlink(file, system_id: int, component_id: int):
    """A pymavlink MAVLink 2 encoder/parser writing to ``file`` (anything with ``write``)."""
    from pymavlink.dialects.v20 import common as mavlink2  # imported here: a CAN-only runtime never loads it

    mav = mavlink2.MAVLink(file, srcSystem=system_id, srcComponent=component_id)
    mav.robust_parsing = True  # resynchronise on garbage instead of raising
    return mav


def send_imu(mav, time_usec: int, gyr_flu_rad_s, acc_flu_m_s2, fields_updated: int = HIGHRES_IMU_ACC_GYRO_FIELDS,
             imu_id: int = SENSOR_IMU_ID, mag_flu_uT=None) -> None:
    """One HIGHRES_IMU; ``mag_flu_uT`` (µT, FLU) where the magnetometer has a new reading: sent in gauss, its
    ``fields_updated`` bits set."""
    g, a = frd_to_flu(gyr_flu_rad_s), frd_to_flu(acc_flu_m_s2)
    m = (0.0, 0.0, 0.0)
    if mag_flu_uT is not None and np.all(np.isfinite(mag_flu_uT)):
        m = frd_to_flu(mag_flu_uT) / UT_PER_GAUSS
        fields_updated |= HIGHRES_IMU_MAG_FIELDS
    mav.highres_imu_send(int(time_usec), a[0], a[1], a[2], g[0], g[1], g[2], m[0], m[1], m[2], 0, 0, 0, 0,
                         fields_updated, id=imu_id)


def send_outputs(mav, time_usec: int, rate_flu_rad_s, acc_flu_m_s2, quat_enu_flu, position_enu_m) -> None:
    g, a = frd_to_flu(rate_flu_rad_s), frd_to_flu(acc_flu_m_s2)
    mav.highres_imu_send(int(time_usec), a[0], a[1], a[2], g[0], g[1], g[2], 0, 0, 0, 0, 0, 0, 0,
                         HIGHRES_IMU_ACC_GYRO_FIELDS, id=CORRECTED_IMU_ID)
    q = attitude_ned_frd(quat_enu_flu)
    time_boot_ms = int(time_usec // 1000) & 0xFFFFFFFF
    mav.attitude_quaternion_send(time_boot_ms, q[0], q[1], q[2], q[3], g[0], g[1], g[2])
    if position_enu_m is not None:
        p = enu_to_ned(position_enu_m)
        mav.local_position_ned_send(time_boot_ms, p[0], p[1], p[2], 0.0, 0.0, 0.0)
