"""The project's CAN frames, from ``imuedge.dbc`` through cantools (the codec is built and checked once,
when the database loads).

IMU samples travel as two frames — IMU_GYRO then IMU_ACCEL — carrying the same 4-bit counter, which
pairs the halves and reveals lost samples; IMU_ACCEL also carries the sensor clock (modulo 1024 ms,
0.25 ms steps) so a jump or reordering shows. Resolution 1e-4 rad/s (0.0057 °/s) over ±52 rad/s
(±3000 °/s) and 0.005 m/s² (0.5 mg) over ±163 m/s² (±16.7 g): finer than the sensors' noise,
wider than a racing quadrotor's range. Values beyond the range are sent at the limit (as a real
sensor saturates); the runtime counts a value at the limit as saturated.

The magnetometer travels as IMU_MAG (0.02 µT over ±2621 µT: Earth's field is 25–65 µT) at its own rate, before
the IMU sample it was taken at. J1939 has no magnetometer PGN (J1939-71 defines angular rate and acceleration
only): a J1939 source carries none, and the 9D attitude stage is refused with it.

Also SAE J1939 ARI (PGN 61482) and ACCS (PGN 61485) from an off-the-shelf IMU, any source address.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import can
import cantools
import cantools.j1939
import numpy as np

from imuedge.core.errors import ProtocolError
from imuedge.core.protocol.signal_packer import SignalPacker

DBC_PATH = Path(__file__).with_name("imuedge.dbc")

# Decoded frame kinds (small ints: compared on every frame)
GYRO, ACCEL, DVL, J1939_RATE, J1939_ACCEL, OUTPUT, MAG = range(7)
J1939_FIRST_INVALID_RAW = 0xFB00  # SAE J1939-71: 0xFB00… reserved, 0xFE00… error, 0xFF00… not available
_MAX_REMEMBERED_IDS = 4096  # extended ids whose PGN has been looked up (bounded: a noisy bus must not grow it)


@cache
def load_database(dbc_path: str = str(DBC_PATH)) -> cantools.database.can.Database:
    """``imuedge.dbc``, parsed once per process."""
    return cantools.database.load_file(dbc_path)


def signal_range(message, signal: str) -> tuple[float, float]:
    """[minimum, maximum] of a signal as the DBC states it."""
    s = message.get_signal_by_name(signal)
    return float(s.minimum), float(s.maximum)


def signal_step(message, signal: str) -> float:
    """One bit of a signal (its DBC scale)."""
    return float(message.get_signal_by_name(signal).conversion.scale)


def j1939_pgn(arbitration_id: int) -> int:
    """PGN of a 29-bit J1939 identifier (cantools' own extraction: PDU1 drops the destination, PDU2 keeps it)."""
    return cantools.j1939.pgn_from_frame_id(arbitration_id & 0x1FFFFFFF)


def j1939_axis_names() -> tuple[list[str], list[str]]:
    """(ARI rate signals, ACCS acceleration signals) as ``imuedge.dbc`` names them."""
    db = load_database()
    return ([s.name for s in db.get_message_by_name("J1939_ARI").signals],
            [s.name for s in db.get_message_by_name("J1939_ACCS").signals])


def bad_dlc_message(name: str, frame_id: int, dlc: int, expected: int, remote: bool = False) -> str:
    """A frame of a known id with the wrong length, in words (the decoders' bad_dlc detail); a remote frame carries
    no data whatever its DLC says."""
    got = f"a remote frame (DLC {dlc}, no data)" if remote else f"DLC {dlc}"
    return f"{name} (0x{frame_id:X}): {got}, expected {expected} data bytes"


def _floats(values) -> list[float]:
    """Python floats of a numpy array (one C call) or a sequence: min/max on numpy scalars cost 1 µs each."""
    return values.tolist() if hasattr(values, "tolist") else [float(v) for v in values]


class CanCodec:
    """Encode and decode every frame of ``imuedge.dbc``; every limit, resolution and PGN comes from it."""

    def __init__(self, dbc_path: str | Path = DBC_PATH):
        self.db = load_database(str(dbc_path))
        m = self.db.get_message_by_name
        self.gyro, self.accel, self.dvl, self.mag = m("IMU_GYRO"), m("IMU_ACCEL"), m("DVL_VELOCITY"), m("IMU_MAG")
        self.rate, self.attitude, self.position, self.health = (
            m("IMUEDGE_RATE"), m("IMUEDGE_ATTITUDE"), m("IMUEDGE_POSITION"), m("IMUEDGE_HEALTH"))
        self.ari, self.accs = m("J1939_ARI"), m("J1939_ACCS")
        self.counter_modulo = int(signal_range(self.gyro, "counter")[1]) + 1
        sample_time_max_ms = signal_range(self.accel, "sample_time")[1]
        self.sample_time_step_ms = signal_step(self.accel, "sample_time")
        self.sample_time_modulo_ms = sample_time_max_ms + self.sample_time_step_ms
        self._sample_time_steps = int(round(self.sample_time_modulo_ms / self.sample_time_step_ms))
        self.gyro_limit_rad_s = self._symmetric_limit(self.gyro, "gyr_x")
        self.accel_limit_m_s2 = self._symmetric_limit(self.accel, "acc_x")
        self.gyro_step_rad_s, self.accel_step_m_s2 = signal_step(self.gyro, "gyr_x"), signal_step(self.accel, "acc_x")
        self.dvl_velocity_range_m_s, self.dvl_altitude_range_m = signal_range(self.dvl, "vel_x"), signal_range(self.dvl, "altitude")
        self.position_range_m = signal_range(self.position, "pos_e")
        self.mag_range_uT = signal_range(self.mag, "mag_x")
        self.quat_range = signal_range(self.attitude, "q_w")
        self.j1939_rate_range_deg_s = signal_range(self.ari, "roll_rate")
        self.j1939_accel_range_m_s2 = signal_range(self.accs, "vertical_acc")
        self.j1939_rate_invalid_from_deg_s = self._raw_to_value(self.ari, "roll_rate", J1939_FIRST_INVALID_RAW)
        self.j1939_accel_invalid_from_m_s2 = self._raw_to_value(self.accs, "vertical_acc", J1939_FIRST_INVALID_RAW)
        self.pgn_ari, self.pgn_accs = j1939_pgn(self.ari.frame_id), j1939_pgn(self.accs.frame_id)
        mode = self.health.get_signal_by_name("mode")
        self.health_modes = {str(name): int(code) for code, name in mode.choices.items()}
        self._kind_by_id = {self.gyro.frame_id: GYRO, self.accel.frame_id: ACCEL, self.dvl.frame_id: DVL,
                            self.mag.frame_id: MAG}
        self._output_ids = {x.frame_id for x in (self.rate, self.attitude, self.position, self.health)}
        self._kind_by_extended_id: dict[int, int | None] = {}
        # the per-frame path packs and unpacks with integer shifts (signal_packer.py; equal to cantools' bytes)
        self._pack_rate = SignalPacker(self.rate, ("counter", "gyr_x", "gyr_y", "gyr_z"))
        self._pack_attitude = SignalPacker(self.attitude, ("q_w", "q_x", "q_y", "q_z"))
        self._pack_position = SignalPacker(self.position, ("counter", "pos_e", "pos_n", "pos_u"))
        self._unpack = {GYRO: SignalPacker(self.gyro), ACCEL: SignalPacker(self.accel), DVL: SignalPacker(self.dvl),
                        MAG: SignalPacker(self.mag), J1939_RATE: SignalPacker(self.ari), J1939_ACCEL: SignalPacker(self.accs)}

    @staticmethod
    def _symmetric_limit(message, signal: str) -> float:
        low, high = signal_range(message, signal)
        return min(abs(low), abs(high))

    @staticmethod
    def _raw_to_value(message, signal: str, raw: int) -> float:
        s = message.get_signal_by_name(signal)
        return raw * float(s.conversion.scale) + float(s.offset)

    # --- IMU / DVL node -------------------------------------------------------------------
    def encode_imu(self, counter: int, gyr_rad_s, acc_m_s2, sample_time_s: float) -> tuple[can.Message, can.Message]:
        g = np.clip(gyr_rad_s, -self.gyro_limit_rad_s, self.gyro_limit_rad_s)
        a = np.clip(acc_m_s2, -self.accel_limit_m_s2, self.accel_limit_m_s2)
        c = counter % self.counter_modulo
        # to the field's step first, then modulo: every time (a jittery stamp just under the rollover included)
        # lands on one of the field's values, never past its range
        steps = round(sample_time_s * 1000.0 / self.sample_time_step_ms) % self._sample_time_steps
        t_ms = steps * self.sample_time_step_ms
        gyro = self.gyro.encode({"counter": c, "gyr_x": g[0], "gyr_y": g[1], "gyr_z": g[2]})
        accel = self.accel.encode({"counter": c, "acc_x": a[0], "acc_y": a[1], "acc_z": a[2], "sample_time": t_ms})
        return (can.Message(arbitration_id=self.gyro.frame_id, data=gyro, is_extended_id=False),
                can.Message(arbitration_id=self.accel.frame_id, data=accel, is_extended_id=False))

    def encode_dvl(self, counter: int, valid: bool, vel_body_m_s, altitude_m: float) -> can.Message:
        v = np.nan_to_num(np.clip(vel_body_m_s, *self.dvl_velocity_range_m_s)) if valid else np.zeros(3)
        alt = float(np.clip(np.nan_to_num(altitude_m), *self.dvl_altitude_range_m))
        data = self.dvl.encode({"counter": counter % self.counter_modulo, "valid": int(valid), "vel_x": v[0], "vel_y": v[1],
                                "vel_z": v[2], "altitude": alt})
        return can.Message(arbitration_id=self.dvl.frame_id, data=data, is_extended_id=False)

    def encode_mag(self, counter: int, mag_uT) -> can.Message:
        """A magnetometer reading (µT, body), clipped to the frame's range, for the IMU sample ``counter``."""
        m = np.clip(mag_uT, *self.mag_range_uT)
        data = self.mag.encode({"counter": counter % self.counter_modulo, "mag_x": m[0], "mag_y": m[1], "mag_z": m[2]})
        return can.Message(arbitration_id=self.mag.frame_id, data=data, is_extended_id=False)

    def encode_j1939(self, gyr_deg_s: dict[str, float], acc_m_s2: dict[str, float], source_address: int = 0x80
                     ) -> tuple[can.Message, can.Message]:
        """ARI and ACCS from {pitch_rate, roll_rate, yaw_rate} deg/s and {lateral_acc, longitudinal_acc, vertical_acc}."""
        ari = self.ari.encode({k: float(np.clip(v, *self.j1939_rate_range_deg_s)) for k, v in gyr_deg_s.items()}, padding=True)
        accs = self.accs.encode({k: float(np.clip(v, *self.j1939_accel_range_m_s2)) for k, v in acc_m_s2.items()}, padding=True)
        return (can.Message(arbitration_id=(self.ari.frame_id & ~0xFF) | source_address, data=ari, is_extended_id=True),
                can.Message(arbitration_id=(self.accs.frame_id & ~0xFF) | source_address, data=accs, is_extended_id=True))

    # --- runtime outputs ------------------------------------------------------------------
    def encode_outputs(self, counter: int, rate_rad_s, quat_wxyz, position_m) -> list[can.Message]:
        """The rate, attitude and (where known) position frames; values clipped to the DBC's ranges."""
        return [can.Message(arbitration_id=frame_id, data=data, is_extended_id=False)
                for frame_id, data in self.output_payloads(counter, rate_rad_s, quat_wxyz, position_m)]

    def output_payloads(self, counter: int, rate_rad_s, quat_wxyz, position_m) -> list[tuple[int, bytes]]:
        """``encode_outputs`` as (standard frame id, data) pairs: what the slcan path writes, with no
        ``can.Message`` built per frame (three a sample at 500 Hz)."""
        limit = self.gyro_limit_rad_s
        r = [min(max(x, -limit), limit) for x in _floats(rate_rad_s)]
        c = counter % self.counter_modulo
        q_low, q_high = self.quat_range
        q = [min(max(x, q_low), q_high) for x in _floats(quat_wxyz)]
        payloads = [(self.rate.frame_id, self._pack_rate.encode((c, *r))),
                    (self.attitude.frame_id, self._pack_attitude.encode(q))]
        if position_m is not None:
            p_low, p_high = self.position_range_m
            p = [min(max(x, p_low), p_high) for x in _floats(position_m)]
            payloads.append((self.position.frame_id, self._pack_position.encode((c, *p))))
        return payloads

    def health_payload(self, mode: str, last_fault: int, frames_ok: int, faults: int, latency_us: float,
                       state_resets: int) -> tuple[int, bytes]:
        """The health frame as a (standard frame id, data) pair, like ``output_payloads``."""
        data = self.health.encode({"mode": self.health_modes[mode], "last_fault": last_fault, "frames_ok": frames_ok % 65536,
                                   "faults": faults % 65536, "latency": int(min(max(latency_us, 0), 65535)),
                                   "state_resets": state_resets % 256})
        return self.health.frame_id, data

    # --- decoding -------------------------------------------------------------------------
    def kind(self, msg: can.Message) -> int | None:
        """Frame kind of ``msg``, None for an id this runtime does not read."""
        if msg.is_extended_id:
            return self._extended_kind(msg.arbitration_id)
        if msg.arbitration_id in self._output_ids:
            return OUTPUT
        return self._kind_by_id.get(msg.arbitration_id)

    def _extended_kind(self, arbitration_id: int) -> int | None:
        """J1939 ARI / ACCS from any source address; the PGN lookup (cantools, ~27 µs) is done once per id."""
        kind = self._kind_by_extended_id.get(arbitration_id, -1)
        if kind != -1:
            return kind
        pgn = j1939_pgn(arbitration_id)
        kind = J1939_RATE if pgn == self.pgn_ari else J1939_ACCEL if pgn == self.pgn_accs else None
        if len(self._kind_by_extended_id) < _MAX_REMEMBERED_IDS:
            self._kind_by_extended_id[arbitration_id] = kind
        return kind

    def decode(self, kind: int, msg: can.Message) -> dict[str, float]:
        """Signals of a frame of known kind; ProtocolError on a wrong length."""
        packer = self._unpack[kind]
        if msg.dlc != packer.length or len(msg.data) != packer.length:
            raise ProtocolError(bad_dlc_message(packer.name, msg.arbitration_id, msg.dlc, packer.length, msg.is_remote_frame))
        return packer.decode(msg.data)

    def decode_output(self, msg: can.Message) -> tuple[str, dict[str, float]]:
        """(message name, signals) of a runtime output frame (for consumers and tests)."""
        message = self.db.get_message_by_frame_id(msg.arbitration_id)
        return message.name, message.decode(bytes(msg.data), decode_choices=False)
