"""Frames in, whole IMU samples out: pair the halves, place the sample in the sequence, check its values.

One decoder per wire protocol; each fills the same preallocated ``ImuSample`` / ``DvlMeasurement`` and
returns what the frame completed: that sample, that measurement, or None. Faults are counted in ``Health``;
rejected frames never reach the model.
"""

from __future__ import annotations

from math import isfinite

import numpy as np

from imuedge.core.errors import ProtocolError
from imuedge.core.protocol import can_frames as cf
from imuedge.core.protocol.mavlink_frames import (
    CORRECTED_IMU_ID,
    HIGHRES_IMU_ACC_GYRO_FIELDS,
    HIGHRES_IMU_MAG_FIELDS,
    SENSOR_IMU_ID,
    UT_PER_GAUSS,
    frd_to_flu,
)
from imuedge.runtime.sample_sequence import DUPLICATE, SampleSequence

_NO_CLOCK = float("nan")
NOTHING = None  # the frame completed nothing (half a sample, a rejected or foreign frame)


class ImuSample:
    """The sample just completed (overwritten in place: no allocation per frame)."""

    def __init__(self):
        self.gyr_rad_s = np.zeros(3)
        self.acc_m_s2 = np.zeros(3)
        self.periods_since_last = 1  # sample periods since the previous accepted sample (> 1: samples were lost)
        self.counter = 0
        self.arrival_s = 0.0
        self.clock_s = float("nan")  # the sensor's clock for this sample (s; modulo its rollover on CAN), NaN: none
        self.mag_uT = np.full(3, np.nan)  # the magnetometer reading taken with this sample (µT, body); NaN: none


class DvlMeasurement:
    def __init__(self):
        self.vel_body_m_s = np.zeros(3)
        self.valid = False


def _accept(sample: ImuSample, sequence: SampleSequence, health, counter, clock_s, arrival_s) -> ImuSample | None:
    sample.mag_uT[:] = np.nan  # none until a decoder attaches the reading that came with this sample
    periods = sequence.place(counter, clock_s, arrival_s)
    if periods <= 0:
        health.fault("duplicate" if periods == DUPLICATE else "out_of_order")
        return NOTHING
    if periods > 1:
        health.fault("lost_samples", periods - 1)
    sample.periods_since_last, sample.counter, sample.arrival_s = periods, counter if counter is not None else 0, arrival_s
    sample.clock_s = clock_s if clock_s is not None else _NO_CLOCK
    health.event("samples_ok")
    return sample


