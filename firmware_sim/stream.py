"""``imuedge sim stream``: the IMU (and DVL) node on the other end of the runtime's bus.

Plays a recording — a simulated preset or ``--replay FILE`` — frame by frame at its sample rate, in
real time (``--speed 1``), faster, or as fast as the link takes (``--speed 0``), over
- CAN: the project's frames (protocol/imuedge.dbc) or J1939 ARI/ACCS, on any python-can interface
  (``virtual`` in one process, ``socketcan`` on a vehicle), or as the USB-CAN adapter itself: an
  slcan link on a pseudo-terminal (``--interface slcan-pty --link /tmp/imuedge-slcan``);
- serial: MAVLink 2 HIGHRES_IMU on a pseudo-terminal (``--link``) or a real port (``--device``);
with optional fault injection (``faults.FaultConfig``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from imuedge.core.protocol.can_frames import CanCodec
from imuedge.core.protocol.mavlink_frames import HIGHRES_IMU_ACC_GYRO_FIELDS, SENSOR_IMU_ID, new_mavlink, send_imu
from imuedge.core.recording import Recording
from imuedge.firmware_sim.faults import FaultConfig, FaultInjector

_CORRUPT_BYTES = b"\xfe\x09\x00\x00\x00\x00\x00\xff\xff\x00\x00\x00"  # a MAVLink 2 start byte with a bad body
# What a noisy USB-CAN link puts between good slcan lines: a sign where the id goes (python-can parses it and
# the BLF writer raised on it), non-hex digits, a DLC over 8, data shorter than its DLC, an id cut short, an
# unknown command, binary noise. (A bare CR is an adapter's "OK", not noise.)
GARBAGE_SLCAN_LINES = (b"t-108DEADBEEF00112233\r", b"tXYZ0\r", b"t1019001122\r", b"t10180011\r", b"T1234\r",
                       b"Q\r", b"\x00\xff\x13\x88\r")


@dataclass
class StreamStats:
    samples: int = 0
    frames_sent: int = 0
    injected: dict = field(default_factory=dict)
    wall_s: float = 0.0


def wire_values(recording: Recording, transport: str, codec: CanCodec | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(gyr, acc) as the runtime decodes them off the wire: CAN resolution, or MAVLink's float32."""
    if transport == "serial":
        return recording.gyr_rad_s.astype(np.float32).astype(float), recording.acc_m_s2.astype(np.float32).astype(float)
    codec = codec or CanCodec()
    gyr, acc = np.empty_like(recording.gyr_rad_s), np.empty_like(recording.acc_m_s2)
    for k in range(recording.n_samples):
        g, a = codec.encode_imu(k, recording.gyr_rad_s[k], recording.acc_m_s2[k], recording.t_s[k])
        sg, sa = codec.gyro.decode(bytes(g.data)), codec.accel.decode(bytes(a.data))
        gyr[k] = (sg["gyr_x"], sg["gyr_y"], sg["gyr_z"])
        acc[k] = (sa["acc_x"], sa["acc_y"], sa["acc_z"])
    return gyr, acc


def wire_mag_uT(recording: Recording, transport: str, codec: CanCodec | None = None) -> np.ndarray | None:
    """The magnetometer as the runtime decodes it off the wire (NaN rows where none was sent): IMU_MAG's
    resolution, or HIGHRES_IMU's float32 gauss."""
    if recording.mag_uT is None:
        return None
    out = np.full_like(recording.mag_uT, np.nan)
    sent = np.isfinite(recording.mag_uT).all(axis=1)
    if transport == "serial":
        out[sent] = (recording.mag_uT[sent] / 100.0).astype(np.float32).astype(float) * 100.0
        return out
    codec = codec or CanCodec()
    for k in np.flatnonzero(sent):
        s = codec.mag.decode(bytes(codec.encode_mag(int(k), recording.mag_uT[k]).data))
        out[k] = (s["mag_x"], s["mag_y"], s["mag_z"])
    return out


