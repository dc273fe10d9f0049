"""The project's CAN frames, from ``imuedge.dbc`` through cantools (the codec is built and checked once,
when the database loads).

IMU samples travel as two frames — IMU_GYRO then IMU_ACCEL — carrying the same 4-bit counter, which
pairs the halves and reveals lost samples; IMU_ACCEL also carries the sensor clock (modulo 1024 ms,
0.25 ms steps) so a jump or reordering shows. Resolution 1e-4 rad/s (0.0057 °/s) over ±52 rad/s
(±3000 °/s) and 0.005 m/s² (0.5 mg) over ±163 m/s² (±16.7 g): finer than the sensors' noise,
wider than a racing quadrotor's range. Values beyond the range are sent at the limit (as a real
sensor saturates); the runtime counts a value at the limit as saturated.

Also SAE J1939 ARI (PGN 61482) and ACCS (PGN 61485) from an off-the-shelf IMU, any source address.
"""

from __future__ import annotations

from pathlib import Path

import can
import cantools
import numpy as np

from imuedge.errors import ProtocolError

DBC_PATH = Path(__file__).with_name("imuedge.dbc")
COUNTER_MODULO = 16
SAMPLE_TIME_MODULO_MS = 1024.0
J1939_PGN_ARI = 61482
J1939_PGN_ACCS = 61485
HEALTH_MODES = {"init": 0, "calibrating": 1, "running": 2, "fallback": 3, "stale": 4}

# Decoded frame kinds (small ints: compared on every frame)
GYRO, ACCEL, DVL, J1939_RATE, J1939_ACCEL, OUTPUT = range(6)


def j1939_pgn(arbitration_id: int) -> int:
    """PGN of a 29-bit J1939 identifier (PDU2 format: PF ≥ 240 keeps the group extension)."""
    pf = (arbitration_id >> 16) & 0xFF
    pgn = (arbitration_id >> 8) & 0x3FF00
    return pgn | ((arbitration_id >> 8) & 0xFF) if pf >= 240 else pgn


