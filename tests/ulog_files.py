"""PX4 ULog files made to the published specification (docs.px4.io, "ULog File Format"): pyulog, PX4's Python
library, parses but offers no way to build a log from scratch, so the fixtures are written here and every test
reads them back through pyulog (the official parser) before anything else.

Layout: 16-byte header (magic, version 1, start µs), the flag-bits message 'B', one format 'F' per topic
("name:type field;…"), then per topic an 'A' (multi_id, msg_id, name) and its 'D' messages (msg_id + the packed
fields, little endian), in timestamp order."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

MAGIC = b"ULog\x01\x12\x35"
_PACK = {"uint64_t": "Q", "int32_t": "i", "uint32_t": "I", "float": "f", "uint8_t": "B"}


def _message(kind: str, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), ord(kind)) + payload


def _fields(spec: str) -> list[tuple[str, int, str]]:
    """'float[3] gyro_rad;uint64_t timestamp;' → [(type, count, name)]."""
    out = []
    for item in filter(None, spec.split(";")):
        kind, name = item.split(" ")
        count = int(kind[kind.index("[") + 1:-1]) if "[" in kind else 1
        out.append((kind.split("[")[0], count, name))
    return out


def write_ulog(path: Path, topics: dict[str, tuple[str, dict[str, np.ndarray]]], start_us: int = 0) -> Path:
    """``topics``: name → (format spec, {field name: values (N,) or (N, count)}); 'timestamp' (µs) in every one."""
    out = bytearray(MAGIC + struct.pack("<BQ", 1, start_us))
    out += _message("B", bytes(16) + struct.pack("<QQQ", 0, 0, 0))
    for name, (spec, _) in topics.items():
        out += _message("F", f"{name}:{spec}".encode())
    rows = []
    for msg_id, (name, (spec, values)) in enumerate(topics.items()):
        out += _message("A", struct.pack("<BH", 0, msg_id) + name.encode())
        fields = _fields(spec)
        layout = "<" + "".join(_PACK[t] * n for t, n, _ in fields)
        for i, stamp in enumerate(np.asarray(values["timestamp"]).tolist()):
            packed = []
            for kind, _, field in fields:
                convert = float if kind == "float" else int
                packed += [convert(x) for x in np.atleast_1d(np.asarray(values[field])[i])]
            rows.append((stamp, msg_id, _message("D", struct.pack("<H", msg_id) + struct.pack(layout, *packed))))
    for _, _, data in sorted(rows, key=lambda r: (r[0], r[1])):
        out += data
    path.write_bytes(bytes(out))
    return path


SENSOR_COMBINED = ("uint64_t timestamp;float[3] gyro_rad;uint32_t gyro_integral_dt;int32_t accelerometer_timestamp_relative;"
                   "float[3] accelerometer_m_s2;uint32_t accelerometer_integral_dt;uint8_t accelerometer_clipping;")
VEHICLE_ATTITUDE = "uint64_t timestamp;uint64_t timestamp_sample;float[4] q;"
VEHICLE_LOCAL_POSITION = "uint64_t timestamp;float x;float y;float z;"
VEHICLE_MAGNETOMETER = "uint64_t timestamp;uint64_t timestamp_sample;uint32_t device_id;float[3] magnetometer_ga;"
SENSOR_MAG = "uint64_t timestamp;uint64_t timestamp_sample;uint32_t device_id;float x;float y;float z;"