class CanSink:
    """CAN frames to a python-can bus or an slcan adapter (anything with ``send(can.Message)``)."""

    def __init__(self, port, protocol: str = "imuedge"):
        self.port, self.protocol, self.codec = port, protocol, CanCodec()

    def sample_frames(self, k: int, t_s: float, gyr, acc) -> list:
        if self.protocol == "j1939":
            g = np.rad2deg(gyr)
            return list(self.codec.encode_j1939({"roll_rate": g[0], "pitch_rate": g[1], "yaw_rate": g[2]},
                                                {"longitudinal_acc": acc[0], "lateral_acc": acc[1], "vertical_acc": acc[2]}))
        return list(self.codec.encode_imu(k, gyr, acc, t_s))

    def dvl_frame(self, k: int, valid: bool, vel, altitude):
        return self.codec.encode_dvl(k, valid, vel, altitude)

    def with_mag(self, k: int, frames: list, mag_uT) -> list:
        """IMU_MAG before the sample's frames (J1939 has no magnetometer PGN: none sent)."""
        return frames if self.protocol == "j1939" else [self.codec.encode_mag(k, mag_uT), *frames]

    def corrupt(self, frame):
        import can

        return can.Message(arbitration_id=frame.arbitration_id, data=bytes(frame.data)[:6], is_extended_id=frame.is_extended_id)

    def stray(self):
        import can

        return can.Message(arbitration_id=0x7E5, data=b"\x00" * 8, is_extended_id=False)

    def garbage(self, rng) -> bytes | None:
        """A malformed slcan line, where the port is an slcan adapter (a python-can bus takes only frames)."""
        return GARBAGE_SLCAN_LINES[rng.integers(len(GARBAGE_SLCAN_LINES))] if hasattr(self.port, "send_raw") else None

    def send(self, frame) -> None:
        if isinstance(frame, bytes):
            self.port.send_raw(frame)
        else:
            self.port.send(frame)

    def service(self) -> None:
        """Take what the host sent (an slcan adapter must read the host's frames, or both ends stall)."""
        if hasattr(self.port, "poll"):
            self.port.poll()
            self.port.received.clear()


class MavlinkSink:
    """MAVLink 2 HIGHRES_IMU (FRD body) to a serial link (anything with ``write(bytes)``)."""

    OTHER_IMU_ID = 2  # a second IMU on the same link (stray frames): its samples are not ours

    def __init__(self, port, system_id: int = 1, component_id: int = 1):  # MAV_COMP_ID_AUTOPILOT1 plays the IMU
        self.port = port
        self.mav = new_mavlink(port, system_id, component_id)
        self._time_usec = 0

    def sample_frames(self, k: int, t_s: float, gyr, acc) -> list:
        self._time_usec = int(round(t_s * 1e6))
        return [(self._time_usec, np.asarray(gyr, float), np.asarray(acc, float))]

    def with_mag(self, k: int, frames: list, mag_uT) -> list:
        """The sample's HIGHRES_IMU with its magnetometer fields (and their fields_updated bits)."""
        time_usec, gyr, acc, *rest = frames[0]
        fields_updated = rest[0] if rest else HIGHRES_IMU_ACC_GYRO_FIELDS
        return [(time_usec, gyr, acc, fields_updated, SENSOR_IMU_ID, mag_uT), *frames[1:]]

    def not_updated(self, frames: list) -> list:
        """This sample as a HIGHRES_IMU whose fields_updated marks no gyro or accel axis (zeros in them)."""
        return [(time_usec, np.zeros(3), np.zeros(3), 0) for time_usec, *_ in frames[:1]] + frames[1:]

    def dvl_frame(self, k, valid, vel, altitude):
        return None  # DVL over MAVLink is not part of this protocol

    def corrupt(self, frame):
        return _CORRUPT_BYTES

    def stray(self):
        """A second IMU's sample at this time (another HIGHRES_IMU id), spinning at 5 rad/s."""
        return (self._time_usec, np.array([5.0, -5.0, 5.0]), np.array([0.0, 0.0, 9.81]), HIGHRES_IMU_ACC_GYRO_FIELDS,
                self.OTHER_IMU_ID)

    def garbage(self, rng) -> bytes:
        return rng.integers(0, 256, int(rng.integers(1, 40)), dtype=np.uint8).tobytes()

    def service(self) -> None:
        if hasattr(self.port, "read_available"):
            self.port.read_available()  # the runtime's outputs and heartbeats: read so the link never fills

    def send(self, frame) -> None:
        if isinstance(frame, bytes):
            self.port.write(frame)
        else:
            send_imu(self.mav, *frame)