class CanCodec:
    """Encode and decode every frame of ``imuedge.dbc``."""

    def __init__(self, dbc_path: str | Path = DBC_PATH):
        self.db = cantools.database.load_file(str(dbc_path))
        m = self.db.get_message_by_name
        self.gyro, self.accel, self.dvl = m("IMU_GYRO"), m("IMU_ACCEL"), m("DVL_VELOCITY")
        self.rate, self.attitude, self.position, self.health = (
            m("IMUEDGE_RATE"), m("IMUEDGE_ATTITUDE"), m("IMUEDGE_POSITION"), m("IMUEDGE_HEALTH"))
        self.ari, self.accs = m("J1939_ARI"), m("J1939_ACCS")
        self._kind_by_id = {self.gyro.frame_id: GYRO, self.accel.frame_id: ACCEL, self.dvl.frame_id: DVL}
        self._output_ids = {x.frame_id for x in (self.rate, self.attitude, self.position, self.health)}
        self.gyro_limit_rad_s = self._limit(self.gyro, "gyr_x")
        self.accel_limit_m_s2 = self._limit(self.accel, "acc_x")

    @staticmethod
    def _limit(message, signal: str) -> float:
        s = message.get_signal_by_name(signal)
        return float(min(abs(s.minimum), abs(s.maximum)))

    # --- IMU / DVL node -------------------------------------------------------------------
    def encode_imu(self, counter: int, gyr_rad_s, acc_m_s2, sample_time_s: float) -> tuple[can.Message, can.Message]:
        g = np.clip(gyr_rad_s, -self.gyro_limit_rad_s, self.gyro_limit_rad_s)
        a = np.clip(acc_m_s2, -self.accel_limit_m_s2, self.accel_limit_m_s2)
        c = counter % COUNTER_MODULO
        t_ms = (sample_time_s * 1000.0) % SAMPLE_TIME_MODULO_MS
        t_ms = 0.0 if t_ms > SAMPLE_TIME_MODULO_MS - 0.125 else t_ms  # would round to 1024 → wraps to 0
        gyro = self.gyro.encode({"counter": c, "gyr_x": g[0], "gyr_y": g[1], "gyr_z": g[2]})
        accel = self.accel.encode({"counter": c, "acc_x": a[0], "acc_y": a[1], "acc_z": a[2], "sample_time": t_ms})
        return (can.Message(arbitration_id=self.gyro.frame_id, data=gyro, is_extended_id=False),
                can.Message(arbitration_id=self.accel.frame_id, data=accel, is_extended_id=False))

    def encode_dvl(self, counter: int, valid: bool, vel_body_m_s, altitude_m: float) -> can.Message:
        v = np.nan_to_num(np.clip(vel_body_m_s, -32.768, 32.767)) if valid else np.zeros(3)
        alt = float(np.clip(np.nan_to_num(altitude_m), 0.0, 63.75))
        data = self.dvl.encode({"counter": counter % COUNTER_MODULO, "valid": int(valid), "vel_x": v[0], "vel_y": v[1],
                                "vel_z": v[2], "altitude": alt})
        return can.Message(arbitration_id=self.dvl.frame_id, data=data, is_extended_id=False)

    def encode_j1939(self, gyr_deg_s: dict[str, float], acc_m_s2: dict[str, float], source_address: int = 0x80
                     ) -> tuple[can.Message, can.Message]:
        """ARI and ACCS from {pitch_rate, roll_rate, yaw_rate} deg/s and {lateral_acc, longitudinal_acc, vertical_acc}."""
        ari = self.ari.encode({k: float(np.clip(v, -250.0, 261.99)) for k, v in gyr_deg_s.items()}, padding=True)
        accs = self.accs.encode({k: float(np.clip(v, -320.0, 335.35)) for k, v in acc_m_s2.items()}, padding=True)
        return (can.Message(arbitration_id=(self.ari.frame_id & ~0xFF) | source_address, data=ari, is_extended_id=True),
                can.Message(arbitration_id=(self.accs.frame_id & ~0xFF) | source_address, data=accs, is_extended_id=True))

    # --- runtime outputs ------------------------------------------------------------------
    def encode_outputs(self, counter: int, rate_rad_s, quat_wxyz, position_m) -> list[can.Message]:
        limit = self.gyro_limit_rad_s
        r = [min(max(float(x), -limit), limit) for x in rate_rad_s]
        c = counter % COUNTER_MODULO
        q = [min(max(float(x), -1.0), 1.0) for x in quat_wxyz]
        frames = [(self.rate, {"counter": c, "gyr_x": r[0], "gyr_y": r[1], "gyr_z": r[2]}),
                  (self.attitude, {"q_w": q[0], "q_x": q[1], "q_y": q[2], "q_z": q[3]})]
        if position_m is not None:
            p = [min(max(float(x), -5242.88), 5242.87) for x in position_m]
            frames.append((self.position, {"counter": c, "pos_e": p[0], "pos_n": p[1], "pos_u": p[2]}))
        # values are clipped above, so cantools' per-signal range check (a third of the encode time) is skipped
        return [can.Message(arbitration_id=m.frame_id, data=m.encode(v, strict=False), is_extended_id=False) for m, v in frames]

    def encode_health(self, mode: str, last_fault: int, frames_ok: int, faults: int, latency_us: float,
                      state_resets: int) -> can.Message:
        data = self.health.encode({"mode": HEALTH_MODES[mode], "last_fault": last_fault, "frames_ok": frames_ok % 65536,
                                   "faults": faults % 65536, "latency": int(min(max(latency_us, 0), 65535)),
                                   "state_resets": state_resets % 256})
        return can.Message(arbitration_id=self.health.frame_id, data=data, is_extended_id=False)

    # --- decoding -------------------------------------------------------------------------
    def kind(self, msg: can.Message) -> int | None:
        """Frame kind of ``msg``, None for an id this runtime does not read."""
        if msg.is_extended_id:
            pgn = j1939_pgn(msg.arbitration_id)
            return J1939_RATE if pgn == J1939_PGN_ARI else J1939_ACCEL if pgn == J1939_PGN_ACCS else None
        if msg.arbitration_id in self._output_ids:
            return OUTPUT
        return self._kind_by_id.get(msg.arbitration_id)

    def decode(self, kind: int, msg: can.Message) -> dict[str, float]:
        """Signals of a frame of known kind; ProtocolError on a wrong length."""
        message = {GYRO: self.gyro, ACCEL: self.accel, DVL: self.dvl, J1939_RATE: self.ari, J1939_ACCEL: self.accs}[kind]
        if msg.dlc != message.length or len(msg.data) != message.length:
            raise ProtocolError(f"{message.name} (0x{msg.arbitration_id:X}): DLC {msg.dlc}, expected {message.length}")
        return message.decode(bytes(msg.data), decode_choices=False)

    def decode_output(self, msg: can.Message) -> tuple[str, dict[str, float]]:
        """(message name, signals) of a runtime output frame (for consumers and tests)."""
        message = self.db.get_message_by_frame_id(msg.arbitration_id)
        return message.name, message.decode(bytes(msg.data), decode_choices=False)
