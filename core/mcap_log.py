"""MCAP out (the ``mcap`` library): what the runtime read and sent, and any recording, as a file Foxglove and
PlotJuggler open.

Messages are JSON with a JSON schema per channel (``message_encoding: json``): no ROS install and no message
compiler on the vehicle, and both viewers plot any numeric field. Poses use the ``foxglove.PoseInFrame`` schema
name and layout, so Foxglove's 3D panel draws them. Timestamps (``log_time``) are the sample times in ns since the
recording's epoch start (``meta['t0_ns']`` / ``t0_unix_s`` where the source has one, else 0).

Channels (only those the source has are written):

| topic | schema | fields |
|---|---|---|
| ``/imu`` | ``imuedge.ImuSample`` | a dataset's IMU: angular_velocity (rad/s), linear_acceleration (m/s²), body frame |
| ``/imu/mag`` | ``imuedge.MagneticField`` | its magnetometer, at its own rate: magnetic_field (µT), body frame |
| ``/imuedge/sample`` | ``imuedge.RuntimeSample`` | the runtime, every sample: read, sent, attitude, position, status (*) |
| ``/imuedge/pose`` | ``foxglove.PoseInFrame`` | the runtime's attitude and position every ``POSE_EVERY`` samples, for the 3D panel |
| ``/imuedge/health`` | ``imuedge.Health`` | mode and the count of each fault by name, once a second |
| ``/reference/pose`` | ``foxglove.PoseInFrame`` | a dataset's reference orientation and position |
| ``/eval/METHOD/pose`` | ``foxglove.PoseInFrame`` | ``imuedge eval --mcap``: each method's attitude (and DVL track) |
| ``/can/frames`` | ``imuedge.CanFrame`` | a CAN log's frames (id, extended, rx, data bytes) |
| ``/can/MESSAGE`` | ``imuedge.CanSignals.MESSAGE`` | the frames the DBC knows, decoded to their signals (physical units) |

(*) gyr_in, acc_in (what it read), rate_corrected (rad/s, sent), orientation (body → world, xyzw), position (m),
sample_index, sent, fallback, filled_or_catch_up, latency_ms.

Written in chunks of ``chunk_size`` bytes (zstd): memory stays one chunk and a small index per chunk, whatever
the length of the run. One message per runtime sample, not one per quantity, and the messages of a batch go into
the chunk at once (``core/mcap_batch.py``, the same bytes as mcap's ``add_message``): its writer costs ≈ 13 µs a
message one at a time, the batch ≈ 1 µs besides the JSON text's 2.5.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from imuedge.core.mcap_batch import BatchWriter

_STAMP = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}
_XYZ = {"type": "object", "properties": {a: {"type": "number"} for a in "xyz"}}
_QUAT = {"type": "object", "properties": {a: {"type": "number"} for a in "xyzw"}}
SCHEMAS = {
    "imuedge.ImuSample": {"type": "object",
                          "properties": {"timestamp": _STAMP, "angular_velocity": _XYZ, "linear_acceleration": _XYZ}},
    "imuedge.MagneticField": {"type": "object", "properties": {"timestamp": _STAMP, "magnetic_field": _XYZ}},
    "imuedge.Vector3Stamped": {"type": "object", "properties": {"timestamp": _STAMP, **_XYZ["properties"]}},
    "foxglove.PoseInFrame": {"type": "object", "properties": {
        "timestamp": _STAMP, "frame_id": {"type": "string"},
        "pose": {"type": "object", "properties": {"position": _XYZ, "orientation": _QUAT}}}},
    "imuedge.RuntimeSample": {"type": "object", "properties": {
        "timestamp": _STAMP, "sample_index": {"type": "integer"}, "gyr_in": _XYZ, "acc_in": _XYZ, "rate_corrected": _XYZ,
        "orientation": _QUAT, "position": _XYZ, "sent": {"type": "boolean"}, "fallback": {"type": "boolean"},
        "filled_or_catch_up": {"type": "boolean"}, "latency_ms": {"type": "number"}}},
    "imuedge.Health": {"type": "object", "properties": {
        "timestamp": _STAMP, "mode": {"type": "string"}, "counts": {"type": "object", "additionalProperties": {"type": "integer"}}}},
    "imuedge.CanFrame": {"type": "object", "properties": {
        "timestamp": _STAMP, "arbitration_id": {"type": "integer"}, "is_extended_id": {"type": "boolean"},
        "is_rx": {"type": "boolean"}, "data": {"type": "array", "items": {"type": "integer"}}}},
}
CHANNELS = {"/imu": "imuedge.ImuSample", "/imu/mag": "imuedge.MagneticField", "/imuedge/sample": "imuedge.RuntimeSample",
            "/imuedge/pose": "foxglove.PoseInFrame",
            "/imuedge/health": "imuedge.Health", "/reference/pose": "foxglove.PoseInFrame", "/can/frames": "imuedge.CanFrame"}
# Formats filled per message: %-formatting of floats is several times cheaper than json.dumps of a dict.
_STAMP_FMT = '"timestamp":{"sec":%d,"nsec":%d}'
_FORMATS = {
    "/imu": "{" + _STAMP_FMT + ',"angular_velocity":{"x":%.9g,"y":%.9g,"z":%.9g},"linear_acceleration":{"x":%.9g,"y":%.9g,"z":%.9g}}',
    "/imu/mag": "{" + _STAMP_FMT + ',"magnetic_field":{"x":%.9g,"y":%.9g,"z":%.9g}}',
    "/imuedge/pose": "{" + _STAMP_FMT + ',"frame_id":"world","pose":{"position":{"x":%.9g,"y":%.9g,"z":%.9g},'
                     '"orientation":{"x":%.9g,"y":%.9g,"z":%.9g,"w":%.9g}}}',
    "/imuedge/sample": "{" + _STAMP_FMT + ',"sample_index":%d,"gyr_in":{"x":%.9g,"y":%.9g,"z":%.9g},'
                       '"acc_in":{"x":%.9g,"y":%.9g,"z":%.9g},"rate_corrected":{"x":%.9g,"y":%.9g,"z":%.9g},'
                       '"orientation":{"x":%.9g,"y":%.9g,"z":%.9g,"w":%.9g},"position":{"x":%.9g,"y":%.9g,"z":%.9g},'
                       '"sent":%s,"fallback":%s,"filled_or_catch_up":%s,"latency_ms":%.6g}',
}
POSE_EVERY = 10  # /imuedge/pose at 50 Hz for a 500 Hz run: enough for a 3D view; every sample is in /imuedge/sample
_FORMATS["/reference/pose"] = _FORMATS["/imuedge/pose"]
_BOOL = ("false", "true")


class McapLog:
    """An MCAP file being written: channels registered on first use, messages from arrays of rows."""

    def __init__(self, output, chunk_size: int = 1 << 20):
        """``output``: a path (opened here, closed by ``close``) or a binary file the caller closes."""
        from mcap.writer import CompressionType, Writer

        self._owned = isinstance(output, (str, Path))
        self._file = open(output, "wb") if self._owned else output  # noqa: SIM115 — open until close()
        self._finished = False
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="imuedge")
        self._batch = BatchWriter(self._writer)  # a batch of messages at once: the same bytes as add_message's
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self.messages = 0

    def _channel(self, topic: str, schema: tuple[str, dict] | None = None) -> int:
        """The topic's channel, registered on first use with ``schema`` (name, JSON schema) or its CHANNELS schema
        (a topic in neither is a pose: pose() is the only other way in)."""
        if topic not in self._channels:
            name = schema[0] if schema else CHANNELS.get(topic, "foxglove.PoseInFrame")
            if name not in self._schemas:
                body = schema[1] if schema else SCHEMAS[name]
                self._schemas[name] = self._writer.register_schema(name, "jsonschema", json.dumps(body).encode())
            self._channels[topic] = self._writer.register_channel(topic, "json", self._schemas[name])
        return self._channels[topic]

    def _write(self, topic: str, stamps_ns: np.ndarray, rows) -> None:
        """One message per row: ``rows`` yields the format's values after the stamp (written as one batch)."""
        channel, fmt = self._channel(topic), _FORMATS.get(topic, _FORMATS["/imuedge/pose"])
        stamps = np.asarray(stamps_ns, np.int64).tolist()
        bodies = [(fmt % (stamp // 1_000_000_000, stamp % 1_000_000_000, *values)).encode()
                  for stamp, values in zip(stamps, rows)]
        self._batch.add_messages(channel, stamps, bodies)
        self.messages += len(stamps)

    def imu(self, stamps_ns, gyr_rad_s, acc_m_s2) -> None:
        self._write("/imu", stamps_ns, np.hstack([gyr_rad_s, acc_m_s2]).tolist())

    def magnetometer(self, stamps_ns, mag_uT) -> None:
        """The rows with a reading (a magnetometer slower than the IMU has NaN rows between)."""
        readings = np.isfinite(mag_uT).all(axis=1)
        self._write("/imu/mag", stamps_ns[readings], np.asarray(mag_uT)[readings].tolist())

    def pose(self, stamps_ns, quat_wxyz, position_m, topic: str = "/imuedge/pose") -> None:
        """Poses (quaternion w, x, y, z; position NaN → 0: a viewer cannot draw NaN)."""
        q = np.asarray(quat_wxyz)
        position = np.nan_to_num(np.asarray(position_m, float)) if position_m is not None else np.zeros((len(q), 3))
        self._write(topic, stamps_ns, np.hstack([position, q[:, 1:], q[:, :1]]).tolist())

    def runtime_samples(self, stamps_ns, sample_index, gyr_in, acc_in, rate_rad_s, quat_wxyz, position_m, sent, fallback,
                        filled_or_catch_up, latency_s) -> None:
        """The runtime's rows: one /imuedge/sample message each, and /imuedge/pose every POSE_EVERY-th sample."""
        q = np.asarray(quat_wxyz)
        position = np.nan_to_num(np.asarray(position_m, float))
        flags = [[_BOOL[v] for v in np.asarray(f, bool).tolist()] for f in (sent, fallback, filled_or_catch_up)]
        index = np.asarray(sample_index, np.int64)
        numbers = np.hstack([gyr_in, acc_in, rate_rad_s, q[:, 1:], q[:, :1], position]).tolist()
        rows = ([i, *v, *f, lat] for i, v, *f, lat in zip(index.tolist(), numbers, *flags, (np.asarray(latency_s, float) * 1e3).tolist()))
        self._write("/imuedge/sample", stamps_ns, rows)
        keep = index % POSE_EVERY == 0
        if keep.any():
            self.pose(np.asarray(stamps_ns)[keep], q[keep], position[keep])

    def health(self, stamp_ns: int, mode: str, counts: dict[str, int]) -> None:
        self.json_message("/imuedge/health", stamp_ns, {"mode": mode, "counts": {str(k): int(v) for k, v in counts.items()}})

    def json_message(self, topic: str, stamp_ns: int, fields: dict, schema: tuple[str, dict] | None = None) -> None:
        """One message of ``fields`` (plus the timestamp); ``schema`` (name, JSON schema) for a topic not in CHANNELS."""
        message = {"timestamp": {"sec": stamp_ns // 1_000_000_000, "nsec": stamp_ns % 1_000_000_000}, **fields}
        self._writer.add_message(self._channel(topic, schema), stamp_ns, json.dumps(message).encode(), stamp_ns)
        self.messages += 1

    def close(self) -> None:
        """Write the summary (the file is complete after this) and close a file opened here."""
        if not self._finished:
            self._finished = True
            self._writer.finish()
        if self._owned and not self._file.closed:
            self._file.close()


def read_json_messages(path: str | Path) -> dict[str, list[tuple[int, dict]]]:
    """What an MCAP of JSON messages holds (this module's files): topic → [(log_time ns, message)], in log-time
    order. The mcap library's errors pass through (readers turn them into their own)."""
    return read_json_messages_whole_or_cut(path)[0]


def read_json_messages_whole_or_cut(path: str | Path) -> tuple[dict[str, list[tuple[int, dict]]], bool]:
    """(``read_json_messages``, whether the file was whole). An MCAP whose writer was killed has no summary and may
    end mid-chunk: it is read record by record up to its last whole chunk instead (False), the messages of every
    chunk the writer had finished — what the mcap library's indexed reader refuses outright."""
    from mcap.reader import make_reader

    out: dict[str, list] = {}
    with open(path, "rb") as fh:
        try:
            for _, channel, message in make_reader(fh).iter_messages(log_time_order=True):
                out.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
            return out, True
        except Exception:  # noqa: BLE001 — no summary, a torn chunk: read what is whole, below
            pass
    return _whole_chunks_of(path), False


def _whole_chunks_of(path: str | Path) -> dict[str, list[tuple[int, dict]]]:
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    topics: dict[int, str] = {}
    out: dict[str, list] = {}
    with open(path, "rb") as fh:
        records = StreamReader(fh, validate_crcs=True).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                break
            except Exception:  # noqa: BLE001 — the torn end (a chunk cut short, a record half written): stop there
                break
            if isinstance(record, Channel):
                topics[record.id] = record.topic
            elif isinstance(record, Message) and record.channel_id in topics:
                out.setdefault(topics[record.channel_id], []).append((record.log_time, json.loads(record.data)))
    for messages in out.values():
        messages.sort(key=lambda m: m[0])
    return out


def epoch_start_ns(meta: dict) -> int:
    """The recording's first sample as ns since the Unix epoch, where the source says; else 0."""
    if "t0_ns" in meta:
        return int(meta["t0_ns"])
    if "t0_unix_s" in meta:
        return int(round(float(meta["t0_unix_s"]) * 1e9))
    return 0


def write_recording_mcap(recording, path: str | Path, poses: dict[str, tuple] | None = None) -> Path:
    """Any recording (a dataset's, the simulator's, the runtime's own) as MCAP: the IMU, its reference where it has
    one, and the runtime's outputs and per-sample status where it is the runtime's recording; ``poses``: more
    pose channels, topic → (quaternions, positions or None) on every sample of the recording, or (quaternions,
    positions or None, sample rows) on those rows only (DPI-LSTM's poses at its window ends)."""
    from imuedge.core.atomic_files import replacing_file

    stamps = epoch_start_ns(recording.meta) + np.round(np.asarray(recording.t_s) * 1e9).astype(np.int64)
    extras = recording.extras
    with replacing_file(path, "wb") as staging:
        log = McapLog(staging)
        try:
            if "rate_out_rad_s" not in extras:  # a dataset's IMU (the runtime's is inside /imuedge/sample)
                log.imu(stamps, recording.gyr_rad_s, recording.acc_m_s2)
                if recording.mag_uT is not None:
                    log.magnetometer(stamps, recording.mag_uT)
            if recording.quat_ref is not None:
                valid = np.asarray(recording.ref_valid, bool)
                log.pose(stamps[valid], recording.quat_ref[valid],
                         None if recording.pos_ref_m is None else recording.pos_ref_m[valid], topic="/reference/pose")
            if "rate_out_rad_s" in extras:  # the runtime's own recording: as log.mcap writes it
                log.runtime_samples(stamps, extras["sample_index"], recording.gyr_rad_s, recording.acc_m_s2, extras["rate_out_rad_s"],
                                    extras["quat_out"], extras["position_out_m"], extras["sent"], extras["fallback"],
                                    extras["filled_or_catch_up"], extras["latency_s"])
            for topic, (quat, position, *rows) in (poses or {}).items():
                log.pose(stamps[rows[0]] if rows else stamps, quat, position, topic=topic)
        finally:
            log.close()
    return Path(path)


def write_can_log_mcap(can_log: str | Path, path: str | Path, dbc_path: str | Path | None = None) -> Path:
    """A CAN log python-can reads (.blf, .asc, .log, .csv, .trc …: the runtime's ``log.can_log``) as MCAP: every frame
    on ``/can/frames``, and each frame the DBC (default ``imuedge.dbc``) knows decoded to its signals on
    ``/can/MESSAGE``, so a viewer plots gyro, accel, DVL and the runtime's outputs in physical units."""
    import can

    from imuedge.core.atomic_files import replacing_file
    from imuedge.core.protocol.can_frames import DBC_PATH, load_database

    database = load_database(str(dbc_path or DBC_PATH))
    schemas: dict[str, tuple[str, dict]] = {}
    with replacing_file(path, "wb") as staging:
        log = McapLog(staging)
        try:
            for frame in can.LogReader(str(can_log)):
                stamp = int(round(frame.timestamp * 1e9))
                log.json_message("/can/frames", stamp, {"arbitration_id": frame.arbitration_id, "is_extended_id": frame.is_extended_id,
                                                        "is_rx": frame.is_rx, "data": list(frame.data)})
                _decoded(log, database, schemas, frame, stamp)
        finally:
            log.close()
    return Path(path)


def _decoded(log: McapLog, database, schemas: dict, frame, stamp_ns: int) -> None:
    """The frame's signals where the DBC has its id (a frame that does not decode is left as raw only)."""
    try:
        message = database.get_message_by_frame_id(frame.arbitration_id)
        signals = message.decode(bytes(frame.data), decode_choices=False)
    except (KeyError, ValueError, IndexError):  # cantools: unknown id, wrong length, bad multiplexer
        return
    if message.name not in schemas:
        schemas[message.name] = (f"imuedge.CanSignals.{message.name}", {"type": "object", "properties": {
            "timestamp": _STAMP, **{s.name: {"type": "number"} for s in message.signals}}})
    log.json_message(f"/can/{message.name}", stamp_ns, {k: float(v) for k, v in signals.items()}, schemas[message.name])