def stream_recording(recording: Recording, sink, speed: float = 1.0, faults: FaultConfig | None = None,
                     progress=None) -> StreamStats:
    """Send every sample of ``recording`` (gyro, accel, magnetometer and DVL where they reported) with ``faults``
    applied."""
    inject = FaultInjector(faults or FaultConfig())
    stats = StreamStats()
    t0 = float(recording.t_s[0])
    dvl = recording.extras.get("dvl_valid")
    mag = recording.mag_uT
    mag_at = np.zeros(recording.n_samples, bool) if mag is None else np.isfinite(mag).all(axis=1)
    started = time.perf_counter()
    held: list = []  # a sample held back to be sent after the next (reordering)
    last_gyr, last_acc = recording.gyr_rad_s[0], recording.acc_m_s2[0]
    silence_until = -1.0
    for k in range(recording.n_samples):
        t_s = float(recording.t_s[k]) - t0
        inject.active = inject.cfg.start_s <= t_s < inject.cfg.end_s
        pause = inject.silence_now(t_s)
        if pause:
            silence_until = t_s + pause
            time.sleep(pause if speed == 0 else 0)
        if t_s < silence_until or inject.lose_sample():
            continue
        sink.service()
        if inject.chance(inject.cfg.stall, "stall"):
            time.sleep(inject.cfg.stall_ms / 1000.0)  # then the samples due meanwhile go out at once: a burst
        if speed > 0:
            _sleep_until(started + t_s / speed)
        if inject.stuck_now():
            gyr, acc = last_gyr, last_acc
        else:
            gyr, acc = recording.gyr_rad_s[k], recording.acc_m_s2[k]
            last_gyr, last_acc = gyr, acc
        if inject.chance(inject.cfg.nan, "nan"):
            gyr = np.full(3, np.nan)
        if inject.chance(inject.cfg.saturate, "saturate"):
            gyr = np.full(3, 1e3)
        stamp_off_s, counter_off = inject.outlier_now(t_s)
        frames = sink.sample_frames(k + counter_off, t_s + inject.clock_offset_s(t_s) + stamp_off_s, gyr, acc)
        if len(frames) == 2 and inject.chance(inject.cfg.missing_accel, "missing_accel"):
            frames = frames[:1]
        if hasattr(sink, "not_updated") and inject.chance(inject.cfg.not_updated, "not_updated"):
            frames = sink.not_updated(frames)
        if mag_at[k]:
            frames = sink.with_mag(k + counter_off, frames, mag[k])
        if dvl is not None and dvl[k]:
            frame = sink.dvl_frame(k // 20, True, recording.extras["dvl_vel_body_m_s"][k], recording.extras["dvl_altitude_m"][k])
            if frame is not None:
                frames.append(frame)
        if inject.chance(inject.cfg.unknown_id, "unknown_id") and sink.stray() is not None:
            frames.insert(0, sink.stray())
        if inject.chance(inject.cfg.duplicate, "duplicate"):
            frames = frames + frames
        frames = [sink.corrupt(f) if inject.chance(inject.cfg.corrupt, "corrupt") else f for f in frames]
        frames = [f for f in frames if not inject.chance(inject.cfg.drop, "drop")]
        if inject.chance(inject.cfg.garbage, "garbage"):
            junk = sink.garbage(inject.rng)
            if junk is not None:
                frames.insert(0, junk)
        if inject.cfg.jitter_ms > 0:
            time.sleep(inject.rng.uniform(0, inject.cfg.jitter_ms) / 1000.0)
        if not held and inject.chance(inject.cfg.reorder, "reorder"):
            held = frames
            continue
        for f in frames + held:
            sink.send(f)
            stats.frames_sent += 1
        held = []
        stats.samples += 1
        if progress and k % 1000 == 0:
            progress(k, recording.n_samples)
    for f in held:
        sink.send(f)
    stats.injected = inject.injected
    stats.wall_s = time.perf_counter() - started
    return stats


def _sleep_until(target: float) -> None:
    remaining = target - time.perf_counter()
    if remaining > 0:
        time.sleep(remaining)