class CanImuDecoder:
    """The project's IMU_GYRO/IMU_ACCEL/DVL_VELOCITY frames, or J1939 ARI + ACCS."""

    def __init__(self, codec: cf.CanCodec, period_s: float, health, protocol: str = "imuedge",
                 j1939_gyro_axes=("roll_rate", "pitch_rate", "yaw_rate"), j1939_gyro_signs=(1, 1, 1),
                 j1939_accel_axes=("longitudinal_acc", "lateral_acc", "vertical_acc"), j1939_accel_signs=(1, 1, 1)):
        self.codec, self.health, self.protocol = codec, health, protocol
        self.sample, self.dvl = ImuSample(), DvlMeasurement()
        j1939 = protocol == "j1939"
        self.sequence = SampleSequence(period_s, None if j1939 else codec.counter_modulo,
                                       None if j1939 else codec.sample_time_modulo_ms / 1000.0, health)
        self._pending_gyro = None  # counter of a gyro half waiting for its accel half (imuedge), True (J1939)
        self._pending = np.zeros(3)
        self._pending_mag_uT = np.full(3, np.nan)  # IMU_MAG's reading, attached to the next sample completed
        self._pending_mag_counter = -1
        # a value within one bit of the DBC's range limit is the sensor (or the encoder) clipping
        self._gyro_saturation = codec.gyro_limit_rad_s - codec.gyro_step_rad_s
        self._accel_saturation = codec.accel_limit_m_s2 - codec.accel_step_m_s2
        # J1939 raw values from 0xFB00 up are reserved / error / not available, never a measurement
        self._j1939_rate_invalid_deg_s = codec.j1939_rate_invalid_from_deg_s
        self._j1939_accel_invalid_m_s2 = codec.j1939_accel_invalid_from_m_s2
        self._j1939 = (list(j1939_gyro_axes), np.asarray(j1939_gyro_signs, float), list(j1939_accel_axes),
                       np.asarray(j1939_accel_signs, float))

    def on_frame(self, msg, arrival_s: float) -> ImuSample | DvlMeasurement | None:
        # Sequence by the bus's receive timestamp where the interface gives one (socketcan: the kernel's; virtual:
        # the send time), not by when this loop got round to reading it: a loop that was busy for most of a clock
        # rollover then reads a backlog, and read times would make a phantom gap of one rollover out of it.
        arrival_s = msg.timestamp or arrival_s
        self.health.event("frames_in")
        kind = self.codec.kind(msg)
        if kind is None:
            self.health.fault("unknown_id", detail=f"0x{msg.arbitration_id:X}")
            return NOTHING
        if kind == cf.OUTPUT:  # our own outputs on a shared bus
            self.health.event("ignored_output_frames")
            return NOTHING
        try:
            signals = self.codec.decode(kind, msg)
        except ProtocolError as exc:
            self.health.fault("bad_dlc", detail=str(exc))
            return NOTHING
        if kind == cf.GYRO:
            return self._on_gyro(signals)
        if kind == cf.ACCEL:
            return self._on_accel(signals, arrival_s)
        if kind == cf.DVL:
            return self._on_dvl(signals)
        if kind == cf.MAG:
            return self.take_mag(int(signals["counter"]), (signals["mag_x"], signals["mag_y"], signals["mag_z"]))
        if self.protocol != "j1939":
            self.health.fault("unknown_id", detail="J1939 frame while protocol is imuedge")
            return NOTHING
        return self._on_j1939(kind, signals, arrival_s)

    def _on_gyro(self, s) -> None:
        if self._pending_gyro is not None:
            self.health.fault("missing_half", detail=f"no IMU_ACCEL for counter {self._pending_gyro}")
        self._pending_gyro = int(s["counter"])
        self._pending[:] = (s["gyr_x"], s["gyr_y"], s["gyr_z"])
        return NOTHING

    def _on_accel(self, s, arrival_s: float) -> ImuSample | None:
        counter = int(s["counter"])
        if self._pending_gyro != counter:
            self.health.fault("missing_half", detail=f"no IMU_GYRO for counter {counter}")
            self._pending_gyro = None
            return NOTHING
        self._pending_gyro = None
        g, ax, ay, az = self._pending, s["acc_x"], s["acc_y"], s["acc_z"]
        saturated = (max(abs(g[0]), abs(g[1]), abs(g[2])) >= self._gyro_saturation
                     or max(abs(ax), abs(ay), abs(az)) >= self._accel_saturation)
        return self.take_paired(counter, s["sample_time"] / 1000.0, arrival_s, saturated, g, (ax, ay, az))

    def take_paired(self, counter: int, clock_s: float, arrival_s: float, saturated: bool, gyr_rad_s, acc_m_s2
                    ) -> ImuSample | None:
        """A whole sample, both halves paired (here, or by the compiled path): placed in the sequence, and its
        values taken unless one is clipped."""
        result = _accept(self.sample, self.sequence, self.health, counter, clock_s, arrival_s)
        if self._pending_mag_counter >= 0:
            if result is not None and self._pending_mag_counter == counter:
                self.sample.mag_uT[:] = self._pending_mag_uT
            self._pending_mag_counter = -1  # a reading of another sample (its sample lost) is not this one's
        if result is not None:
            if saturated:
                self.health.fault("saturated")  # a clipped value is not the motion: the last sample is held instead
                return result
            self.sample.gyr_rad_s[:] = gyr_rad_s
            self.sample.acc_m_s2[:] = acc_m_s2
        return result

    def take_mag(self, counter: int, mag_uT) -> None:
        """IMU_MAG (here, or from the compiled path): held for the sample ``counter``, which comes next."""
        self.health.event("mag_frames")
        self._pending_mag_uT[:] = mag_uT
        self._pending_mag_counter = counter
        return NOTHING

    def _on_dvl(self, s) -> DvlMeasurement:
        return self.take_dvl(bool(s["valid"]), (s["vel_x"], s["vel_y"], s["vel_z"]))

    def take_dvl(self, valid: bool, vel_body_m_s) -> DvlMeasurement:
        self.health.event("dvl_frames")
        self.dvl.valid = valid
        self.dvl.vel_body_m_s[:] = vel_body_m_s
        return self.dvl

    def _on_j1939(self, kind: int, s, arrival_s: float) -> ImuSample | None:
        gyro_axes, gyro_signs, accel_axes, accel_signs = self._j1939
        if kind == cf.J1939_RATE:
            values = np.array([s[a] for a in gyro_axes])
            if np.any(values >= self._j1939_rate_invalid_deg_s):
                self.health.fault("non_finite", detail="J1939 ARI reports not available")
                self._pending_gyro = None
                return NOTHING
            if self._pending_gyro is not None:
                self.health.fault("missing_half", detail="ARI without ACCS")
            self._pending[:] = np.deg2rad(values) * gyro_signs
            self._pending_gyro = True
            return NOTHING
        values = np.array([s[a] for a in accel_axes])
        if self._pending_gyro is None or np.any(values >= self._j1939_accel_invalid_m_s2):
            self.health.fault("missing_half" if self._pending_gyro is None else "non_finite", detail="ACCS")
            self._pending_gyro = None
            return NOTHING
        self._pending_gyro = None
        return self.take_arrival_paired(arrival_s, self._pending, values * accel_signs)

    def take_arrival_paired(self, arrival_s: float, gyr_rad_s, acc_m_s2) -> ImuSample | None:
        """A whole J1939 sample, ARI and ACCS paired (here, or by the compiled path): no counter, no clock, so placed
        by its arrival alone."""
        result = _accept(self.sample, self.sequence, self.health, None, None, arrival_s)
        if result is not None:
            self.sample.gyr_rad_s[:] = gyr_rad_s
            self.sample.acc_m_s2[:] = acc_m_s2
        return result

    @property
    def j1939_axes(self):
        """(gyro axes, gyro signs, accel axes, accel signs): the ARI / ACCS signal of each body axis and its sign."""
        return self._j1939


class MavlinkImuDecoder:
    """HIGHRES_IMU of our IMU (``imu_id``, FRD body) → FLU samples, sequenced by time_usec. Another IMU on the link
    (another id) is counted and never reaches the estimator; a message whose ``fields_updated`` does not mark all
    three gyro and accel axes carries no new measurement of them: counted (``not_updated``), not integrated (the
    sequence then sees that sample as lost, and the gap policy bridges it)."""

    def __init__(self, period_s: float, health, gyro_range_rad_s: float = 35.0, accel_range_m_s2: float = 160.0,
                 imu_id: int = SENSOR_IMU_ID):
        self.health, self.imu_id = health, imu_id
        self.sample, self.dvl = ImuSample(), DvlMeasurement()
        self.sequence = SampleSequence(period_s, None, None, health)
        self._gyro_range, self._accel_range = gyro_range_rad_s, accel_range_m_s2
        self.use_values(np.zeros(9))

    def use_values(self, values: np.ndarray) -> None:
        """Where the message being decoded has its gyro, accel and magnetometer (9 float64, FRD, as sent): the
        compiled path hands a view of its event, so nothing is copied per sample."""
        self.values, self._gyro_acc, self._mag = values, values[:6], values[6:]

    def on_message(self, msg, arrival_s: float) -> ImuSample | None:
        """One message pymavlink parsed."""
        if msg.get_type() != "HIGHRES_IMU":
            self.health.event("frames_in")
            if msg.get_type() == "BAD_DATA":
                self.health.fault("bad_dlc", detail="unparseable MAVLink bytes")
            return NOTHING
        self.values[:] = (msg.xgyro, msg.ygyro, msg.zgyro, msg.xacc, msg.yacc, msg.zacc, msg.xmag, msg.ymag, msg.zmag)
        return self.on_highres_imu(msg.time_usec, msg.fields_updated, msg.id, arrival_s)

    def on_highres_imu(self, time_usec: int, fields_updated: int, imu_id: int, arrival_s: float) -> ImuSample | None:
        """One HIGHRES_IMU whose gyro, accel and magnetometer fields (FRD, as sent) are in ``values`` — put there by
        ``on_message`` from pymavlink's message, or by the compiled path (``values`` is then a view of its event)."""
        self.health.event("frames_in")
        if imu_id != self.imu_id:
            self.health.event("ignored_output_frames" if imu_id == CORRECTED_IMU_ID else "other_imu_frames")
            return NOTHING
        if fields_updated & HIGHRES_IMU_ACC_GYRO_FIELDS != HIGHRES_IMU_ACC_GYRO_FIELDS:
            self.health.fault("not_updated", detail=lambda: f"HIGHRES_IMU at {time_usec} us: fields_updated "
                              f"0x{fields_updated:X} does not mark every gyro and accel axis")
            return NOTHING
        # plain floats: six numbers checked and flipped cost less as Python floats than as numpy calls
        g0, g1, g2, a0, a1, a2 = self._gyro_acc.tolist()
        if not (isfinite(g0) and isfinite(g1) and isfinite(g2) and isfinite(a0) and isfinite(a1) and isfinite(a2)):
            self.health.fault("non_finite", detail=f"HIGHRES_IMU at {time_usec} us")
            return NOTHING
        result = _accept(self.sample, self.sequence, self.health, None, time_usec * 1e-6, arrival_s)
        if result is not None:
            if max(abs(g0), abs(g1), abs(g2)) >= self._gyro_range or max(abs(a0), abs(a1), abs(a2)) >= self._accel_range:
                self.health.fault("saturated")  # beyond the configured range: the last sample is held instead
                return result
            self.sample.gyr_rad_s[:] = (g0, -g1, -g2)  # FRD → FLU (frd_to_flu; the values are finite here)
            self.sample.acc_m_s2[:] = (a0, -a1, -a2)
            if fields_updated & HIGHRES_IMU_MAG_FIELDS == HIGHRES_IMU_MAG_FIELDS:
                self._take_mag(time_usec)
        return result

    def _take_mag(self, time_usec: int) -> None:
        """HIGHRES_IMU's magnetometer (gauss, FRD) where fields_updated marks all three axes new."""
        m = self._mag
        if not np.all(np.isfinite(m)):
            self.health.fault("non_finite", detail=f"HIGHRES_IMU magnetometer at {time_usec} us")
            return
        self.health.event("mag_frames")
        self.sample.mag_uT[:] = frd_to_flu(m) * UT_PER_GAUSS
